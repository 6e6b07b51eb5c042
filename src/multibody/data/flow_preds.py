"""Precomputed scene flow in OGC's ``flow_preds`` layout (read and write).

Multi-frame datasets (SAPIEN, OGC-DR, OGC-DRSV)::

    <root>/flow_preds/<method>.json          {"view_sel": [[0, 1], [1, 0], ...]}
    <root>/flow_preds/<method>/<scene>.npy   (len(view_sel), N, 3) float32, row i = flow of
                                             frame view_sel[i][0] towards view_sel[i][1]

KITTI-SF (two frames)::

    <root>/flow_preds/<method>/<scene>/flow1.npy   (N, 3) flow of pc1 towards pc2
    <root>/flow_preds/<method>/<scene>/flow2.npy   (N, 3) flow of pc2 towards pc1
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from multibody.data.common import (
    DataFormatError,
    PairKey,
    check_points,
    load_npy,
    load_points,
    require_file,
)
from multibody.fileio import atomic_write

#: OGC's default pair order for 4-frame scenes.
DEFAULT_VIEW_SEL: list[list[int]] = [[0, 1], [1, 0], [1, 2], [2, 1], [2, 3], [3, 2]]
#: every ordered pair of 4 frames, OGC's six first: the pairs on which the paper's authors and
#: MultiBodySync score motion on SAPIEN
ALL_VIEW_SEL: list[list[int]] = [
    *DEFAULT_VIEW_SEL, [0, 2], [2, 0], [0, 3], [3, 0], [1, 3], [3, 1]
]


def _method_dir(root: Path, method: str) -> Path:
    return Path(root) / "flow_preds" / method


def scene_flow_path(root: Path, method: str, scene: str) -> Path:
    """``<root>/flow_preds/<method>/<scene>.npy``: the flows of one multi-frame scene."""
    return _method_dir(root, method) / f"{scene}.npy"


def kitti_flow_path(root: Path, method: str, scene: str, direction: int) -> Path:
    """``<root>/flow_preds/<method>/<scene>/flow<direction>.npy`` (1: pc1 -> pc2, 2: back)."""
    if direction not in (1, 2):
        raise ValueError(f"direction must be 1 or 2, got {direction}")
    return _method_dir(root, method) / scene / f"flow{direction}.npy"


def write_view_sel(root: Path, method: str, view_sel: list[list[int]] = DEFAULT_VIEW_SEL) -> Path:
    """Write ``<root>/flow_preds/<method>.json``; returns its path."""
    text = json.dumps({"view_sel": [list(map(int, p)) for p in view_sel]})
    return atomic_write(_method_dir(root, method).with_suffix(".json"),
                        lambda handle: handle.write(text.encode()))


def read_view_sel(root: Path, method: str) -> list[tuple[int, int]]:
    """Read the pair order of ``method``'s flow files."""
    path = require_file(
        _method_dir(root, method).with_suffix(".json"), f"precomputed-flow index ({method})"
    )
    try:
        view_sel = json.loads(path.read_text())["view_sel"]
        return [(int(k), int(l)) for k, l in view_sel]
    except (ValueError, KeyError, TypeError) as err:
        raise DataFormatError(f"{path}: expected {{\"view_sel\": [[k, l], ...]}} ({err})") from err


def write_scene_flows(root: Path, method: str, scene: str, flows: np.ndarray) -> Path:
    """Write the (V, N, 3) flows of one multi-frame scene, rows in ``view_sel`` order."""
    flows = np.asarray(flows, dtype=np.float32)
    if flows.ndim != 3 or flows.shape[2] != 3:
        raise ValueError(f"scene flows must have shape (V, N, 3), got {flows.shape}")
    # crash-safe: a killed writer must leave no truncated file that an export takes as done
    return atomic_write(scene_flow_path(root, method, scene), lambda handle: np.save(handle, flows))


def read_pair_flow(
    root: Path, method: str, scene: str, k: int, l: int, num_points: int
) -> np.ndarray:
    """Flow (N, 3) of frame ``k`` towards frame ``l`` of ``scene``, checked against N points."""
    view_sel = read_view_sel(root, method)
    if (k, l) not in view_sel:
        raise DataFormatError(
            f"{_method_dir(root, method)}.json has no pair ({k}, {l}); view_sel = {view_sel}. "
            "Test time scores motion on dataset.datamodule.test_motion_pairs from this flow: "
            "write flow for those pairs, or set test_motion_pairs to pairs the files hold"
        )
    path = scene_flow_path(root, method, scene)
    flows = load_npy(path, "precomputed flow")
    if flows.ndim != 3 or flows.shape[0] != len(view_sel) or flows.shape[1:] != (num_points, 3):
        raise DataFormatError(
            f"{path}: expected shape ({len(view_sel)}, {num_points}, 3) to match the scene and "
            f"view_sel, got {flows.shape}"
        )
    return check_points(flows[view_sel.index((k, l))], f"{path} pair ({k}, {l})")


def write_kitti_flows(
    root: Path, method: str, scene: str, flow1: np.ndarray, flow2: np.ndarray
) -> Path:
    """Write KITTI-style ``flow1.npy`` / ``flow2.npy`` of one scene; returns the folder."""
    folder = kitti_flow_path(root, method, scene, 1).parent
    folder.mkdir(parents=True, exist_ok=True)
    for direction, flow in ((1, flow1), (2, flow2)):
        np.save(kitti_flow_path(root, method, scene, direction), np.asarray(flow, np.float32))
    return folder


def read_kitti_flow(
    root: Path, method: str, scene: str, direction: int, num_points: int
) -> np.ndarray:
    """KITTI flow (N, 3): ``direction`` 1 = pc1 -> pc2, 2 = pc2 -> pc1."""
    path = kitti_flow_path(root, method, scene, direction)
    return load_points(path, "precomputed flow", num_points)


class SceneFlowPreds:
    """Precomputed-flow access of a multi-frame dataset (SAPIEN, OGC-DR): one file per scene
    under ``flow_root``, rows in ``view_sel`` order. Mixed into a :class:`PairDataset`."""

    flow_root: Path
    flow_method: str
    num_points: int
    pairs: list[PairKey]

    def precomputed_flow_path(self, index: int, method: str | None = None) -> Path:
        """``<flow_root>/flow_preds/<method>/<scene>.npy`` of pair ``index``."""
        return scene_flow_path(self.flow_root, method or self.flow_method, self.pairs[index].scene)

    def load_precomputed_flow(self, index: int, method: str | None = None) -> np.ndarray:
        """Precomputed flow (N, 3) float32 of pair ``index`` (default method: ``flow_method``)."""
        key = self.pairs[index]
        return read_pair_flow(
            self.flow_root, method or self.flow_method, key.scene, key.k, key.l, self.num_points
        )
