"""Visualisation: colour matching, motion arrows, headless PNGs, PLY round trip, CLI."""

import itertools
from types import SimpleNamespace

import numpy as np
import open3d as o3d
import pytest

from multibody.data.common import PairKey
from multibody.viz import (
    PairView,
    RenderCallback,
    RenderStyle,
    part_arrows,
    render_view,
    save_view,
    slot_colour_ids,
    view_colours,
    write_ply,
)
from multibody.viz.callback import first_pair_of_scenes, object3d_array
from multibody.viz.cli import main, visualise_scene
from multibody.viz.render import compress_labels, figure_to_array


def random_rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    return q * np.linalg.det(q)


def make_view(n: int = 60, slots: int = 4, seed: int = 0) -> PairView:
    rng = np.random.default_rng(seed)
    gt = rng.integers(0, 3, n) * 10 + 5  # arbitrary label values 5, 15, 25
    pred = rng.integers(0, slots, n)
    pc1 = rng.standard_normal((n, 3))
    return PairView(
        name="scene_0-1",
        pc1=pc1,
        pc2=pc1 + 0.1,
        pred1=pred,
        pred2=pred[::-1].copy(),
        gt1=gt,
        gt2=gt,
        rot=np.stack([random_rotation(rng) for _ in range(slots)]),
        trans=rng.standard_normal((slots, 3)),
    )


def brute_force_overlap(pred, gt, slots):
    """The best total overlap over every one-to-one slot -> GT assignment."""
    num_gt = int(gt.max()) + 1
    best = 0
    for perm in itertools.permutations(range(slots), min(num_gt, slots)):
        best = max(best, sum(int(((gt == g) & (pred == s)).sum()) for g, s in enumerate(perm)))
    return best


@pytest.mark.parametrize("seed", range(5))
def test_slot_colour_ids_maximise_overlap(seed):
    rng = np.random.default_rng(seed)
    slots = 4
    gt, pred = rng.integers(0, 3, 50), rng.integers(0, slots, 50)
    ids = slot_colour_ids(pred, gt, slots)
    assert len(set(ids.tolist())) == slots  # one colour per slot
    total = sum(int(((gt == g) & (pred == s)).sum()) for s, g in enumerate(ids) if g < 3)
    assert total == brute_force_overlap(pred, gt, slots)
    assert (ids[ids >= 3] >= 3).all()  # unmatched slots get colours no GT object has


def test_perfect_prediction_is_drawn_in_the_ground_truth_colours():
    view = make_view()
    perm = np.array([2, 0, 3, 1])  # slots are an arbitrary relabelling of the objects
    gt1, _ = compress_labels(view.gt1, view.gt2)
    perfect = PairView(**{**view.__dict__, "pred1": perm[gt1], "pred2": perm[gt1]})
    colours = view_colours(perfect)
    np.testing.assert_array_equal(colours["pred1"], colours["gt1"])
    np.testing.assert_array_equal(colours["pred2"], colours["gt2"])


def test_a_slot_keeps_its_colour_in_both_frames():
    view = make_view()
    colours = view_colours(view)
    for slot in range(view.num_slots):
        got1 = colours["pred1"][view.pred1 == slot]
        got2 = colours["pred2"][view.pred2 == slot]
        assert (got1 == colours["slots"][slot]).all() and (got2 == colours["slots"][slot]).all()


def test_part_arrows_match_a_per_part_loop():
    view = make_view()
    labels = view.pred1.copy()
    labels[labels == 2] = 1  # slot 2 empty: no arrow
    starts, ends, slots = part_arrows(view.pc1, labels, view.rot, view.trans)
    assert slots.tolist() == [0, 1, 3]
    for start, end, s in zip(starts, ends, slots, strict=True):
        centroid = view.pc1[labels == s].mean(0)
        np.testing.assert_allclose(start, centroid, atol=1e-12)
        np.testing.assert_allclose(end, view.rot[s] @ centroid + view.trans[s], atol=1e-12)


def test_render_view_is_a_headless_image_of_the_requested_size():
    style = RenderStyle(dpi=40, panel_inches=2.0, up_axis=2)
    image = figure_to_array(render_view(make_view(), style))
    assert image.shape == (160, 160, 3) and image.dtype == np.uint8
    assert image.std() > 10  # something was drawn


def test_render_style_rejects_bad_values():
    with pytest.raises(ValueError, match="up_axis"):
        RenderStyle(up_axis=3)
    with pytest.raises(ValueError, match="colormap"):
        RenderStyle(colormap="no-such-map")


def test_ply_round_trip(tmp_path):
    view = make_view()
    colours = view_colours(view)["pred1"]
    path = write_ply(tmp_path / "cloud.ply", view.pc1, colours)
    cloud = o3d.io.read_point_cloud(str(path))
    np.testing.assert_allclose(np.asarray(cloud.points), view.pc1, atol=1e-6)
    np.testing.assert_allclose(np.asarray(cloud.colors), colours, atol=1 / 255)


def test_save_view_writes_png_and_four_plys(tmp_path):
    fig, paths = save_view(make_view(), tmp_path, RenderStyle(dpi=30), ply=True)
    assert [p.name for p in paths] == [
        "scene_0-1.png",
        "scene_0-1_frame1_pred.ply",
        "scene_0-1_frame1_gt.ply",
        "scene_0-1_frame2_pred.ply",
        "scene_0-1_frame2_gt.ply",
    ]
    assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert figure_to_array(fig).shape[:2] == (240, 240)


def test_cli_renders_every_pair_of_a_scene(tiny_run, tmp_path, capsys):  # noqa: F811
    main([str(tiny_run), "--scene", "000006", "--out", str(tmp_path), "--dpi", "30"])
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert pngs == ["000006_0-1.png", "000006_1-2.png", "000006_2-3.png", "000006_3-2.png"]
    assert len(list(tmp_path.glob("*.ply"))) == 4 * len(pngs)
    assert capsys.readouterr().out.count(".png") == len(pngs)
    cloud = o3d.io.read_point_cloud(str(tmp_path / "000006_0-1_frame2_gt.ply"))
    assert len(cloud.points) == 512 and cloud.has_colors()


def test_cli_default_out_dir_and_unknown_scene(tiny_run):  # noqa: F811
    paths = visualise_scene(tiny_run, "000005", split="val", which="last", ply=False, dpi=20)
    assert {p.parent for p in paths} == {tiny_run / "viz"} and len(paths) == 4
    with pytest.raises(ValueError, match=r"'nope' is not in the test split; its scenes: 000006"):
        visualise_scene(tiny_run, "nope")


def test_callback_helpers():
    pairs = [PairKey("a", 0, 1), PairKey("a", 1, 2), PairKey("b", 0, 1), PairKey("c", 0, 1)]
    assert first_pair_of_scenes(pairs, 2) == [0, 2]
    assert first_pair_of_scenes(pairs, 9) == [0, 2, 3]
    arr = object3d_array(np.zeros((2, 3)), np.array([[1.0, 0.5, 0.0], [0.0, 0.0, 1.0]]))
    np.testing.assert_array_equal(arr[:, 3:], [[255, 128, 0], [0, 0, 255]])
    callback = RenderCallback(every_n_epochs=2)
    trainer = SimpleNamespace(sanity_checking=False, is_global_zero=True, current_epoch=0)
    assert not callback._due(trainer)
    trainer.current_epoch = 1
    assert callback._due(trainer)
    trainer.is_global_zero = False
    assert not callback._due(trainer)
    with pytest.raises(ValueError, match="every_n_epochs"):
        RenderCallback(every_n_epochs=0)
