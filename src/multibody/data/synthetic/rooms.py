"""OGC-DR-like dynamic rooms (complete and single-view) written in OGC-DR's published layout.

Follows OGC's ``build_ogcdr.py`` with procedural furniture (:mod:`multibody.data.synthetic.furniture`)
in place of ShapeNet: 4-8 objects per room whose size range shrinks as their number grows,
a room of 1 x [0.6, 1] on the ground y = -0.49, random initial yaw, then per frame a rotation
about y (probability 0.6) or x / z within +-10 degrees, re-grounding, and an xz translation of
0.02-0.04 per axis with random sign, rejected if it leaves the room or overlaps another
object (axis-aligned footprints). Each frame is a fresh dense surface sample reduced to 2048
points by farthest point sampling; no background points.

The single-view variant renders the same rooms (same seed, same scenes) with one
front-facing depth camera (open3d ``RaycastingScene``) and, as OGC's ``collect_segm.py``
does, labels each seen point by its nearest neighbour in the complete cloud of that frame.

Both write a "precomputed flow" in OGC's ``flow_preds`` layout that imitates an imperfect
unsupervised estimator (:class:`~multibody.data.synthetic.flow_errors.FlowErrors`, settings
:data:`ROOM_FLOW_ERRORS` and :data:`SINGLE_VIEW_FLOW_ERRORS`); files are named ``flowstep3d``
by default so configs written for OGC's release read them unchanged.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from multibody.data.flow_preds import DEFAULT_VIEW_SEL, write_scene_flows, write_view_sel
from multibody.data.synthetic.furniture import random_furniture
from multibody.data.ogc import pose_flow
from multibody.data.synthetic.sampling import downsample_indices, raycasting_scene
from multibody.data.synthetic.flow_errors import FlowErrors

#: OGC's object size range (largest extent) per number of objects in the room.
SCALE_RANGES: dict[int, tuple[float, float]] = {
    8: (0.2, 0.3),
    7: (0.2, 0.35),
    6: (0.25, 0.35),
    5: (0.25, 0.40),
    4: (0.25, 0.45),
}
#: The simulated estimator's errors on complete rooms (flow about 0.02-0.1), set to resemble
#: the built-in NSFP estimator's on these rooms (docs/scenes.md): a smooth field that varies
#: within an object (correlated over about 0.1), 1 % gross outliers, little jitter, and the
#: flow blurred across object boundaries over 5 cm. EPE3D about 0.013 (NSFP: 0.015).
ROOM_FLOW_ERRORS: dict[str, float] = {
    "control_points": 32,
    "bandwidth": 0.1,
    "smooth_sigma": 0.012,
    "smooth_relative": 0.1,
    "jitter_sigma": 0.002,
    "outlier_fraction": 0.01,
    "outlier_sigma": 0.03,
    "blur_radius": 0.05,
}
#: The same on single views, plus the points whose target the other frame hides (none of its
#: points within 2 cm) sent to the nearest point it shows, as a Chamfer-trained estimator does.
SINGLE_VIEW_FLOW_ERRORS: dict[str, float] = dict(ROOM_FLOW_ERRORS, occlusion_radius=0.02)
#: RNG sub-streams of one scene, so a single-view set shares its rooms with the complete set.
_ROOM, _SAMPLE, _FLOW, _VIEW = range(4)


class PlacementError(RuntimeError):
    """Objects could not be placed or moved without leaving the room or overlapping."""


@dataclass
class Room:
    """A generated room: canonical meshes (bounding box centred at the origin) and their poses.

    ``poses``: (F, n, 4, 4) float64 object-to-world; ``size``: (2,) room extent in x and z.
    """

    meshes: list[trimesh.Trimesh]
    kinds: list[str]
    poses: np.ndarray
    size: np.ndarray

    def world_meshes(self, frame: int) -> list[trimesh.Trimesh]:
        poses = self.poses[frame]
        return [m.copy().apply_transform(p) for m, p in zip(self.meshes, poses, strict=True)]


def _footprint(vertices: np.ndarray, pose: np.ndarray) -> tuple[np.ndarray, float]:
    """xz bounding box (2, 2) [min, max] and lowest y of canonical vertices under ``pose``."""
    world = vertices @ pose[:3, :3].T + pose[:3, 3]
    return np.stack([world[:, [0, 2]].min(0), world[:, [0, 2]].max(0)]), float(world[:, 1].min())


def _overlaps(box: np.ndarray, others: list[np.ndarray]) -> bool:
    return any(np.all((box[0] < o[1]) & (o[0] < box[1])) for o in others)


def _inside(box: np.ndarray, size: np.ndarray, margin: float) -> bool:
    return bool(np.all(box[0] >= -size / 2 + margin) and np.all(box[1] <= size / 2 - margin))


def _motion_rotation(
    rng: np.random.Generator, yaw_probability: float, max_angle_deg: float
) -> np.ndarray:
    """A per-frame rotation: about y with ``yaw_probability``, else about x or z (a tilt)."""
    axis = "y" if rng.random() < yaw_probability else ("x" if rng.random() < 0.5 else "z")
    angle = rng.uniform(-max_angle_deg, max_angle_deg)
    return Rotation.from_euler(axis, angle, degrees=True).as_matrix()


def build_room(
    rng: np.random.Generator,
    num_frames: int = 4,
    object_counts: tuple[int, ...] = (4, 5, 6, 7, 8),
    scale_ranges: Mapping[int, tuple[float, float]] = SCALE_RANGES,
    short_side: tuple[float, float] = (0.6, 1.0),
    ground_level: float = -0.49,
    wall_margin: float = 0.01,
    yaw_probability: float = 0.6,
    max_angle_deg: float = 10.0,
    translation: tuple[float, float] = (0.02, 0.04),
    max_tries: int = 1000,
    max_frame_tries: int = 20,
    max_rooms: int = 100,
) -> Room:
    """Draw a room and its motion (see the module docstring); retries until objects fit."""
    for _ in range(max_rooms):
        n = int(rng.choice(object_counts))
        lo, hi = scale_ranges[n]
        kinds, meshes = [], []
        for _ in range(n):
            kind, mesh = random_furniture(rng)
            kinds.append(kind)
            meshes.append(mesh.apply_scale(rng.uniform(lo, hi)))
        long_axis = int(rng.integers(2))
        size = np.ones(2)
        size[1 - long_axis] = rng.uniform(*short_side)
        try:
            poses = _place(meshes, size, rng, ground_level, wall_margin, max_tries)
            frames = [poses]
            for _ in range(1, num_frames):
                frames.append(
                    _move(
                        meshes, frames[-1], size, rng, ground_level, wall_margin,
                        yaw_probability, max_angle_deg, translation, max_tries, max_frame_tries,
                    )
                )
        except PlacementError:
            continue
        return Room(meshes, kinds, np.stack(frames), size)
    raise PlacementError(f"no room fitted its objects in {max_rooms} attempts")


def _place(
    meshes: list[trimesh.Trimesh],
    size: np.ndarray,
    rng: np.random.Generator,
    ground_level: float,
    margin: float,
    max_tries: int,
) -> np.ndarray:
    """Initial poses (n, 4, 4): random yaw, on the ground, non-overlapping footprints."""
    poses, boxes = [], []
    for mesh in meshes:
        pose = np.eye(4)
        pose[:3, :3] = Rotation.from_euler("y", rng.uniform(0, 360), degrees=True).as_matrix()
        box, low = _footprint(mesh.vertices, pose)
        pose[1, 3] = ground_level - low
        extent = box[1] - box[0]
        for _ in range(max_tries):
            corner = -size / 2 + margin + rng.random(2) * (size - extent - 2 * margin)
            candidate = np.stack([corner, corner + extent])
            if not _overlaps(candidate, boxes):
                break
        else:
            raise PlacementError("could not place an object")
        pose[[0, 2], 3] = corner - box[0]
        poses.append(pose)
        boxes.append(candidate)
    return np.stack(poses)


def _move(
    meshes: list[trimesh.Trimesh],
    poses: np.ndarray,
    size: np.ndarray,
    rng: np.random.Generator,
    ground_level: float,
    margin: float,
    yaw_probability: float,
    max_angle_deg: float,
    translation: tuple[float, float],
    max_tries: int,
    max_frame_tries: int,
) -> np.ndarray:
    """Poses of the next frame: each object rotates, is re-grounded and shifts in xz."""
    for _ in range(max_frame_tries):
        new_poses, boxes = [], []
        for mesh, old in zip(meshes, poses, strict=True):
            pose = np.eye(4)
            pose[:3, :3] = _motion_rotation(rng, yaw_probability, max_angle_deg) @ old[:3, :3]
            pose[[0, 2], 3] = old[[0, 2], 3]
            box, low = _footprint(mesh.vertices, pose)
            pose[1, 3] = ground_level - low
            for _ in range(max_tries):
                step = rng.uniform(*translation, size=2) * rng.choice([-1.0, 1.0], size=2)
                moved = box + step
                if _inside(moved, size, margin) and not _overlaps(moved, boxes):
                    break
            else:
                break  # this object is stuck: redraw the whole frame
            pose[[0, 2], 3] += step
            new_poses.append(pose)
            boxes.append(moved)
        if len(new_poses) == len(meshes):
            return np.stack(new_poses)
    raise PlacementError("could not move the objects")


def sample_complete(
    room: Room,
    frame: int,
    rng: np.random.Generator,
    num_points: int = 2048,
    dense_points: int = 30000,
) -> tuple[np.ndarray, np.ndarray]:
    """Complete cloud of one frame: area-weighted surface sample, then FPS.

    Returns points (num_points, 3) float32 and labels (num_points,) int16 in 1..n.
    """
    areas = np.array([m.area for m in room.meshes])
    counts = np.maximum(1, np.round(dense_points * areas / areas.sum()).astype(int))
    points, labels = [], []
    parts = zip(room.meshes, room.poses[frame], counts, strict=True)
    for k, (mesh, pose, count) in enumerate(parts):
        local, _ = trimesh.sample.sample_surface(mesh, int(count), seed=int(rng.integers(2**31)))
        points.append(local @ pose[:3, :3].T + pose[:3, 3])
        labels.append(np.full(len(local), k + 1, dtype=np.int16))
    dense, dense_labels = np.concatenate(points), np.concatenate(labels)
    idx = downsample_indices(dense, num_points, rng)
    return dense[idx].astype(np.float32), dense_labels[idx]


def render_depth_points(
    meshes: list[trimesh.Trimesh],
    eye: np.ndarray,
    center: np.ndarray,
    fov_deg: float,
    width_px: int,
    height_px: int,
) -> np.ndarray:
    """Points (M, 3) a pinhole depth camera at ``eye`` looking at ``center`` (y up) sees."""
    scene = raycasting_scene(meshes)
    rays = scene.create_rays_pinhole(
        fov_deg=fov_deg, center=center.tolist(), eye=eye.tolist(), up=[0.0, 1.0, 0.0],
        width_px=width_px, height_px=height_px,
    )
    t_hit = scene.cast_rays(rays)["t_hit"].numpy().reshape(-1)
    rays = rays.numpy().reshape(-1, 6)
    hit = np.isfinite(t_hit)
    return rays[hit, :3] + rays[hit, 3:] * t_hit[hit, None]


def camera_eye(
    target: tuple[float, float, float], distance: float, elevation_deg: float
) -> np.ndarray:
    """Position (3,) of a camera in front of the room (on +z) looking at ``target``."""
    elev = np.deg2rad(elevation_deg)
    return np.asarray(target, dtype=np.float64) + distance * np.array(
        [0.0, np.sin(elev), np.cos(elev)]
    )


def sample_single_view(
    room: Room,
    frame: int,
    complete_points: np.ndarray,
    complete_labels: np.ndarray,
    rng: np.random.Generator,
    num_points: int = 2048,
    camera_distance: float = 1.8,
    camera_elevation_deg: float = 0.0,
    target: tuple[float, float, float] = (0.0, -0.35, 0.0),
    fov_deg: float = 60.0,
    width_px: int = 320,
    height_px: int = 240,
) -> tuple[np.ndarray, np.ndarray]:
    """Single-view cloud of one frame: what a camera in front of the room (on +z) sees.

    The camera looks at ``target`` (just above OGC's ground) from ``camera_distance`` away,
    raised by ``camera_elevation_deg``: level by default, like the front view of open3d's
    visualiser with which OGC renders OGC-DRSV (objects hide each other more than from
    above; docs/scenes.md has the baselines at both elevations).

    Labels come from the nearest point of the frame's complete cloud, as in OGC-DRSV.
    Returns points (num_points, 3) float32 and labels (num_points,) int16.
    """
    eye = camera_eye(target, camera_distance, camera_elevation_deg)
    center = np.asarray(target, dtype=np.float64)
    seen = render_depth_points(room.world_meshes(frame), eye, center, fov_deg, width_px, height_px)
    seen = seen[downsample_indices(seen, num_points, rng)]
    _, nearest = cKDTree(complete_points).query(seen)
    return seen.astype(np.float32), complete_labels[nearest].astype(np.int16)


def _split_scenes(
    names: list[str], fractions: tuple[float, float, float], rng: np.random.Generator
) -> dict[str, list[str]]:
    """Random train/val/test partition by ``fractions``, at least one scene in each.

    The test scenes are the last of one permutation, so they do not depend on the validation
    share: raising it only moves training scenes to validation.

    Fewer than three scenes cannot be partitioned: then every split lists all of them, so that
    smoke-test sized sets still load.
    """
    if len(names) < 3:
        return {split: sorted(names) for split in ("train", "val", "test")}
    order = [names[i] for i in rng.permutation(len(names))]
    n_val = max(int(round(fractions[1] * len(names))), 1)
    n_test = min(max(int(round(fractions[2] * len(names))), 1), len(names) - n_val - 1)
    n_train = len(names) - n_val - n_test
    return {
        "train": sorted(order[:n_train]),
        "val": sorted(order[n_train : n_train + n_val]),
        "test": sorted(order[n_train + n_val :]),
    }


def generate(
    out: Path,
    scenes: int,
    seed: int,
    num_points: int = 2048,
    dense_points: int = 30000,
    split_fractions: tuple[float, float, float] = (0.65, 0.15, 0.2),
    flow_method: str = "flowstep3d",
    flow_noise: Mapping[str, float] | None = None,
    room: Mapping[str, Any] | None = None,
    camera: Mapping[str, Any] | None = None,
    single_view: bool = False,
) -> None:
    """Write ``scenes`` OGC-DR-like rooms under ``out`` (layout of :mod:`multibody.data.ogc`).

    ``flow_noise``: :class:`FlowErrors` settings over :data:`ROOM_FLOW_ERRORS` (single view:
    :data:`SINGLE_VIEW_FLOW_ERRORS`); ``room``: of :func:`build_room`.
    ``single_view`` renders the same rooms (same seed) with one depth camera (OGC-DRSV),
    ``camera`` holding keyword arguments of :func:`sample_single_view` (distance, fov, ...).
    ``split_fractions``: train / val / test. OGC-DR validates on 5 % of its scenes; 5 % of a
    few dozen generated rooms is two or three, too few to choose a checkpoint by (three
    different models once scored the same validation AP), so 15 % here.
    """
    if camera is not None and not single_view:
        raise ValueError("rooms.generate: camera settings need single_view=True")
    defaults = SINGLE_VIEW_FLOW_ERRORS if single_view else ROOM_FLOW_ERRORS
    flow_errors = FlowErrors(**{**defaults, **(flow_noise or {})})
    data_dir = Path(out) / "data"
    data_dir.mkdir(parents=True, exist_ok=True)
    names = []
    for i in range(scenes):
        streams = [np.random.default_rng([seed, i, s]) for s in (_ROOM, _SAMPLE, _FLOW, _VIEW)]
        scene = build_room(streams[_ROOM], **(room or {}))
        name = f"{len(scene.meshes):02d}_{i:06d}"  # OGC's <n_objects>_<room_id>
        folder = data_dir / name
        folder.mkdir(exist_ok=True)
        clouds = []
        for f in range(len(scene.poses)):
            pc, segm = sample_complete(scene, f, streams[_SAMPLE], num_points, dense_points)
            if single_view:
                pc, segm = sample_single_view(
                    scene, f, pc, segm, streams[_VIEW], num_points, **(camera or {})
                )
            np.save(folder / f"pc_{f:02d}.npy", pc)
            np.save(folder / f"segm_{f:02d}.npy", segm)
            np.save(folder / f"pose_{f:02d}.npy", scene.poses[f])
            clouds.append((pc, segm))
        flows = [
            flow_errors.apply(
                clouds[k][0],
                pose_flow(clouds[k][0], clouds[k][1], scene.poses[k], scene.poses[l]),
                streams[_FLOW],
                target_points=clouds[l][0],
            )
            for k, l in DEFAULT_VIEW_SEL
        ]
        write_scene_flows(out, flow_method, name, np.stack(flows))
        names.append(name)
    write_view_sel(out, flow_method, DEFAULT_VIEW_SEL)
    splits = _split_scenes(names, split_fractions, np.random.default_rng(seed))
    for split, members in splits.items():
        (data_dir / f"{split}.lst").write_text("\n".join(members))


#: The rooms of :func:`generate` (same seed, same scenes) seen by one depth camera (OGC-DRSV);
#: same options, ``camera`` included.
generate_single_view = partial(generate, single_view=True)
