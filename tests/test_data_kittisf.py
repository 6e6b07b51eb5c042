"""KITTI-SF loader (OGC's downsampled layout) on hand-built fixtures written with numpy."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from multibody.data.common import DataFormatError
from multibody.data.flow_preds import write_kitti_flows
from multibody.data.kittisf import OGC_SPLITS, KITTISFDataModule, KITTISFDataset
from tests.data_fixtures import assert_error_names, first_item

N = 48
TRAIN, VAL = ["000000", "000001"], ["000002", "000003"]


def write_kittisf(root: Path, seed: int = 0) -> Path:
    """Downsampled KITTI-SF: float32 clouds, int64 labels (0 = background), flows both ways."""
    rng = np.random.default_rng(seed)
    for name in TRAIN + VAL:
        folder = root / "data" / name
        folder.mkdir(parents=True)
        for n in (1, 2):
            pc = (rng.normal(size=(N, 3)) * 10 + [0, 0, 20]).astype(np.float32)  # not centred
            np.save(folder / f"pc{n}.npy", pc)
            np.save(folder / f"segm{n}.npy", rng.integers(0, 3, N).astype(np.int64))
            np.save(folder / f"flow{n}.npy", rng.normal(size=(N, 3)).astype(np.float32))
        write_kitti_flows(
            root, "flowstep3d", name,
            rng.normal(size=(N, 3)).astype(np.float32), rng.normal(size=(N, 3)).astype(np.float32),
        )
    (root / "splits").mkdir()
    (root / "splits" / "train.txt").write_text("\n".join(TRAIN))
    (root / "splits" / "val.txt").write_text("\n".join(VAL) + "\n")
    return root


@pytest.fixture
def kitti(tmp_path: Path) -> Path:
    return write_kittisf(tmp_path / "kittisf")


def test_pairs_and_splits_follow_ogc(kitti: Path) -> None:
    train = KITTISFDataset(kitti, "train", num_points=N)
    test = KITTISFDataset(kitti, "test", num_points=N)
    val = KITTISFDataset(kitti, "val", num_points=N)
    assert [(p.scene, p.k, p.l) for p in train.pairs] == [("000000", 0, 1), ("000001", 0, 1)]
    assert [(p.scene, p.k, p.l) for p in test.pairs] == [
        ("000002", 0, 1), ("000002", 1, 0), ("000003", 0, 1), ("000003", 1, 0)
    ]
    assert val.scenes == VAL  # OGC tests KITTI-SF on its val list


def test_forward_and_backward_pairs_read_the_right_files(kitti: Path) -> None:
    ds = KITTISFDataset(kitti, "test", num_points=N)
    folder = kitti / "data" / "000002"
    pc1, pc2 = np.load(folder / "pc1.npy"), np.load(folder / "pc2.npy")
    center = (pc1.mean(0) + pc2.mean(0)) / 2
    fwd, bwd = ds[0], ds[1]
    np.testing.assert_allclose(fwd["pc1"].numpy(), pc1 - center, atol=1e-5)
    np.testing.assert_allclose(fwd["pc2"].numpy(), pc2 - center, atol=1e-5)
    np.testing.assert_array_equal(fwd["flow"].numpy(), np.load(folder / "flow1.npy"))
    np.testing.assert_array_equal(fwd["segm2"].numpy(), np.load(folder / "segm2.npy"))
    np.testing.assert_allclose(bwd["pc1"].numpy(), pc2 - center, atol=1e-5)
    np.testing.assert_array_equal(bwd["flow"].numpy(), np.load(folder / "flow2.npy"))
    np.testing.assert_array_equal(bwd["segm1"].numpy(), np.load(folder / "segm2.npy"))
    assert bwd["frames"].tolist() == [1, 0]


def test_decentring_can_be_switched_off(kitti: Path) -> None:
    arrays = KITTISFDataset(kitti, "train", num_points=N, decentralize=False).load_pair(0)
    np.testing.assert_array_equal(arrays["pc1"], np.load(kitti / "data" / "000000" / "pc1.npy"))


def test_precomputed_flow_per_direction(kitti: Path) -> None:
    ds = KITTISFDataset(kitti, "test", num_points=N)
    preds = kitti / "flow_preds" / "flowstep3d" / "000002"
    np.testing.assert_array_equal(ds.load_precomputed_flow(0), np.load(preds / "flow1.npy"))
    np.testing.assert_array_equal(ds.load_precomputed_flow(1), np.load(preds / "flow2.npy"))
    assert ds.precomputed_flow_path(1) == preds / "flow2.npy"


def test_datamodule_batches(kitti: Path) -> None:
    dm = KITTISFDataModule(str(kitti), batch_size=2, num_points=N)
    assert dm.is_present()
    dm.setup("test")
    batch = next(iter(dm.test_dataloader()))
    assert batch["pc1"].shape == (2, N, 3) and batch["pc1"].dtype == torch.float32
    assert batch["flow"].shape == (2, N, 3) and batch["flow"].dtype == torch.float32
    assert batch["segm1"].shape == (2, N) and batch["segm1"].dtype == torch.int64
    assert batch["pair_index"].tolist() == [0, 1]
    assert batch["frames"].tolist() == [[0, 1], [1, 0]]
    assert batch["aug_rot"].shape == (2, 3, 3) and batch["scene"] == ["000002", "000002"]


def test_datamodule_trains_both_directions_and_validates_on_ogcs_pair(kitti: Path) -> None:
    dm = KITTISFDataModule(str(kitti), num_points=N, train_view_pairs=[[0, 1], [1, 0]])
    train, val = dm.dataset("train"), dm.dataset("val")
    assert [(p.scene, p.k, p.l) for p in train.pairs] == [
        ("000000", 0, 1), ("000000", 1, 0), ("000001", 0, 1), ("000001", 1, 0)
    ]
    assert [(p.k, p.l) for p in val.pairs] == [(0, 1), (0, 1)]
    # the reverse pair: pc2 with its ground-truth flow2 and the precomputed flow2
    folder, preds = kitti / "data" / "000000", kitti / "flow_preds" / "flowstep3d" / "000000"
    np.testing.assert_array_equal(train[1]["flow"].numpy(), np.load(folder / "flow2.npy"))
    np.testing.assert_array_equal(train.load_precomputed_flow(1), np.load(preds / "flow2.npy"))


def _break(root: Path, what: str) -> None:
    folder = root / "data" / "000000"
    if what == "split":  # read as mine.txt below: no built-in list stands in for that name
        (root / "splits" / "train.txt").unlink()
    elif what == "scene":
        (root / "splits" / "train.txt").write_text("000000\n000042\n")
    elif what == "count":
        np.save(folder / "pc1.npy", np.zeros((N - 1, 3), np.float32))
    elif what == "inf":
        pc = np.load(folder / "pc2.npy")
        pc[3, 0] = np.inf
        np.save(folder / "pc2.npy", pc)
    elif what == "labels":
        np.save(folder / "segm1.npy", np.zeros(N + 2, np.int64))
    elif what == "flow":
        np.save(folder / "flow1.npy", np.zeros((N - 2, 3), np.float32))
    elif what == "truncated":
        raw = (folder / "segm1.npy").read_bytes()
        (folder / "segm1.npy").write_bytes(raw[:40])
    elif what == "preds":
        np.save(root / "flow_preds" / "flowstep3d" / "000000" / "flow1.npy", np.zeros((N, 2)))


@pytest.mark.parametrize(
    ("what", "names"),
    [
        ("split", ["splits/mine.txt", "missing split file"]),
        ("scene", ["train.txt", "000042", "without a folder"]),
        ("count", ["pc1.npy", f"expected {N} points"]),
        ("inf", ["pc2.npy", "NaN or inf"]),
        ("labels", ["segm1.npy", "to match the points"]),
        ("flow", ["flow1.npy", f"expected {N} points"]),
        ("truncated", ["segm1.npy", "cannot read"]),
        ("preds", ["flow_preds/flowstep3d/000000/flow1.npy", "shape (N, 3)"]),
    ],
)
def test_bad_input_names_file_and_problem(kitti: Path, what: str, names: list[str]) -> None:
    _break(kitti, what)
    files = {"train": "mine.txt"} if what == "split" else None
    assert_error_names(names, lambda: first_item(
        KITTISFDataset(kitti, "train", num_points=N, split_files=files), what == "preds"
    ))


def test_missing_split_files_mean_ogcs_lists(kitti: Path, tmp_path: Path) -> None:
    """OGC's data carries no split files (its loader reads them from its code tree): without
    ``<root>/splits`` the loader uses OGC's train 000000-000099 and val 000100-000199; a
    file there, or an absolute path, takes precedence."""
    assert OGC_SPLITS["train.txt"][0] == "000000" and OGC_SPLITS["train.txt"][-1] == "000099"
    assert OGC_SPLITS["val.txt"] == tuple(f"{i:06d}" for i in range(100, 200))
    (tmp_path / "lists").mkdir()  # the fixture's own train list, kept as an absolute path
    (kitti / "splits" / "train.txt").rename(tmp_path / "lists" / "train.txt")
    (kitti / "splits" / "val.txt").unlink()
    # a scene folder the built-in list names but the data lacks is an error naming both
    missing = r"OGC's split train.txt \(no .*splits/train.txt\) lists 96 .*folder.*'000004"
    with pytest.raises(DataFormatError, match=missing):
        KITTISFDataset(kitti, "train", num_points=N)
    for i in range(200):
        (kitti / "data" / f"{i:06d}").mkdir(exist_ok=True)
    assert KITTISFDataset(kitti, "train", num_points=N).scenes == list(OGC_SPLITS["train.txt"])
    test = KITTISFDataset(kitti, "test", num_points=N)
    assert test.scenes == list(OGC_SPLITS["val.txt"]) and len(test.pairs) == 200
    # one list replaced alone, the others stay OGC's
    own = {"train": str(tmp_path / "lists" / "train.txt")}
    assert KITTISFDataset(kitti, "train", num_points=N, split_files=own).scenes == TRAIN
    assert KITTISFDataset(kitti, "test", num_points=N, split_files=own).scenes == list(
        OGC_SPLITS["val.txt"])
    # real data (no generate) is present without split files, not without its data folder;
    # generated data needs them
    assert KITTISFDataModule(str(kitti), num_points=N).is_present()
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataFormatError, match="does not hold this dataset"):
        KITTISFDataModule(str(tmp_path / "empty"), num_points=N).setup("fit")
    generated = {"kind": "traffic", "scenes": 2, "seed": 0}
    assert not KITTISFDataModule(str(kitti), num_points=N, generate=generated).is_present()


def test_missing_root_and_bad_pairs(tmp_path: Path, kitti: Path) -> None:
    with pytest.raises(DataFormatError, match="does not exist"):
        KITTISFDataset(tmp_path / "nowhere", "train")
    with pytest.raises(ValueError, match="must be"):
        KITTISFDataset(kitti, "train", num_points=N, pairs=[(0, 2)])
