"""Room generators (OGC-DR / OGC-DRSV layout): files, motion, geometry, partiality, noise."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
import torch
from scipy.spatial import cKDTree

from multibody.data.ogc import OGCDRDataModule, OGCDRDataset, pose_flow
from multibody.data.synthetic.furniture import FURNITURE_KINDS, make_furniture
from multibody.data.synthetic.rooms import (
    _split_scenes,
    build_room,
    camera_eye,
    generate,
    generate_single_view,
)
from multibody.data.synthetic.sampling import raycasting_scene
from tests.data_fixtures import first_train_batch

SEED, SCENES = 7, 3


@pytest.fixture(scope="module")
def rooms(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rooms")
    generate(out, SCENES, SEED)
    return out


@pytest.fixture(scope="module")
def rooms_sv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rooms_sv")
    generate_single_view(out, SCENES, SEED)
    return out


def _scene_dirs(root: Path) -> list[Path]:
    return sorted(p for p in (root / "data").iterdir() if p.is_dir())


def _room_of(folder: Path):
    """Rebuild a scene's meshes from the generator's room stream (names end in the room id)."""
    return build_room(np.random.default_rng([SEED, int(folder.name.split("_")[1]), 0]))


def _occluded(scene, eye: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Whether something lies between the camera at ``eye`` and each point (N,) bool."""
    offset = points - eye
    dist = np.linalg.norm(offset, axis=1)
    rays = np.concatenate([np.broadcast_to(eye, points.shape), offset / dist[:, None]], 1)
    t_hit = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
    return t_hit < dist - 2e-3


@pytest.mark.parametrize("fixture", ["rooms", "rooms_sv"])
def test_published_names_dtypes_shapes(fixture: str, request: pytest.FixtureRequest) -> None:
    root = request.getfixturevalue(fixture)
    scenes = _scene_dirs(root)
    assert len(scenes) == SCENES
    listed = []
    for split in ("train", "val", "test"):
        listed += (root / "data" / f"{split}.lst").read_text().split("\n")
    assert sorted(listed) == [p.name for p in scenes]  # a partition of the scenes
    view_sel = json.loads((root / "flow_preds" / "flowstep3d.json").read_text())["view_sel"]
    assert view_sel == [[0, 1], [1, 0], [1, 2], [2, 1], [2, 3], [3, 2]]
    for folder in scenes:
        n_obj = int(folder.name[:2])
        assert 4 <= n_obj <= 8 and sorted(p.name for p in folder.iterdir()) == sorted(
            f"{kind}_{f:02d}.npy" for kind in ("pc", "segm", "pose") for f in range(4)
        )
        for f in range(4):
            pc, segm = np.load(folder / f"pc_{f:02d}.npy"), np.load(folder / f"segm_{f:02d}.npy")
            pose = np.load(folder / f"pose_{f:02d}.npy")
            assert pc.dtype == np.float32 and pc.shape == (2048, 3)
            assert segm.dtype == np.int16 and segm.shape == (2048,)
            assert pose.dtype == np.float64 and pose.shape == (n_obj, 4, 4)
            assert segm.min() >= 1 and segm.max() <= n_obj
        preds = np.load(root / "flow_preds" / "flowstep3d" / f"{folder.name}.npy")
        assert preds.dtype == np.float32 and preds.shape == (6, 2048, 3)


def test_motion_statistics_and_ground(rooms: Path) -> None:
    for folder in _scene_dirs(rooms):
        poses = np.stack([np.load(folder / f"pose_{f:02d}.npy") for f in range(4)])
        pcs = np.stack([np.load(folder / f"pc_{f:02d}.npy") for f in range(4)])
        np.testing.assert_allclose(pcs[..., 1].min(axis=1), -0.49, atol=0.02)  # on the ground
        rel = poses[1:] @ np.linalg.inv(poses[:-1])
        cos = (np.trace(rel[..., :3, :3], axis1=-2, axis2=-1) - 1) / 2
        angle = np.degrees(np.arccos(np.clip(cos, -1, 1)))
        assert angle.max() <= 10.0 + 1e-6
        step = np.abs(np.diff(poses[..., [0, 2], 3], axis=0))
        assert step.min() >= 0.02 - 1e-9 and step.max() <= 0.04 + 1e-9


def test_gt_flow_moves_points_onto_their_object_in_the_next_frame(rooms: Path) -> None:
    for folder in _scene_dirs(rooms):
        room = _room_of(folder)
        pose0, pose1 = np.load(folder / "pose_00.npy"), np.load(folder / "pose_01.npy")
        np.testing.assert_array_equal(pose0, room.poses[0])
        pc, segm = np.load(folder / "pc_00.npy"), np.load(folder / "segm_00.npy")
        moved = pc + pose_flow(pc, segm, pose0, pose1)
        meshes = room.world_meshes(1)
        for k, mesh in enumerate(meshes):
            own = segm == k + 1
            dist = raycasting_scene([mesh]).compute_distance(o3d.core.Tensor(moved[own])).numpy()
            assert dist.max() < 1e-4
            stale = raycasting_scene([mesh]).compute_distance(o3d.core.Tensor(pc[own])).numpy()
            assert stale.max() > 5e-3  # the objects really moved (in-plane slides stay on)


def test_determinism_per_seed(rooms: Path, tmp_path: Path) -> None:
    generate(tmp_path / "again", 1, SEED)
    generate(tmp_path / "other", 1, SEED + 1)
    first = next(p for p in _scene_dirs(rooms) if p.name.endswith("_000000"))
    again = tmp_path / "again" / "data" / first.name
    for name in ("pc_02.npy", "segm_02.npy", "pose_03.npy"):
        assert (first / name).read_bytes() == (again / name).read_bytes()
    other = _scene_dirs(tmp_path / "other")[0]
    assert not np.array_equal(np.load(first / "pc_00.npy"), np.load(other / "pc_00.npy"))


def test_single_view_shares_rooms_and_is_partial(rooms: Path, rooms_sv: Path) -> None:
    eye = camera_eye((0.0, -0.35, 0.0), 1.8, 0.0)  # sample_single_view's default camera
    for full, sv in zip(_scene_dirs(rooms), _scene_dirs(rooms_sv), strict=True):
        assert full.name == sv.name
        np.testing.assert_array_equal(np.load(full / "pose_02.npy"), np.load(sv / "pose_02.npy"))
        scene = raycasting_scene(_room_of(full).world_meshes(2))
        assert _occluded(scene, eye, np.load(sv / "pc_02.npy")).mean() < 0.01
        assert _occluded(scene, eye, np.load(full / "pc_02.npy")).mean() > 0.3


def test_single_view_labels_come_from_the_nearest_complete_point(rooms: Path, rooms_sv: Path):
    full, sv = _scene_dirs(rooms)[0], _scene_dirs(rooms_sv)[0]
    complete = np.load(full / "pc_01.npy")
    _, nearest = cKDTree(complete).query(np.load(sv / "pc_01.npy"))
    expected = np.load(full / "segm_01.npy")[nearest]
    np.testing.assert_array_equal(np.load(sv / "segm_01.npy"), expected)


def test_precomputed_flow_is_imperfect_but_useful(rooms: Path) -> None:
    ds = OGCDRDataset(rooms, "train")
    epe, gt_norm = [], []
    for index in range(len(ds)):
        gt = ds.load_pair(index)["flow"]
        epe.append(np.linalg.norm(ds.load_precomputed_flow(index) - gt, axis=1).mean())
        gt_norm.append(np.linalg.norm(gt, axis=1).mean())
    assert 0.005 < np.mean(epe) < 0.03 < np.mean(gt_norm)


@pytest.mark.parametrize("kind", FURNITURE_KINDS)
def test_furniture_is_normalised(kind: str) -> None:
    mesh = make_furniture(kind, np.random.default_rng(1))
    lo, hi = mesh.bounds
    np.testing.assert_allclose((lo + hi) / 2, 0, atol=1e-9)
    assert (hi - lo).max() == pytest.approx(1.0) and mesh.area > 0


def test_datamodule_generates_on_first_use(tmp_path: Path) -> None:
    dm = OGCDRDataModule(
        str(tmp_path / "rooms_small"), batch_size=2,
        generate={"kind": "rooms", "scenes": 2, "seed": 0},
    )
    batch = first_train_batch(dm)
    assert batch["pc1"].shape == (2, 2048, 3) and batch["segm1"].dtype == torch.int64
    assert batch["flow"].abs().sum() > 0


def test_validation_share_moves_training_scenes_only():
    names = [f"04_{i:06d}" for i in range(60)]
    small = _split_scenes(names, (0.75, 0.05, 0.2), np.random.default_rng(0))
    large = _split_scenes(names, (0.65, 0.15, 0.2), np.random.default_rng(0))
    assert large["test"] == small["test"]
    assert set(small["val"]) < set(large["val"]) and set(large["train"]) < set(small["train"])
    assert (len(small["val"]), len(large["val"])) == (3, 9)
