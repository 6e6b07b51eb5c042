"""OGC-DR / OGC-DRSV loader on hand-built fixtures written directly with numpy."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from multibody.data.common import Augmentation, DataFormatError
from multibody.data.ogc import OGCDRDataModule, OGCDRDataset
from multibody.training.module import reverse_pair_index
from tests.data_fixtures import assert_error_names, first_item

N = 64
N_OBJ = 3
SCENES = {"train": ["03_000000", "03_000001"], "val": ["03_000002"], "test": ["03_000003"]}


def _poses(rng: np.random.Generator, n_obj: int) -> np.ndarray:
    poses = np.tile(np.eye(4), (n_obj, 1, 1))
    poses[:, :3, :3] = Rotation.random(n_obj, random_state=int(rng.integers(1000))).as_matrix()
    poses[:, :3, 3] = rng.normal(size=(n_obj, 3))
    return poses


def write_ogcdr(root: Path, seed: int = 0) -> Path:
    """An OGC-DR dataset in the published layout: float32 points, int16 labels, float64 poses."""
    rng = np.random.default_rng(seed)
    data = root / "data"
    for split, names in SCENES.items():
        for name in names:
            folder = data / name
            folder.mkdir(parents=True)
            for f in range(4):
                np.save(folder / f"pc_{f:02d}.npy", rng.normal(size=(N, 3)).astype(np.float32))
                labels = rng.integers(1, N_OBJ + 1, N).astype(np.int16)
                np.save(folder / f"segm_{f:02d}.npy", labels)
                np.save(folder / f"pose_{f:02d}.npy", _poses(rng, N_OBJ))
        (data / f"{split}.lst").parent.mkdir(parents=True, exist_ok=True)
        (data / f"{split}.lst").write_text("\n".join(names))  # OGC writes no final newline
    preds = root / "flow_preds"
    (preds / "flowstep3d").mkdir(parents=True)
    view_sel = [[0, 1], [1, 0], [1, 2], [2, 1], [2, 3], [3, 2]]
    (preds / "flowstep3d.json").write_text(json.dumps({"view_sel": view_sel}))
    for names in SCENES.values():
        for name in names:
            flows = rng.normal(size=(6, N, 3)).astype(np.float32)
            np.save(preds / "flowstep3d" / f"{name}.npy", flows)
    return root


def reference_flow(pc: np.ndarray, segm: np.ndarray, pose_a: np.ndarray, pose_b: np.ndarray):
    """Slow per-point reference of OGC's compute_flow: pose_b[k] pose_a[k]^-1 p - p."""
    out = np.zeros_like(pc, dtype=np.float64)
    for i, (p, label) in enumerate(zip(pc, segm, strict=True)):
        rel = pose_b[label - 1] @ np.linalg.inv(pose_a[label - 1])
        out[i] = (rel @ np.append(p, 1.0))[:3] - p
    return out


@pytest.fixture
def ogcdr(tmp_path: Path) -> Path:
    return write_ogcdr(tmp_path / "ogc_dr")


def test_pairs_follow_ogc(ogcdr: Path) -> None:
    train = OGCDRDataset(ogcdr, "train", num_points=N)
    test = OGCDRDataset(ogcdr, "test", num_points=N)
    assert [(p.scene, p.k, p.l) for p in train.pairs[:3]] == [
        ("03_000000", 0, 1), ("03_000000", 1, 2), ("03_000000", 2, 3)
    ]
    assert len(train) == 2 * 3
    assert [(p.k, p.l) for p in test.pairs] == [(0, 1), (1, 2), (2, 3), (3, 2)]


def test_flow_matches_slow_reference(ogcdr: Path) -> None:
    ds = OGCDRDataset(ogcdr, "test", num_points=N)
    index = 3  # pair (3, 2): also checks the backward direction
    key = ds.pairs[index]
    folder = ogcdr / "data" / key.scene
    pc = np.load(folder / "pc_03.npy")
    segm = np.load(folder / "segm_03.npy")
    expected = reference_flow(
        pc, segm, np.load(folder / "pose_03.npy"), np.load(folder / "pose_02.npy")
    )
    item = ds[index]
    np.testing.assert_allclose(item["flow"].numpy(), expected, atol=1e-4)
    np.testing.assert_array_equal(item["pc1"].numpy(), pc)
    np.testing.assert_array_equal(item["segm2"].numpy(), np.load(folder / "segm_02.npy"))
    assert item["frames"].tolist() == [3, 2]


def test_background_label_zero_stays_static(ogcdr: Path) -> None:
    folder = ogcdr / "data" / "03_000000"
    segm = np.load(folder / "segm_00.npy")
    segm[:5] = 0
    np.save(folder / "segm_00.npy", segm)
    flow = OGCDRDataset(ogcdr, "train", num_points=N).load_pair(0)["flow"]
    assert np.all(flow[:5] == 0)
    assert np.abs(flow[5:]).sum() > 0


def test_decentralize_subtracts_mean_of_both_frames(ogcdr: Path) -> None:
    arrays = OGCDRDataset(ogcdr, "train", num_points=N, decentralize=True).load_pair(0)
    center = (arrays["pc1"].mean(0) + arrays["pc2"].mean(0)) / 2
    np.testing.assert_allclose(center, 0, atol=1e-6)


def test_precomputed_flow_row_of_the_pair(ogcdr: Path) -> None:
    ds = OGCDRDataset(ogcdr, "test", num_points=N)
    index = 3  # (3, 2) is row 5 of view_sel
    stored = np.load(ds.precomputed_flow_path(index))
    np.testing.assert_array_equal(ds.load_precomputed_flow(index), stored[5])
    assert ds.precomputed_flow_path(index).name == "03_000003.npy"


def test_datamodule_batches(ogcdr: Path) -> None:
    dm = OGCDRDataModule(
        str(ogcdr), batch_size=2, num_points=N,
        augmentation=Augmentation(rotation="up", up_axis=1), seed=3,
    )
    assert dm.is_present()
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    assert batch["pc1"].shape == (2, N, 3) and batch["pc1"].dtype == torch.float32
    assert batch["pc2"].shape == (2, N, 3) and batch["flow"].shape == (2, N, 3)
    assert batch["segm1"].shape == (2, N) and batch["segm1"].dtype == torch.int64
    assert batch["segm2"].dtype == torch.int64
    assert batch["pair_index"].shape == (2,) and batch["pair_index"].dtype == torch.int64
    assert batch["frames"].shape == (2, 2)
    assert batch["aug_rot"].shape == (2, 3, 3)
    assert not torch.allclose(batch["aug_rot"][0], torch.eye(3))
    assert len(batch["scene"]) == 2 and all(isinstance(s, str) for s in batch["scene"])
    test_batch = next(iter(dm.test_dataloader()))
    assert torch.equal(test_batch["aug_rot"][0], torch.eye(3))  # no augmentation at test time


def test_train_view_pairs_set_the_training_pairs_only(ogcdr: Path) -> None:
    both = [(0, 1), (1, 0), (1, 2), (2, 1), (2, 3), (3, 2)]
    dm = OGCDRDataModule(str(ogcdr), num_points=N, train_view_pairs=[list(p) for p in both])
    train, val, test = (dm.dataset(split) for split in ("train", "val", "test"))
    assert [(p.k, p.l) for p in train.pairs[:6]] == both and len(train) == 2 * 6
    # every training pair's frame 2 finds its reverse pair (the module's second loss term)
    assert (reverse_pair_index(train.pairs) >= 0).all()
    assert [(p.k, p.l) for p in val.pairs[:3]] == [(0, 1), (1, 2), (2, 3)]
    assert [(p.k, p.l) for p in test.pairs[:4]] == [(0, 1), (1, 2), (2, 3), (3, 2)]
    # the reverse pair's precomputed flow is the flow_preds row of (l, k)
    stored = np.load(train.precomputed_flow_path(1))
    np.testing.assert_array_equal(train.load_precomputed_flow(1), stored[1])


def test_datamodule_absent_without_split_files(tmp_path: Path) -> None:
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "train.lst").write_text("a")
    assert not OGCDRDataModule(str(tmp_path)).is_present()


def _break(root: Path, what: str) -> None:
    folder = root / "data" / "03_000000"
    if what == "split":
        (root / "data" / "train.lst").unlink()
    elif what == "scene":
        (root / "data" / "train.lst").write_text("03_000000\n03_999999\n")
    elif what == "shape":
        np.save(folder / "pc_00.npy", np.zeros((N, 2), np.float32))
    elif what == "count":
        np.save(folder / "pc_00.npy", np.zeros((N + 1, 3), np.float32))
    elif what == "nan":
        pc = np.load(folder / "pc_00.npy")
        pc[7, 1] = np.nan
        np.save(folder / "pc_00.npy", pc)
    elif what == "labels":
        np.save(folder / "segm_00.npy", np.ones(N - 1, np.int16))
    elif what == "pose_row":
        segm = np.load(folder / "segm_00.npy")
        segm[0] = N_OBJ + 1
        np.save(folder / "segm_00.npy", segm)
    elif what == "pose_shape":
        np.save(folder / "pose_00.npy", np.zeros((N_OBJ, 3, 4)))
    elif what == "truncated":
        raw = (folder / "pc_00.npy").read_bytes()
        (folder / "pc_00.npy").write_bytes(raw[: len(raw) // 2])
    elif what == "flow":
        np.save(root / "flow_preds" / "flowstep3d" / "03_000000.npy", np.zeros((6, N - 4, 3)))


@pytest.mark.parametrize(
    ("what", "names"),
    [
        ("split", ["train.lst", "missing split file"]),
        ("scene", ["train.lst", "03_999999", "without a folder"]),
        ("shape", ["pc_00.npy", "shape (N, 3)"]),
        ("count", ["pc_00.npy", f"expected {N} points"]),
        ("nan", ["pc_00.npy", "NaN or inf", "index 7"]),
        ("labels", ["segm_00.npy", "to match the points"]),
        ("pose_row", ["segm_00.npy", f"label {N_OBJ + 1} has no pose row", "pose_00.npy"]),
        ("pose_shape", ["pose_00.npy", "(n, 4, 4)"]),
        ("truncated", ["pc_00.npy", "cannot read"]),
        ("flow", ["03_000000.npy", "expected shape (6, 64, 3)"]),
    ],
)
def test_bad_input_names_file_and_problem(ogcdr: Path, what: str, names: list[str]) -> None:
    _break(ogcdr, what)
    assert_error_names(
        names, lambda: first_item(OGCDRDataset(ogcdr, "train", num_points=N), what == "flow")
    )


def test_missing_root_names_layout(tmp_path: Path) -> None:
    with pytest.raises(DataFormatError, match=r"does not exist.*train,val,test\}\.lst"):
        OGCDRDataset(tmp_path / "nowhere", "train")
    dm = OGCDRDataModule(str(tmp_path / "nowhere"))
    with pytest.raises(DataFormatError, match="nowhere"):
        dm.setup("fit")
