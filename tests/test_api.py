"""``multibody.load(...).segment(pc1, pc2)``: numpy in, masks / labels / part motions out."""

import subprocess
import sys

import numpy as np
import pytest
import torch
from hydra.utils import instantiate

import multibody
from multibody.api import Segmenter, check_cloud_pair
from multibody.export import export
from multibody.geometry import split_disconnected_slots

N = 48


@pytest.fixture(scope="module")
def segmenter(tiny_run, tmp_path_factory):  # noqa: F811
    return multibody.load(export(tiny_run, tmp_path_factory.mktemp("export") / "model.pt"))


def clouds(b: int | None = None, n: int = N) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    shape = (n, 3) if b is None else (b, n, 3)
    pc1 = 0.3 * rng.standard_normal(shape)
    return pc1, pc1 + 0.02 * rng.standard_normal(shape)


def reference_flow(points, masks, rot, trans):
    """sum_s m_is (R_s p_i + t_s) - p_i, one point and one part at a time."""
    flow = np.zeros_like(points)
    for i, p in enumerate(points):
        for s in range(masks.shape[1]):
            flow[i] += masks[i, s] * (rot[s] @ p + trans[s])
        flow[i] -= p
    return flow


def test_segment_unbatched_outputs(segmenter):
    out = segmenter.segment(*clouds())
    s = segmenter.scale["num_slots"]
    assert isinstance(segmenter, Segmenter)
    assert out["masks1"].shape == out["masks2"].shape == (N, s)
    assert out["labels1"].shape == (N,) and out["labels1"].dtype == np.int64
    assert out["rot"].shape == (s, 3, 3) and out["trans"].shape == (s, 3)
    np.testing.assert_allclose(out["masks1"].sum(-1), 1.0, atol=1e-5)
    np.testing.assert_array_equal(out["labels1"], out["masks1"].argmax(-1))
    np.testing.assert_array_equal(out["labels2"], out["masks2"].argmax(-1))
    rtr = np.einsum("sji,sjk->sik", out["rot"], out["rot"])
    np.testing.assert_allclose(rtr, np.broadcast_to(np.eye(3), rtr.shape), atol=1e-4)
    np.testing.assert_allclose(np.linalg.det(out["rot"]), 1.0, atol=1e-4)
    pc1, _ = clouds()
    np.testing.assert_allclose(
        out["head_flow"],
        reference_flow(pc1, out["masks1"], out["head_rot"], out["head_trans"]),
        atol=1e-5,
    )
    assert_moved_rigidly_or_kept(pc1, out)


def assert_moved_rigidly_or_kept(pc1, out):
    """Every point of the refined flow moves with one slot's motion or keeps its cold flow."""
    moved = np.einsum("sij,nj->nsi", out["rot"], pc1) + out["trans"] - pc1[:, None]
    miss = np.linalg.norm(moved - out["flow"][:, None], axis=-1).min(-1)
    kept = np.linalg.norm(out["flow"] - out["cold_flow"], axis=-1) < 1e-6
    assert np.all((miss < 1e-4) | kept)
    assert (~kept).any(), "no point was moved by a slot motion"


def test_a_users_flow_is_the_one_refined(segmenter):
    pc1, pc2 = clouds()
    flow = (pc2 - pc1).astype(np.float32)
    out = segmenter.segment(pc1, pc2, flow=flow)
    np.testing.assert_array_equal(out["cold_flow"], flow)
    assert_moved_rigidly_or_kept(pc1, out)
    with pytest.raises(ValueError, match="flow must have the shape of pc1"):
        segmenter.segment(pc1, pc2, flow=flow[:-1])
    flow[3, 1] = np.inf
    with pytest.raises(ValueError, match=r"flow has 1 NaN or inf"):
        segmenter.segment(pc1, pc2, flow=flow)


def test_batched_equals_one_by_one(segmenter):
    pc1, pc2 = clouds(b=2)
    batched = segmenter.segment(pc1, pc2)
    for i in range(2):
        single = segmenter.segment(pc1[i], pc2[i])
        for key, value in single.items():
            np.testing.assert_allclose(batched[key][i], value, atol=1e-5, err_msg=key)


def test_checkpoint_and_export_give_the_same_segmentation(segmenter, tiny_run):  # noqa: F811
    pc1, pc2 = clouds()
    from_ckpt = multibody.load(tiny_run / "checkpoints" / "last.ckpt").segment(pc1, pc2)
    from_best = multibody.load(tiny_run).segment(pc1, pc2)
    mine = segmenter.segment(pc1, pc2)
    # the run has a single epoch: best and last hold the same weights
    for key in ("masks1", "rot", "trans"):
        np.testing.assert_array_equal(mine[key], from_ckpt[key])
        np.testing.assert_array_equal(mine[key], from_best[key])


def test_a_flow_matches_the_head_slots_without_an_estimator(segmenter):
    """Without a motion estimator the motions are the head's, over slots matched through the
    flow the user passes, exactly as the network computes them."""
    plain = Segmenter(segmenter.net, segmenter.scale, normalise=False)
    pc1, pc2 = clouds()
    flow = (pc2 - pc1).astype(np.float32)
    out = plain.segment(pc1, pc2, flow=flow)
    with torch.no_grad():
        net = segmenter.net(*(torch.from_numpy(x[None]).float() for x in (pc1, pc2, flow)))
    np.testing.assert_allclose(out["rot"], net["rot"][0].numpy(), atol=1e-6)
    np.testing.assert_array_equal(out["rot"], out["head_rot"])
    np.testing.assert_array_equal(out["cold_flow"], flow)
    assert "cold_flow" not in plain.segment(pc1, pc2)


@pytest.mark.parametrize(
    ("pc1", "pc2", "message"),
    [
        (np.zeros((N, 2)), np.zeros((N, 2)), r"pc1 must have shape \(N, 3\)"),
        (np.zeros((N, 3)), np.zeros((1, 2, N, 3)), r"pc2 must have shape"),
        (np.zeros((N, 3)), np.zeros((2, N, 3)), "both be unbatched"),
        (np.zeros((2, N, 3)), np.zeros((3, N, 3)), "of one size B"),
        (np.zeros((0, 3)), np.zeros((0, 3)), "pc1 must have shape"),
        (np.array([["a", "b", "c"]]), np.zeros((1, 3)), "pc1 must be a numeric array"),
    ],
)
def test_bad_shapes_are_named(pc1, pc2, message):
    with pytest.raises(ValueError, match=message):
        check_cloud_pair(pc1, pc2)


def test_nan_points_are_located():
    pc1, pc2 = clouds(b=2)
    pc2[1, 5, 0] = np.nan
    with pytest.raises(ValueError, match=r"pc2 has 1 point\(s\) with NaN or inf .*\(1, 5\)"):
        check_cloud_pair(pc1, pc2)


def test_import_multibody_stays_light():
    code = (
        "import sys, multibody; assert 'torch' not in sys.modules; print(callable(multibody.load))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "True"


def test_rotation_ensemble_averages_the_masks_and_keeps_the_motions(segmenter):
    ensemble = Segmenter(segmenter.net, segmenter.scale, rotations=4, rotation_seed=3,
                         motion=segmenter.motion)
    assert ensemble.rotations.shape == (3, 3, 3)
    pc1, pc2 = clouds()
    single, averaged = segmenter.segment(pc1, pc2), ensemble.segment(pc1, pc2)
    # the ensemble changes the masks, not the network's motions nor the cold-start flow
    for key in ("head_rot", "head_trans", "cold_flow"):
        np.testing.assert_array_equal(averaged[key], single[key])
    for key in ("masks1", "masks2"):
        np.testing.assert_allclose(averaged[key].sum(-1), 1.0, atol=1e-5)
        # the tiny network is not invariant off its anchors: the average differs
        assert np.abs(averaged[key] - single[key]).max() > 1e-4
        np.testing.assert_array_equal(averaged[key.replace("masks", "labels")],
                                      averaged[key].argmax(-1))
    np.testing.assert_allclose(
        averaged["head_flow"],
        reference_flow(pc1, averaged["masks1"], averaged["head_rot"], averaged["head_trans"]),
        atol=1e-5,
    )
    assert_moved_rigidly_or_kept(pc1, averaged)


def blobs(n_blobs: int = 12, per_blob: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Tight blobs far apart: more blobs than the 8 slots, so some slot spans two of them."""
    rng = np.random.default_rng(1)
    centres = 0.5 * np.arange(n_blobs)[:, None] * np.array([1.0, 0.0, 0.0])
    pc1 = (centres[:, None] + 0.005 * rng.standard_normal((n_blobs, per_blob, 3))).reshape(-1, 3)
    return pc1, pc1 + 0.01


SPLIT = {"_target_": "multibody.geometry.split_disconnected_slots", "_partial_": True,
         "radius": 0.1, "min_points": 1, "min_ratio": 0.0, "piece_confidence_scale": 1e-3}


@pytest.fixture(scope="module")
def split_checkpoint(tiny_run, tmp_path_factory):  # noqa: F811
    """The tiny run's checkpoint as if trained with a split_components post-process."""
    ckpt = torch.load(tiny_run / "checkpoints" / "last.ckpt", map_location="cpu",
                      weights_only=False)
    assert ckpt["multibody_config"].get("postprocess") is None
    ckpt["multibody_config"]["postprocess"] = dict(SPLIT)
    path = tmp_path_factory.mktemp("split") / "split.ckpt"
    torch.save(ckpt, path)
    return path


def test_segment_applies_the_runs_postprocess(split_checkpoint, segmenter, tmp_path):
    pc1, pc2 = blobs()
    plain = Segmenter(segmenter.net, segmenter.scale, motion=segmenter.motion,
                      normalise=False).segment(pc1, pc2)
    assert "part_masks1" not in plain  # the tiny run scored its slots as they are
    # in the input's units, so that the expected pieces are cut at the same radius
    from_ckpt = multibody.load(split_checkpoint, normalise=False)
    exported = export(split_checkpoint, tmp_path / "split.pt")
    assert torch.load(exported, weights_only=True)["postprocess"] == SPLIT
    for seg in (from_ckpt, multibody.load(exported, normalise=False)):
        out = seg.segment(pc1, pc2)
        for key in ("masks1", "rot", "trans"):
            np.testing.assert_array_equal(out[key], plain[key])
        for frame, points in (("1", pc1), ("2", pc2)):
            masks = torch.from_numpy(out[f"masks{frame}"])[None]
            expected = split_disconnected_slots(torch.from_numpy(points)[None].float(), masks,
                                                **{k: v for k, v in SPLIT.items() if k[0] != "_"})
            np.testing.assert_array_equal(out[f"part_masks{frame}"], expected[0].numpy())
            parts, slots = out[f"part_masks{frame}"], out[f"part_slots{frame}"]
            s = masks.shape[-1]
            assert parts.shape[-1] > s  # 12 blobs, 8 slots: some slot is cut in pieces
            np.testing.assert_array_equal(out[f"part_labels{frame}"], parts.argmax(-1))
            np.testing.assert_array_equal(slots[:s], np.arange(s))
            # a piece's points were its slot's points, whose motion it shares
            labels = out[f"labels{frame}"]
            for col in range(s, parts.shape[-1]):
                assert set(labels[out[f"part_labels{frame}"] == col]) == {slots[col]}
            np.testing.assert_array_equal(out[f"part_rot{frame}"], out["rot"][slots])
            np.testing.assert_array_equal(out[f"part_trans{frame}"], out["trans"][slots])
    unsplit = multibody.load(split_checkpoint, apply_postprocess=False)
    assert unsplit.postprocess is None and "part_masks1" not in unsplit.segment(pc1, pc2)


def test_batched_parts_pad_clouds_with_fewer_pieces(split_checkpoint):
    """A cloud cut into fewer pieces than its batch's most gets columns without points: slot
    -1 and the identity motion; the rest is what the cloud gives alone."""
    seg = multibody.load(split_checkpoint, normalise=False)  # the blobs' own scale
    many, partner = blobs()
    one = 0.005 * np.random.default_rng(2).standard_normal(many.shape)  # one blob: no pieces
    alone = [seg.segment(many, partner), seg.segment(one, one + 0.01)]
    batched = seg.segment(np.stack([many, one]), np.stack([partner, one + 0.01]))
    width = batched["part_masks1"].shape[-1]
    assert alone[1]["part_masks1"].shape[-1] < width == alone[0]["part_masks1"].shape[-1]
    for i, single in enumerate(alone):
        k = single["part_slots1"].shape[-1]
        np.testing.assert_allclose(batched["part_masks1"][i, :, :k], single["part_masks1"],
                                   atol=1e-5)
        np.testing.assert_array_equal(batched["part_labels1"][i], single["part_labels1"])
        for key in ("part_slots1", "part_rot1", "part_trans1"):
            np.testing.assert_allclose(batched[key][i, :k], single[key], atol=1e-5, err_msg=key)
    k = alone[1]["part_slots1"].shape[-1]
    assert (batched["part_slots1"][1, k:] == -1).all()
    assert (batched["part_masks1"][1, :, k:] == 0).all()
    np.testing.assert_array_equal(batched["part_rot1"][1, k:],
                                  np.broadcast_to(np.eye(3), (width - k, 3, 3)))
    assert (batched["part_trans1"][1, k:] == 0).all()


def test_large_clouds_are_sampled_and_carried_back(segmenter):
    """A pair larger than ``num_points`` runs on farthest point samples; every input point
    gets the outputs of its nearest sampled point, and the sampled points get exactly those
    of a call on the samples alone."""
    sampled = Segmenter(segmenter.net, segmenter.scale, motion=segmenter.motion,
                        postprocess=instantiate(SPLIT), num_points=32)
    pc1, _ = clouds(n=60)
    _, pc2 = clouds(n=70)
    out = sampled.segment(pc1, pc2)
    assert out["masks1"].shape[0] == 60 and out["labels2"].shape == (70,)
    assert out["flow"].shape == out["cold_flow"].shape == (60, 3)
    assert out["part_labels2"].shape == (70,)
    idx1, idx2 = out["sample1"], out["sample2"]
    assert idx1.shape == idx2.shape == (32,) and np.all(np.diff(idx1) > 0)
    direct = sampled.segment(pc1[idx1], pc2[idx2])
    np.testing.assert_array_equal(direct["sample1"], np.arange(32))
    for key in ("masks1", "labels1", "flow", "head_flow", "cold_flow", "part_labels1"):
        np.testing.assert_allclose(out[key][idx1], direct[key], atol=1e-6, err_msg=key)
    for key in ("masks2", "labels2", "part_labels2"):
        np.testing.assert_allclose(out[key][idx2], direct[key], atol=1e-6, err_msg=key)
    for key in ("rot", "trans", "head_rot", "part_rot1"):
        np.testing.assert_allclose(out[key], direct[key], atol=1e-6, err_msg=key)
    nearest = np.linalg.norm(pc1[:, None] - pc1[idx1][None], axis=-1).argmin(1)
    np.testing.assert_array_equal(out["labels1"], direct["labels1"][nearest])
    assert_moved_rigidly_or_kept(pc1, out)


def test_the_users_scale_is_normalised_and_undone(segmenter):
    """With ``normalise``, a pair in other units and at another place gives the same parts,
    and motions and flows in its own units."""
    scale = {**segmenter.scale, "rms_radius": 0.3}
    normalised = Segmenter(segmenter.net, scale, motion=segmenter.motion)
    assert normalised.normalise
    pc1, pc2 = clouds()
    flow = (pc2 - pc1).astype(np.float32)
    base = normalised.segment(pc1, pc2, flow=flow)
    k, shift = 250.0, np.array([40.0, -3.0, 7.0])
    big = normalised.segment(k * pc1 + shift, k * pc2 + shift, flow=k * flow)
    np.testing.assert_allclose(big["scale_factor"], k * base["scale_factor"], rtol=1e-5)
    np.testing.assert_allclose(big["masks1"], base["masks1"], atol=1e-4)
    np.testing.assert_allclose(big["rot"], base["rot"], atol=1e-4)
    # the same motion of the moved points: R (k p + c) + t' = k (R p + t) + c
    moved = np.einsum("sij,j->si", base["rot"], shift)
    np.testing.assert_allclose(big["trans"], k * base["trans"] + shift - moved,
                               atol=1e-3 * k)
    np.testing.assert_allclose(big["flow"], k * base["flow"], atol=1e-3 * k)
    unscaled = {k: v for k, v in segmenter.scale.items() if k != "rms_radius"}
    assert not Segmenter(segmenter.net, unscaled).normalise
    with pytest.raises(ValueError, match="rms_radius"):
        Segmenter(segmenter.net, unscaled, normalise=True)
