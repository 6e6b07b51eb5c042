"""SAPIEN (MultiBodySync layout) loader: a hand-built fixture, bad inputs, batches, config."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf
from scipy.spatial.transform import Rotation

from multibody.data.common import Augmentation, DataFormatError
from multibody.data.sapien import EVAL_PAIRS, TRAIN_PAIRS, SapienDataModule, SapienDataset

N, F, P = 512, 4, 2
CONF = Path(__file__).resolve().parents[1] / "conf" / "dataset"


def rigid(rng: np.random.Generator, count: int, spread: float) -> np.ndarray:
    out = np.tile(np.eye(4), (count, 1, 1))
    out[:, :3, :3] = Rotation.random(count, random_state=rng.integers(1 << 31)).as_matrix()
    out[:, :3, 3] = rng.normal(0, spread, (count, 3))
    return out


def make_scene(rng: np.random.Generator) -> dict:
    """A scene written straight from numpy: the same local points every frame, so the true
    flow of frame k towards l is simply pc[l] - pc[k]."""
    local = rng.normal(0, 0.3, (N, 3))
    labels = rng.integers(1, P + 1, N)
    cams, poses = rigid(rng, F, 2.0), rigid(rng, F * P, 0.5).reshape(F, P, 4, 4)
    to_cam = np.linalg.inv(cams)[:, None] @ poses  # (F, P, 4, 4)
    per_point = to_cam[:, labels - 1]  # (F, N, 4, 4)
    pc = np.einsum("fnij,nj->fni", per_point[..., :3, :3], local) + per_point[..., :3, 3]
    trans = {"cam": cams, **{k + 1: poses[:, k] for k in range(P)}}
    return {"pc": pc.astype(np.float32), "segm": np.tile(labels, (F, 1)), "trans": trans}


def write_npz(path: Path, scene: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    holder = np.empty((), dtype=object)
    holder[()] = scene["trans"]
    np.savez(path, pc=scene["pc"], segm=scene["segm"], trans=holder)


@pytest.fixture
def fixture_root(tmp_path: Path) -> tuple[Path, dict[int, dict]]:
    rng = np.random.default_rng(0)
    folder = tmp_path / "mbs-sapien"
    scenes = {i: make_scene(rng) for i in (3, 7, 12)}
    for i, scene in scenes.items():
        write_npz(folder / "data" / f"{i:06d}.npz", scene)
    (folder / "meta.json").write_text(json.dumps({"train": [3, 7], "val": [12], "test": [12]}))
    return tmp_path, scenes


def test_hand_built_fixture_loads_with_correct_flow(fixture_root):
    root, scenes = fixture_root
    train, test = SapienDataset(root, split="train"), SapienDataset(root, split="test")
    assert [(p.scene, p.k, p.l) for p in train.pairs[:3]] == [
        ("000003", k, l) for k, l in TRAIN_PAIRS
    ]
    assert len(train) == 2 * 3 and len(test) == 4
    assert [(p.k, p.l) for p in test.pairs] == list(EVAL_PAIRS) == [(0, 1), (1, 2), (2, 3), (3, 2)]
    for ds in (train, test):
        for i, key in enumerate(ds.pairs):
            scene = scenes[int(key.scene)]
            item = ds.load_pair(i)
            np.testing.assert_allclose(item["pc1"], scene["pc"][key.k])
            np.testing.assert_array_equal(item["segm2"], scene["segm"][key.l])
            expected = scene["pc"][key.l].astype(np.float64) - scene["pc"][key.k]
            np.testing.assert_allclose(item["flow"], expected, atol=2e-5)


def test_precomputed_flow_in_ogc_layout(fixture_root):
    root, _ = fixture_root
    ds = SapienDataset(root, split="test")
    flows = np.random.default_rng(1).normal(size=(6, N, 3)).astype(np.float32)
    method_dir = root / "mbs-sapien" / "flow_preds" / "flowstep3d"
    method_dir.mkdir(parents=True)
    view_sel = [[0, 1], [1, 0], [1, 2], [2, 1], [2, 3], [3, 2]]
    (method_dir.parent / "flowstep3d.json").write_text(json.dumps({"view_sel": view_sel}))
    np.save(method_dir / "000012.npy", flows)
    assert ds.precomputed_flow_path(3) == method_dir / "000012.npy"
    np.testing.assert_array_equal(ds.load_precomputed_flow(3), flows[5])  # pair (3, 2)
    np.testing.assert_array_equal(ds.load_precomputed_flow(1, "flowstep3d"), flows[2])
    np.save(method_dir / "000012.npy", flows[:, :100])
    with pytest.raises(DataFormatError, match="000012.npy"):
        ds.load_precomputed_flow(0)
    with pytest.raises(DataFormatError, match="other"):
        ds.load_precomputed_flow(0, method="other")


def _rewrite(root: Path, change) -> Path:
    path = root / "mbs-sapien" / "data" / "000003.npz"
    with np.load(path, allow_pickle=True) as z:
        scene = {"pc": z["pc"], "segm": z["segm"], "trans": z["trans"].item()}
    change(scene)
    write_npz(path, scene)
    return path


def _set(key, value):
    return lambda s: s.__setitem__(key, value)


def _nan_point(s):
    s["pc"] = s["pc"].copy()
    s["pc"][1, 5, 2] = np.nan


def _shear(s):
    s["trans"][2] = s["trans"][2].copy()
    s["trans"][2][:, 0, 1] += 0.5


BAD_SCENES = {
    "pc shape": (_set("pc", np.zeros((4, 512, 2), np.float32)), "shape"),
    "frame count": (_set("pc", np.zeros((3, 512, 3), np.float32)), "F >= 4"),
    "point count": (_set("pc", np.zeros((4, 500, 3), np.float32)), "expected 512 points"),
    "nan point": (_nan_point, "NaN or inf"),
    "label length": (_set("segm", np.ones((4, 511), np.int64)), "match the points"),
    "label zero": (_set("segm", np.zeros((4, 512), np.int64)), ">= 1"),
    "label without pose": (_set("segm", np.full((4, 512), 3)), "poses for parts 1..2"),
    "part keys": (lambda s: s["trans"].pop(1), "integers 1..P"),
    "no cam": (lambda s: s["trans"].pop("cam"), "'cam'"),
    "non-rigid pose": (_shear, "not rigid"),
    "trans not a dict": (_set("trans", [np.eye(4)]), "must be a dict"),
}


@pytest.mark.parametrize("case", sorted(BAD_SCENES))
def test_bad_scene_files_name_the_file_and_problem(fixture_root, case):
    root, _ = fixture_root
    change, problem = BAD_SCENES[case]
    path = _rewrite(root, change)
    ds = SapienDataset(root, split="train")
    with pytest.raises(DataFormatError, match=problem) as err:
        ds[0]
    assert str(path) in str(err.value)


def test_truncated_or_keyless_npz(fixture_root):
    root, _ = fixture_root
    path = root / "mbs-sapien" / "data" / "000003.npz"
    path.write_bytes(path.read_bytes()[:300])
    with pytest.raises(DataFormatError, match="cannot read") as err:
        SapienDataset(root, split="train").load_pair(0)
    assert str(path) in str(err.value)
    np.savez(path, pc=np.zeros((4, N, 3)))
    with pytest.raises(DataFormatError, match=r"lacks key\(s\) \['segm', 'trans'\]"):
        SapienDataset(root, split="train").load_pair(0)
    np.savez(path, pc=np.zeros((4, N, 3)), segm=np.ones((4, N), int), trans=np.eye(4))
    with pytest.raises(DataFormatError, match="0-d object array"):
        SapienDataset(root, split="train").load_pair(0)


def test_bad_folders_and_meta(fixture_root, tmp_path):
    root, _ = fixture_root
    with pytest.raises(DataFormatError, match="does not exist"):
        SapienDataset(tmp_path / "nowhere")
    for pairs, message in (([[0, 1, 2]], r"two frame indices \(k, l\), got \[\[0, 1, 2\]\]"),
                           ([[1, 1]], "distinct frames")):
        with pytest.raises(ValueError, match=message):
            SapienDataset(root, split="train", view_pairs=pairs)
    meta = root / "mbs-sapien" / "meta.json"
    meta.write_text(json.dumps({"train": [3], "test": [12]}))
    with pytest.raises(DataFormatError, match="no split 'val'") as err:
        SapienDataset(root, split="val")
    assert str(meta) in str(err.value)
    meta.write_text(json.dumps({"train": [3, 99], "val": [], "test": []}))
    with pytest.raises(DataFormatError, match="000099.npz"):
        SapienDataset(root, split="train")
    meta.write_text(json.dumps({"train": ["a"], "val": [], "test": []}))
    with pytest.raises(DataFormatError, match="integer ids"):
        SapienDataset(root, split="train")
    meta.write_text("{not json")
    with pytest.raises(DataFormatError, match="cannot read"):
        SapienDataset(root, split="train")
    meta.unlink()
    with pytest.raises(DataFormatError, match="meta.json"):
        SapienDataset(root, split="train")
    dm = SapienDataModule(str(root))
    assert not dm.is_present()
    with pytest.raises(DataFormatError, match="expected layout"):
        dm.setup("fit")


def test_datamodule_batches_follow_the_contract(fixture_root):
    root, _ = fixture_root
    dm = SapienDataModule(str(root), batch_size=4, eval_batch_size=3)
    assert dm.is_present()
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    for key in ("pc1", "pc2", "flow"):
        assert batch[key].shape == (4, N, 3) and batch[key].dtype == torch.float32
    for key in ("segm1", "segm2"):
        assert batch[key].shape == (4, N) and batch[key].dtype == torch.int64
    assert batch["pair_index"].shape == (4,) and batch["pair_index"].dtype == torch.int64
    assert batch["frames"].shape == (4, 2) and batch["aug_rot"].shape == (4, 3, 3)
    pairs = dm.dataset("train").pairs
    for i, scene, frames in zip(batch["pair_index"], batch["scene"], batch["frames"], strict=True):
        assert (
            pairs[int(i)].scene == scene and [pairs[int(i)].k, pairs[int(i)].l] == frames.tolist()
        )
    assert len(next(iter(dm.val_dataloader()))["scene"]) == 3


def test_augmentation_rotates_points_and_flow_consistently(fixture_root):
    root, _ = fixture_root
    plain = SapienDataset(root, split="train")
    rotated = SapienDataset(root, split="train", augmentation=Augmentation("so3"), seed=5)
    a, b = plain[2], rotated[2]
    rot = b["aug_rot"]
    assert torch.allclose(rot @ rot.T, torch.eye(3), atol=1e-5)
    assert not torch.allclose(rot, torch.eye(3))
    for key in ("pc1", "pc2", "flow"):
        torch.testing.assert_close(b[key], a[key] @ rot.T)
    # The moved cloud (pc1 + flow) is still frame 2's surface: same labels, same pair.
    torch.testing.assert_close(b["pc1"] + b["flow"], (a["pc1"] + a["flow"]) @ rot.T)
    assert torch.equal(a["segm1"], b["segm1"])


@pytest.mark.parametrize("name", ["sapien", "articulated"])
def test_dataset_config_instantiates(name, fixture_root, tmp_path):
    root, _ = fixture_root
    cfg = OmegaConf.create(
        {
            "paths": {"data_dir": str(tmp_path)},
            "seed": 3,
            "dataset": OmegaConf.load(CONF / f"{name}.yaml"),
        }
    )
    assert set(cfg.dataset) == {"datamodule", "scale"}
    scale = OmegaConf.to_container(cfg.dataset.scale)
    assert scale == {
        "num_points": 512,
        "radius": 0.2,
        "neighbor_spread": 1,
        "rms_radius": 0.3,
        "num_slots": 8,
        "up_axis": 1,
        "flow_threshold": 0.01,
        "ignore_npoint_thresh": 0,
        "smooth_knn": 8,
        "smooth_knn_radius": 0.1,
        "smooth_knn_weight": 3.0,
        "smooth_ball": 16,
        "smooth_ball_radius": 0.2,
        "smooth_ball_weight": 1.0,
        "component_radius": 0.12,
        "min_segment_points": 20,
    }
    dm = instantiate(cfg.dataset.datamodule)
    assert isinstance(dm, SapienDataModule) and dm.batch_size == 8 and dm.seed == 3
    assert dm.num_workers == 0 and dm.augmentation.rotation == "none"
    expected = {"sapien": "sapien", "articulated": "articulated_small"}[name]
    assert dm.root == tmp_path / expected
    assert (dm.generate is None) == (name == "sapien")
    if name == "articulated":
        assert dm.generate == {"kind": "articulated", "scenes": 120, "seed": 0}
    dm.root = root  # the same config reads a dataset placed at its root
    dm.setup("test")
    assert len(dm.dataset("test")) == 4


def test_sapien_protocol_trains_on_shapepart_and_tests_on_sapien(tmp_path):
    """OGC's and the authors' SAPIEN protocol: train/val from mbs-shapepart, test from
    mbs-sapien; each split reads its own subset, and a missing one is named."""
    rng = np.random.default_rng(1)
    ids = {"mbs-shapepart": {"train": [1, 2], "val": [3], "test": []},
           "mbs-sapien": {"train": [], "val": [], "test": [5]}}
    scenes = {}
    for subset, meta in ids.items():
        for i in meta["train"] + meta["val"] + meta["test"]:
            scenes[subset, i] = make_scene(rng)
            write_npz(tmp_path / subset / "data" / f"{i:06d}.npz", scenes[subset, i])
        (tmp_path / subset / "meta.json").write_text(json.dumps(meta))
    cfg = OmegaConf.create(
        {"paths": {"data_dir": str(tmp_path)}, "seed": 0,
         "dataset": OmegaConf.load(CONF / "sapien.yaml")}
    )
    dm = instantiate(cfg.dataset.datamodule)
    dm.root = tmp_path
    dm.setup()
    assert {p.scene for p in dm.dataset("train").pairs} == {"000001", "000002"}
    assert {p.scene for p in dm.dataset("val").pairs} == {"000003"}
    assert {p.scene for p in dm.dataset("test").pairs} == {"000005"}
    np.testing.assert_array_equal(
        dm.dataset("test")[0]["pc1"].numpy(), scenes["mbs-sapien", 5]["pc"][0]
    )
    assert dm.dataset("train").folder == dm.dataset("val").folder == tmp_path / "mbs-shapepart"
    assert dm.dataset("test").folder == tmp_path / "mbs-sapien"

    (tmp_path / "mbs-shapepart" / "meta.json").unlink()
    (tmp_path / "mbs-shapepart" / "data").rename(tmp_path / "elsewhere")
    (tmp_path / "mbs-shapepart").rmdir()
    only_test = SapienDataModule(str(tmp_path), subset="mbs-shapepart", test_subset="mbs-sapien")
    only_test.setup("test")  # an evaluation-only user needs the test subset alone
    assert len(only_test.dataset("test")) == len(EVAL_PAIRS)
    with pytest.raises(DataFormatError, match="mbs-shapepart"):
        only_test.setup("fit")
    with pytest.raises(ValueError, match="test_subset"):
        SapienDataModule(str(tmp_path), test_subset="mbs-sapien", subset="mbs-shapepart",
                         generate={"kind": "articulated", "scenes": 1, "seed": 0})


def test_test_motion_pairs_add_a_second_test_loader(fixture_root):
    root, _ = fixture_root
    motion = [[0, 2], [3, 0]]
    dm = SapienDataModule(str(root), batch_size=2, test_motion_pairs=motion)
    dm.setup("test")
    seg_loader, motion_loader = dm.test_dataloader()
    assert [(p.k, p.l) for p in seg_loader.dataset.pairs] == list(EVAL_PAIRS)
    assert [(p.scene, p.k, p.l) for p in motion_loader.dataset.pairs] == [
        ("000012", 0, 2), ("000012", 3, 0)
    ]
    assert not isinstance(SapienDataModule(str(root)).test_dataloader(), list)
