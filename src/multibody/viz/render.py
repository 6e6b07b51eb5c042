"""Headless rendering of predicted parts and motions: matplotlib (Agg) PNGs and coloured PLYs.

A :class:`PairView` holds one frame pair with its predicted and ground-truth part labels and
the predicted part motions. Predicted slots are coloured like the ground-truth object they
overlap most (Hungarian matching on frame 1), so that the prediction and ground-truth panels
can be compared by colour; the same slot keeps its colour in both frames.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from scipy.optimize import linear_sum_assignment
from torch import nn


@dataclass(frozen=True)
class PairView:
    """One frame pair to draw. pc1, pc2: (N, 3); pred1, pred2, gt1, gt2: (N,) int labels
    (pred = slot ids in [0, S)); rot: (S, 3, 3), trans: (S, 3) predicted part motions."""

    name: str
    pc1: np.ndarray
    pc2: np.ndarray
    pred1: np.ndarray
    pred2: np.ndarray
    gt1: np.ndarray
    gt2: np.ndarray
    rot: np.ndarray
    trans: np.ndarray

    @property
    def num_slots(self) -> int:
        return self.rot.shape[0]


@dataclass(frozen=True)
class RenderStyle:
    """Drawing settings. ``up_axis`` is the dataset's vertical axis (0 x, 1 y, 2 z)."""

    point_size: float = 4.0
    dpi: int = 100
    panel_inches: float = 4.0
    colormap: str = "tab20"
    up_axis: int = 1
    elevation: float = 20.0
    azimuth: float = -60.0

    def __post_init__(self) -> None:
        if self.up_axis not in (0, 1, 2):
            raise ValueError(f"up_axis must be 0, 1 or 2, got {self.up_axis}")
        if self.point_size <= 0 or self.dpi < 1 or self.panel_inches <= 0:
            raise ValueError(
                f"point_size, dpi and panel_inches must be positive, got {self.point_size}, "
                f"{self.dpi}, {self.panel_inches}"
            )
        if self.colormap not in colormaps:
            raise ValueError(f"unknown matplotlib colormap {self.colormap!r}")


def palette(num: int, colormap: str = "tab20") -> np.ndarray:
    """``num`` distinct RGB colours (num, 3) in [0, 1], cycling the colormap's colours."""
    cmap = colormaps[colormap]
    count = getattr(cmap, "N", 256)
    return np.asarray(cmap(np.arange(num) % count))[:, :3]


def compress_labels(*labels: np.ndarray) -> list[np.ndarray]:
    """Map the labels of several frames jointly to 0..G-1 (same object -> same id)."""
    _, inverse = np.unique(np.concatenate(labels), return_inverse=True)
    return np.split(inverse.astype(np.int64), np.cumsum([len(x) for x in labels])[:-1])


def slot_colour_ids(pred: np.ndarray, gt: np.ndarray, num_slots: int) -> np.ndarray:
    """Colour id (S,) of every slot: the GT id it is matched to, else a fresh id past the GT ids.

    pred: (N,) slot ids in [0, S); gt: (N,) compressed GT ids in [0, G). Slots and GT objects
    are matched one-to-one maximising the shared points (Hungarian).
    """
    num_gt = int(gt.max()) + 1 if gt.size else 0
    overlap = np.zeros((num_gt, num_slots), dtype=np.int64)
    np.add.at(overlap, (gt, pred), 1)
    rows, cols = linear_sum_assignment(-overlap)
    ids = np.full(num_slots, -1, dtype=np.int64)
    matched = overlap[rows, cols] > 0
    ids[cols[matched]] = rows[matched]
    free = ids < 0
    ids[free] = num_gt + np.arange(int(free.sum()))
    return ids


def part_arrows(
    points: np.ndarray, labels: np.ndarray, rot: np.ndarray, trans: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Motion arrows of the non-empty parts: centroid c_s -> R_s c_s + t_s.

    points: (N, 3), labels: (N,) slot ids, rot: (S, 3, 3), trans: (S, 3) ->
    starts (K, 3), ends (K, 3), slots (K,) for the K slots that own points.
    """
    num_slots = rot.shape[0]
    one_hot = np.eye(num_slots, dtype=np.float64)[labels]  # (N, S)
    counts = one_hot.sum(0)
    slots = np.flatnonzero(counts)
    starts = (one_hot.T @ points)[slots] / counts[slots, None]
    ends = np.einsum("sij,sj->si", rot[slots], starts) + trans[slots]
    return starts, ends, slots


def view_colours(view: PairView, colormap: str = "tab20") -> dict[str, np.ndarray]:
    """RGB colours (N, 3) in [0, 1] of ``pred1, pred2, gt1, gt2`` and ``slots`` (S, 3)."""
    gt1, gt2 = compress_labels(view.gt1, view.gt2)
    slot_ids = slot_colour_ids(view.pred1, gt1, view.num_slots)
    num_gt = max(int(gt1.max(initial=-1)), int(gt2.max(initial=-1))) + 1
    colours = palette(max(num_gt, int(slot_ids.max()) + 1), colormap)
    return {
        "pred1": colours[slot_ids[view.pred1]],
        "pred2": colours[slot_ids[view.pred2]],
        "gt1": colours[gt1],
        "gt2": colours[gt2],
        "slots": colours[slot_ids],
    }


def _axes_order(up_axis: int) -> list[int]:
    # matplotlib draws its third axis vertically: put the dataset's up axis there
    return [a for a in range(3) if a != up_axis] + [up_axis]


def render_view(view: PairView, style: RenderStyle | None = None) -> Figure:
    """A 2 x 2 figure: frames 1 and 2 coloured by predicted part (top, with each part's motion
    arrow from its frame-1 centroid) and by ground truth (bottom)."""
    style = style or RenderStyle()
    colours = view_colours(view, style.colormap)
    starts, ends, slots = part_arrows(view.pc1, view.pred1, view.rot, view.trans)
    order = _axes_order(style.up_axis)
    both = np.concatenate([view.pc1, view.pc2, ends])
    centre = (both.max(0) + both.min(0)) / 2
    half = float((both.max(0) - both.min(0)).max()) / 2 or 1.0

    fig = Figure(figsize=(2 * style.panel_inches, 2 * style.panel_inches), dpi=style.dpi)
    FigureCanvasAgg(fig)
    panels = (
        ("frame 1: predicted parts", view.pc1, colours["pred1"], True),
        ("frame 2: predicted parts", view.pc2, colours["pred2"], True),
        ("frame 1: ground truth", view.pc1, colours["gt1"], False),
        ("frame 2: ground truth", view.pc2, colours["gt2"], False),
    )
    for i, (title, points, rgb, arrows) in enumerate(panels):
        ax = fig.add_subplot(2, 2, i + 1, projection="3d")
        ax.scatter(*points[:, order].T, c=rgb, s=style.point_size, depthshade=False, linewidths=0)
        if arrows and len(slots):
            delta = ends - starts
            ax.quiver(
                *starts[:, order].T, *delta[:, order].T, colors=colours["slots"][slots] * 0.6,
                arrow_length_ratio=0.2, linewidths=2,
            )
        for setter, axis in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), order, strict=True):
            setter(centre[axis] - half, centre[axis] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=style.elevation, azim=style.azimuth)
        ax.set_title(title, fontsize=9)
        ax.set_xticklabels([])
        ax.set_yticklabels([])
        ax.set_zticklabels([])
    fig.suptitle(view.name, fontsize=10)
    fig.tight_layout()
    return fig


def figure_to_array(fig: Figure) -> np.ndarray:
    """The rendered figure as an (H, W, 3) uint8 RGB image."""
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def write_ply(path: str | Path, points: np.ndarray, colours: np.ndarray) -> Path:
    """Write a coloured point cloud (points (N, 3), colours (N, 3) in [0, 1]) with open3d."""
    try:
        import open3d as o3d
    except ImportError as err:  # open3d needs the system library libusb-1.0-0 to import
        raise ImportError(f"writing PLY files needs open3d (open3d-cpu): {err}") from err
    path = Path(path)
    cloud = o3d.geometry.PointCloud()
    cloud.points = o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64))
    cloud.colors = o3d.utility.Vector3dVector(np.clip(colours, 0.0, 1.0).astype(np.float64))
    if not o3d.io.write_point_cloud(str(path), cloud):
        raise OSError(f"open3d could not write {path}")
    return path


def save_plys(view: PairView, out_dir: str | Path, colormap: str = "tab20") -> list[Path]:
    """Write ``<name>_frame{1,2}_{pred,gt}.ply`` (coloured as in the PNG); returns the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    colours = view_colours(view, colormap)
    return [
        write_ply(out_dir / f"{view.name}_frame{frame}_{kind}.ply", points, colours[kind + frame])
        for frame, points in (("1", view.pc1), ("2", view.pc2))
        for kind in ("pred", "gt")
    ]


def save_view(
    view: PairView, out_dir: str | Path, style: RenderStyle | None = None, ply: bool = True
) -> tuple[Figure, list[Path]]:
    """Render ``view`` to ``<out_dir>/<name>.png`` (and its PLYs with ``ply``).

    Returns the figure (for loggers) and the written paths, the PNG first.
    """
    style = style or RenderStyle()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fig = render_view(view, style)
    png = out_dir / f"{view.name}.png"
    fig.savefig(png)
    return fig, [png, *(save_plys(view, out_dir, style.colormap) if ply else [])]


@torch.no_grad()
def predict_views(net: nn.Module, batch: dict) -> list[PairView]:
    """Run ``net`` on a collated batch (``docs/contracts.md``) and return one view per pair.

    batch needs ``pc1, pc2 (B, N, 3)``, ``segm1, segm2 (B, N)``, ``frames (B, 2)`` and
    ``scene`` (B str); views are named ``<scene>_<k>-<l>``.
    """
    out = net(batch["pc1"], batch["pc2"])
    arrays = {
        "pc1": batch["pc1"], "pc2": batch["pc2"],
        "pred1": out["masks1"].argmax(-1), "pred2": out["masks2"].argmax(-1),
        "gt1": batch["segm1"], "gt2": batch["segm2"],
        "rot": out["rot"], "trans": out["trans"],
    }
    # float() undoes a bf16 autocast; labels stay integers
    arrays = {
        k: (v.float() if v.is_floating_point() else v).cpu().numpy() for k, v in arrays.items()
    }
    frames = batch["frames"].cpu().tolist()
    return [
        PairView(name=f"{scene}_{k}-{l}", **{key: value[i] for key, value in arrays.items()})
        for i, (scene, (k, l)) in enumerate(zip(batch["scene"], frames, strict=True))
    ]

