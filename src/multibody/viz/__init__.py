"""Visualisation: predicted parts and motions as PNGs / PLYs, a CLI and a training callback.

``python -m multibody.viz RUN_DIR_OR_CKPT --scene ID [--out DIR] [--split test]``
"""

from multibody.viz.callback import RenderCallback
from multibody.viz.render import (
    PairView,
    RenderStyle,
    part_arrows,
    predict_views,
    render_view,
    save_plys,
    save_view,
    slot_colour_ids,
    view_colours,
    write_ply,
)

__all__ = [
    "PairView",
    "RenderCallback",
    "RenderStyle",
    "part_arrows",
    "predict_views",
    "render_view",
    "save_plys",
    "save_view",
    "slot_colour_ids",
    "view_colours",
    "write_ply",
]
