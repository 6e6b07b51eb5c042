"""Bad input refused at the edge, each with a message naming the file (or scene, checkpoint,
config key) and the problem: DataModule setup, train/eval config, checkpoints, Python API.

The per-file format errors of each loader (shapes, NaN, counts, truncated files, ...) are
tested in tests/test_data_*.py; docs/reliability.md lists every bad input and its test.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from hydra.errors import InstantiationException

import multibody
from multibody.data.common import DataFormatError
from multibody.data.sapien import SapienDataModule
from multibody.training.checkpoint_io import config_differences
from multibody.training.pipeline import build, run_eval, run_train
from tests.helpers import NO_LOGGER, TINY_OVERRIDES, compose_config

FAST = ("extras.print_config=false", "trainer.enable_progress_bar=false")


@pytest.fixture
def data(tiny_run, tmp_path) -> Path:
    """A private copy of the tiny run's 8 generated scenes (train 0-4, val 5, test 6-7)."""
    return Path(shutil.copytree(tiny_run.parent / "articulated", tmp_path / "articulated"))


def rewrite_scene(data: Path, scene: int, change) -> Path:
    """Apply ``change(pc, segm)`` (in place, arrays (F, N, 3) and (F, N)) to a scene file."""
    path = data / "mbs-sapien" / "data" / f"{scene:06d}.npz"
    with np.load(path, allow_pickle=True) as archive:
        pc, segm, trans = (archive[k].copy() for k in ("pc", "segm", "trans"))
    change(pc, segm)
    np.savez(path, pc=pc, segm=segm, trans=trans)
    return path


def test_single_part_frame_is_refused_at_setup_unless_allowed(data):
    def one_part(pc, segm):
        segm[0] = 1

    path = rewrite_scene(data, 0, one_part)
    with pytest.raises(DataFormatError, match=r"frame 0: 1 part\(s\) \(labels \[1\]\)") as err:
        SapienDataModule(str(data)).setup("fit")
    assert str(path) in str(err.value) and "min_parts=1" in str(err.value)
    SapienDataModule(str(data), min_parts=1).setup("fit")


def test_validate_all_reads_every_pair_at_setup(data):
    def nan_in_last_frame(pc, segm):
        pc[3, 17, 1] = np.nan

    path = rewrite_scene(data, 4, nan_in_last_frame)  # the last training scene
    SapienDataModule(str(data)).setup("fit")  # validate=first reads pair 0 (of scene 0) only
    with pytest.raises(DataFormatError, match="NaN or inf coordinates") as err:
        SapienDataModule(str(data), validate="all").setup("fit")
    assert f"{path} pc frame 3" in str(err.value)


@pytest.mark.parametrize(
    ("option", "message"),
    [({"validate": "some"}, "validate must be one of"), ({"min_parts": 0}, "min_parts must")],
)
def test_bad_datamodule_options_are_named(option, message, tmp_path):
    with pytest.raises(ValueError, match=message):
        SapienDataModule(str(tmp_path), **option)


def eval_config(data: Path, ckpt: Path, tmp_path: Path, *extra: str):
    return compose_config(
        [f"ckpt_path={ckpt}", f"dataset.datamodule.root={data}", *FAST, *extra],
        tmp_path, "eval", data_dir=data,
    )


def test_checkpoint_of_another_network_config_is_refused_naming_the_keys(tiny_run, tmp_path):
    data, ckpt = tiny_run.parent / "articulated", tiny_run / "checkpoints" / "last.ckpt"
    cfg = eval_config(data, ckpt, tmp_path, "model.net.seg_head.embed_dim=32")
    with pytest.raises(ValueError, match="different network config") as err:
        run_eval(cfg)
    assert f"checkpoint {ckpt}" in str(err.value)
    assert "model.net.seg_head.embed_dim: checkpoint 64, current 32" in str(err.value)
    assert "motion_head" not in str(err.value)  # only the keys that differ


def test_options_added_after_a_checkpoint_match_only_at_their_default():
    head = {"_target_": "multibody.models.InvariantSegHead", "level_dims": [8], "num_slots": 4}
    later = {**head, "dropout": 0.0, "temperature": 0.05}  # InvariantSegHead's defaults
    assert config_differences(head, later, "seg_head") == []
    assert config_differences(head, {**later, "dropout": 0.1}, "seg_head") == [
        "seg_head.dropout: checkpoint <missing>, current 0.1"
    ]
    # a key the current config dropped, or one without a default, still differs
    assert config_differences(later, head, "seg_head") != []
    assert config_differences({"_target_": "nowhere.Thing"}, {"_target_": "nowhere.Thing",
                                                              "x": 0}, "n") != []


def test_an_option_removed_since_a_checkpoint_matches_only_at_its_off_value():
    head = {"_target_": "multibody.models.InvariantSegHead", "level_dims": [8], "num_slots": 4}
    assert config_differences({**head, "handedness": False}, head, "seg_head") == []
    assert config_differences({**head, "handedness": True}, head, "seg_head") == [
        "seg_head.handedness: checkpoint True, current <missing>"
    ]


def train_config(data: Path, tmp_path: Path, *extra: str):
    overrides = [*TINY_OVERRIDES, *NO_LOGGER, *FAST, f"dataset.datamodule.root={data}", *extra]
    return compose_config(overrides, tmp_path, data_dir=data)


def test_resuming_on_another_training_split_is_refused(tiny_run, tmp_path):
    data, ckpt = tiny_run.parent / "articulated", tiny_run / "checkpoints" / "last.ckpt"
    # two training pairs per scene instead of the default six: a flow memory of 10 pairs, not 30
    cfg = train_config(data, tmp_path, f"ckpt_path={ckpt}",
                       "dataset.datamodule.train_view_pairs=[[0,1],[1,0]]")
    with pytest.raises(ValueError, match="flow memory of 30 pairs x 512 points") as err:
        run_train(cfg)
    assert f"checkpoint {ckpt}" in str(err.value) and "10 x 512" in str(err.value)


def test_missing_resume_checkpoint_is_named(tiny_run, tmp_path):
    missing = tmp_path / "nowhere.ckpt"
    cfg = train_config(tiny_run.parent / "articulated", tmp_path, f"ckpt_path={missing}")
    with pytest.raises(FileNotFoundError, match=f"ckpt_path={missing} does not exist"):
        run_train(cfg)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("model.alpha=1.5", r"model.alpha must be in \[0, 1\].*got 1.5"),
        ("model.alpha=-0.1", r"model.alpha must be in \[0, 1\].*got -0.1"),
        ("model.tau=0", r"model.tau must be > 0.*got 0"),
    ],
)
def test_out_of_range_alpha_or_tau_in_the_run_config(override, message, tmp_path):
    # Hydra wraps the callback's ValueError, adding the config node it came from
    with pytest.raises(InstantiationException, match=message) as err:
        build(compose_config([override, *FAST], tmp_path))
    assert "full_key: callbacks." in str(err.value)


def test_api_refuses_a_truncated_checkpoint_and_a_one_point_cloud(tiny_run, tmp_path):
    truncated = tmp_path / "last.ckpt"
    raw = (tiny_run / "checkpoints" / "last.ckpt").read_bytes()
    truncated.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ValueError, match=f"cannot read checkpoint {truncated}"):
        multibody.load(truncated)
    with pytest.raises(FileNotFoundError, match="no checkpoint file or run directory"):
        multibody.load(tmp_path / "missing_run")
    segmenter = multibody.load(tiny_run)
    with pytest.raises(ValueError, match=r"pc1 must have shape .* N >= 2 points, got \(1, 3\)"):
        segmenter.segment(np.zeros((1, 3)), np.zeros((1, 3)))
