"""multibody.flow.export and scripts/export_flow.py: a flow source fitted once, written in
OGC's flow_preds layout, read back by PrecomputedFlow."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch
from hydra.utils import instantiate

from multibody.data.flow_preds import (
    DEFAULT_VIEW_SEL,
    read_view_sel,
    write_scene_flows,
)
from multibody.data.kittisf import KITTISFDataModule
from multibody.data.sapien import SapienDataModule
from multibody.flow import NeuralPriorFlow, PrecomputedFlow
from multibody.flow.export import all_pairs_dataset, export_flows
from tests.helpers import ROOT, compose_config, make_data

#: an estimator small enough to fit every pair of 8 scenes in seconds
TINY_NSFP = {"num_hidden_layers": 1, "hidden": 8, "max_iters": 3, "patience": 1}


def datamodule(root) -> SapienDataModule:
    return SapienDataModule(root=root, subset="mbs-sapien", test_subset=None,
                            train_view_pairs=DEFAULT_VIEW_SEL)


class PairwiseFlow:
    """A stand-in source whose flow says which pair it is: pc2 - pc1 of that pair."""

    def __call__(self, batch, dataset):
        return batch["pc2"] - batch["pc1"]


class NoCalls:
    def __call__(self, batch, dataset):
        raise AssertionError("a written scene was fitted again")


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return make_data(tmp_path_factory.mktemp("export"))


def test_every_pair_is_written_in_its_row_and_read_back_by_the_training_split(tmp_path):
    root = make_data(tmp_path)
    summaries = export_flows(datamodule(root), PairwiseFlow(), "pairwise", batch_size=5)
    assert [(s.split, s.skipped) for s in summaries] == [("train", 0), ("val", 0), ("test", 0)]
    assert sum(s.written for s in summaries) == 8 and all(s.epe > 0 for s in summaries)
    folder = root / "mbs-sapien"
    assert read_view_sel(folder, "pairwise") == [tuple(p) for p in DEFAULT_VIEW_SEL]
    # training (both directions of each pair) and test read the flow of their own pair
    dm = datamodule(root)
    dm.setup("fit")
    for dataset in (dm.dataset("train"), all_pairs_dataset(dm, "test")):
        for index in range(len(dataset)):
            item = dataset[index]
            batch = {k: v[None] if isinstance(v, torch.Tensor) else [v] for k, v in item.items()}
            read = PrecomputedFlow("pairwise")(batch, dataset)[0]
            assert torch.allclose(read, item["pc2"] - item["pc1"], atol=1e-6), dataset.pairs[index]


def test_the_ogc_dr_layout_round_trips_too(tmp_path):
    cfg = compose_config(["dataset=rooms", f"dataset.datamodule.root={tmp_path / 'rooms'}",
                          "dataset.datamodule.generate.scenes=4"], tmp_path)
    (summary,) = export_flows(instantiate(cfg.dataset.datamodule), PairwiseFlow(), "pairwise",
                              splits=["train"])
    dataset = all_pairs_dataset(instantiate(cfg.dataset.datamodule), "train")
    assert summary.written == len({key.scene for key in dataset.pairs}) > 0
    for index in range(len(dataset)):
        item = dataset[index]
        assert np.allclose(dataset.load_precomputed_flow(index, "pairwise"),
                           (item["pc2"] - item["pc1"]).numpy(), atol=1e-6), dataset.pairs[index]


def test_shards_write_what_one_process_writes_and_a_rerun_fits_nothing(tmp_path):
    one, two = make_data(tmp_path / "one"), make_data(tmp_path / "two")
    export_flows(datamodule(one), NeuralPriorFlow(**TINY_NSFP), "nsfp", batch_size=4)
    for shard in (1, 0):
        export_flows(datamodule(two), NeuralPriorFlow(**TINY_NSFP), "nsfp", shard=shard,
                     num_shards=2, batch_size=3)
    scenes = sorted(p.name for p in (one / "mbs-sapien/flow_preds/nsfp").iterdir())
    assert len(scenes) == 8
    for name in scenes:
        a = np.load(one / "mbs-sapien/flow_preds/nsfp" / name)
        assert a.shape == (len(DEFAULT_VIEW_SEL), 512, 3)
        assert np.array_equal(a, np.load(two / "mbs-sapien/flow_preds/nsfp" / name)), name
    # the flow that flow_source=neural_prior fits in a training run whose pairs are in
    # DEFAULT_VIEW_SEL order (the indices differ on other splits and orders)
    dm = datamodule(one)
    dm.setup("fit")
    train = dm.dataset("train")
    batch = next(iter(torch.utils.data.DataLoader(train, batch_size=len(train))))
    fitted = NeuralPriorFlow(**TINY_NSFP)(batch, train)
    assert torch.equal(fitted, PrecomputedFlow("nsfp")(batch, train))
    same = NeuralPriorFlow(**TINY_NSFP)
    same.fit = NoCalls()
    rerun = export_flows(datamodule(one), same, "nsfp")
    assert [(s.written, s.epe) for s in rerun] == [(0, None)] * 3
    assert sum(s.skipped for s in rerun) == 8
    # files of other settings are not added to, nor taken for this export's
    with pytest.raises(ValueError, match=r"nsfp.source.json: the flow there was fitted by .*"
                                         r"'max_iters': 3.*asks for .*'max_iters': 4"):
        export_flows(datamodule(one), NeuralPriorFlow(**{**TINY_NSFP, "max_iters": 4}), "nsfp")
    (summary, *_) = export_flows(datamodule(one), NeuralPriorFlow(**{**TINY_NSFP, "max_iters": 4}),
                                 "nsfp", overwrite=True)
    assert summary.skipped == 0 and summary.written > 0


def test_a_killed_export_resumes_and_overwrite_refits(tmp_path):
    root = make_data(tmp_path)
    export_flows(datamodule(root), PairwiseFlow(), "pairwise", splits=["test"])
    test_scenes = sorted((root / "mbs-sapien/flow_preds/pairwise").iterdir())
    test_scenes[0].unlink()  # the scene a killed export had not finished
    (summary,) = export_flows(datamodule(root), PairwiseFlow(), "pairwise", splits=["test"])
    assert (summary.written, summary.skipped) == (1, len(test_scenes) - 1)
    (summary,) = export_flows(datamodule(root), PairwiseFlow(), "pairwise", splits=["test"],
                              overwrite=True)
    assert (summary.written, summary.skipped) == (len(test_scenes), 0)


def test_the_data_own_flow_and_two_frame_layouts_are_refused(data, tmp_path):
    with pytest.raises(ValueError, match="'flowstep3d' is the data's own flow_method .*flow_preds"):
        export_flows(datamodule(data), NoCalls(), "flowstep3d")
    with pytest.raises(ValueError, match="KITTISFDataModule: flow export writes the "
                                         "one-file-per-scene layout of multi-frame datasets"):
        export_flows(KITTISFDataModule(root=tmp_path), NoCalls(), "nsfp")
    for shard, shards in ((2, 2), (0, 0)):
        with pytest.raises(ValueError, match=f"need num_shards >= 1 and 0 <= shard < num_shards, "
                                             f"got shard {shard} of {shards}"):
            export_flows(datamodule(data), NoCalls(), "nsfp", shard=shard, num_shards=shards)
    # refused before anything is written
    assert not (data / "mbs-sapien" / "flow_preds" / "nsfp.json").exists()
    with pytest.raises(FileNotFoundError, match="holds no data to export the flow of; generate"):
        export_flows(datamodule(tmp_path / "none"), NoCalls(), "nsfp", num_shards=2)
    assert not (tmp_path / "none").exists()


def test_the_export_accepts_the_frames_that_training_accepts(data):
    dm = SapienDataModule(root=data, subset="mbs-sapien", test_subset=None, min_parts=1)
    assert all_pairs_dataset(dm, "train").min_parts == 1 == dm.dataset("train").min_parts


def test_the_script_exports_the_configured_estimator(data, tmp_path):
    overrides = [f"flow_source.{k}={v}" for k, v in TINY_NSFP.items()]
    done = subprocess.run(
        [sys.executable, "scripts/export_flow.py", f"dataset.datamodule.root={data}",
         "dataset.datamodule.generate.scenes=8", "splits=[val]", *overrides,
         "extras.print_config=false", f"hydra.run.dir={tmp_path / 'run'}"],
        cwd=ROOT, capture_output=True, text=True, check=True)
    assert "val: 1 scenes written, 0 already there, EPE3D 0." in done.stdout
    flows = np.load(next((data / "mbs-sapien/flow_preds/neural_prior").iterdir()))
    assert flows.shape == (len(DEFAULT_VIEW_SEL), 512, 3) and np.isfinite(flows).all()


def test_a_scene_file_is_never_left_half_written(tmp_path, monkeypatch):
    def killed(handle, array):
        handle.write(b"\x93NUMPY partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "save", killed)
    with pytest.raises(KeyboardInterrupt):
        write_scene_flows(tmp_path, "nsfp", "000000", np.zeros((6, 4, 3)))
    assert list((tmp_path / "flow_preds" / "nsfp").iterdir()) == []
