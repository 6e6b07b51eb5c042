"""Sampling, neighbourhoods and interpolation against slow, obviously-correct references."""

import pytest
import torch

from multibody.geometry import sampling
from multibody.geometry.interpolation import three_nn_interpolate
from multibody.geometry.sampling import (
    ball_query,
    farthest_point_sampling,
    gather_points,
    knn,
    nearest_allowed,
    radius_edges,
)


def _fps_ref(points, m):
    chosen = [0]
    for _ in range(1, m):
        best, best_d = None, -1.0
        for j in range(len(points)):
            d = min(float(((points[j] - points[c]) ** 2).sum()) for c in chosen)
            if d > best_d:  # strict: ties keep the lowest index
                best, best_d = j, d
        chosen.append(best)
    return chosen


def _sorted_neighbours_ref(q, support):
    d = [float(((support[j] - q) ** 2).sum().sqrt()) for j in range(len(support))]
    return sorted(range(len(support)), key=lambda j: (d[j], j)), d


@pytest.fixture
def clouds(rng):
    return torch.rand(2, 40, 3, generator=rng, dtype=torch.float64)


def test_fps_matches_reference(clouds):
    idx = farthest_point_sampling(clouds, 12)
    assert idx.shape == (2, 12) and idx.dtype == torch.long
    for b in range(2):
        assert idx[b].tolist() == _fps_ref(clouds[b], 12)


def test_fps_ties_go_to_lowest_index_and_origin_points_are_kept():
    pts = torch.tensor([[[1.0, 0, 0], [0, 0, 0], [2.0, 0, 0], [0, 0, 0], [3.0, 0, 0]]])
    # from x=1, points 1,3 (origin) and 2 tie at distance 1 behind 4; after 4, 1 and 3 tie.
    assert farthest_point_sampling(pts, 4)[0].tolist() == [0, 4, 1, 2]


def test_knn_matches_reference(clouds):
    query = clouds[:, :7] + 0.01
    dist, idx = knn(query, clouds, 5)
    for b in range(2):
        for p in range(7):
            order, d = _sorted_neighbours_ref(query[b, p], clouds[b])
            assert idx[b, p].tolist() == order[:5]
            expect = torch.tensor([d[j] for j in order[:5]], dtype=torch.float64)
            assert torch.allclose(dist[b, p], expect)


def test_ball_query_matches_reference_and_pads_with_nearest(clouds):
    radius, nsample = 0.25, 6
    idx, valid = ball_query(clouds[:, :9], clouds, radius, nsample)
    assert idx.shape == valid.shape == (2, 9, nsample)
    n_padded = 0
    for b in range(2):
        for p in range(9):
            order, d = _sorted_neighbours_ref(clouds[b, p], clouds[b])
            inside = [j for j in order if d[j] < radius][:nsample]
            expect = inside + [inside[0]] * (nsample - len(inside))
            assert idx[b, p].tolist() == expect
            assert valid[b, p].tolist() == [True] * len(inside) + [False] * (nsample - len(inside))
            n_padded += nsample - len(inside)
    assert n_padded > 0  # the padding branch was exercised


@pytest.mark.parametrize("spread", [2, 5])
def test_ball_query_spread_takes_evenly_spaced_ranks_of_the_ball(clouds, spread):
    radius, nsample = 0.35, 4
    idx, valid = ball_query(clouds[:, :9], clouds, radius, nsample, spread)
    assert idx.shape == valid.shape == (2, 9, nsample)
    spread_out = 0
    for b in range(2):
        for p in range(9):
            order, d = _sorted_neighbours_ref(clouds[b, p], clouds[b])
            inside = [j for j in order[: nsample * spread] if d[j] < radius]
            if len(inside) > nsample:
                expect = [inside[r * len(inside) // nsample] for r in range(nsample)]
                spread_out += 1
            else:
                expect = inside + [inside[0]] * (nsample - len(inside))
            assert idx[b, p].tolist() == expect
            assert valid[b, p].tolist() == [True] * min(len(inside), nsample) + [False] * (
                nsample - min(len(inside), nsample))
    assert spread_out > 0  # the spreading branch was exercised


def test_ball_query_spread_with_fewer_points_than_samples():
    pts = torch.tensor([[[0.0, 0, 0], [0.1, 0, 0], [5.0, 0, 0]]])
    idx, valid = ball_query(pts[:, :1], pts, 1.0, 5, spread=3)
    assert idx[0, 0].tolist() == [0, 1, 0, 0, 0]
    assert valid[0, 0].tolist() == [True, True, False, False, False]


def test_ball_query_more_samples_than_points():
    pts = torch.tensor([[[0.0, 0, 0], [0.1, 0, 0], [5.0, 0, 0]]])
    idx, valid = ball_query(pts[:, :1], pts, 1.0, 5)
    assert idx[0, 0].tolist() == [0, 1, 0, 0, 0]
    assert valid[0, 0].tolist() == [True, True, False, False, False]


def test_gather_points_matches_indexing(rng):
    x = torch.randn(3, 10, 4, 2, generator=rng)
    idx = torch.randint(0, 10, (3, 5, 6), generator=rng)
    out = gather_points(x, idx)
    assert out.shape == (3, 5, 6, 4, 2)
    for b in range(3):
        assert torch.equal(out[b], x[b][idx[b]])


def test_three_nn_interpolate_matches_reference(rng):
    src = torch.rand(2, 8, 3, generator=rng, dtype=torch.float64)
    dst = torch.rand(2, 5, 3, generator=rng, dtype=torch.float64)
    feats = torch.randn(2, 8, 4, 3, generator=rng, dtype=torch.float64)
    out = three_nn_interpolate(dst, src, feats)
    for b in range(2):
        for i in range(5):
            order, d = _sorted_neighbours_ref(dst[b, i], src[b])
            w = torch.tensor([1 / (d[j] + 1e-8) for j in order[:3]], dtype=torch.float64)
            ref = sum(w[k] * feats[b, order[k]] for k in range(3)) / w.sum()
            assert torch.allclose(out[b, i], ref)
    # a destination point on a source point copies its features
    exact = three_nn_interpolate(src[:, :2], src, feats)
    assert torch.allclose(exact, feats[:, :2], atol=1e-6)


def test_three_nn_interpolate_gradient_matches_explicit_weights(rng, monkeypatch):
    monkeypatch.setattr(sampling, "CHUNK_BYTES", 200)  # many chunks of a few rows
    src = torch.rand(2, 8, 3, generator=rng, dtype=torch.float64)
    dst = torch.rand(2, 7, 3, generator=rng, dtype=torch.float64)
    feats = torch.randn(2, 8, 4, 3, generator=rng, dtype=torch.float64, requires_grad=True)
    grad = torch.randn(2, 7, 4, 3, generator=rng, dtype=torch.float64)
    (chunked,) = torch.autograd.grad(three_nn_interpolate(dst, src, feats), feats, grad)
    # coordinates that need a gradient take the plain autograd path
    dst_g = dst.clone().requires_grad_()
    (plain,) = torch.autograd.grad(three_nn_interpolate(dst_g, src, feats), feats, grad)
    assert torch.allclose(chunked, plain, atol=1e-12) and chunked.abs().max() > 0
    # d out[i] / d feats[j] is the interpolation weight of j for i
    dist, idx = knn(dst, src, 3)
    w = 1 / (dist + 1e-8)
    w = w / w.sum(-1, keepdim=True)
    expect = torch.zeros_like(feats)
    for b in range(2):
        for i in range(7):
            for k in range(3):
                expect[b, idx[b, i, k]] += w[b, i, k] * grad[b, i]
    assert torch.allclose(chunked, expect, atol=1e-12)


def test_row_chunks_cover_rows_in_order(monkeypatch):
    monkeypatch.setattr(sampling, "CHUNK_BYTES", 100)
    chunks = list(sampling.row_chunks(10, 30))  # 3 rows of 30 bytes fit
    assert [(s.start, s.stop) for s in chunks] == [(0, 3), (3, 6), (6, 9), (9, 10)]
    assert [(s.start, s.stop) for s in sampling.row_chunks(2, 1000)] == [(0, 1), (1, 2)]


@pytest.mark.parametrize("chunk_bytes", [100, 1 << 24])
def test_nearest_allowed_matches_a_point_by_point_search(rng, monkeypatch, chunk_bytes):
    monkeypatch.setattr(sampling, "CHUNK_BYTES", chunk_bytes)  # one row per chunk, or one chunk
    points = torch.rand(2, 40, 3, generator=rng)
    allowed = torch.rand(2, 40, generator=rng) < 0.3
    allowed[:, 0] = True
    out = nearest_allowed(points, allowed)
    for b in range(2):
        candidates = allowed[b].nonzero().squeeze(-1)
        for i in range(40):
            d = [float((points[b, i] - points[b, j]).square().sum()) for j in candidates]
            assert out[b, i] == candidates[d.index(min(d))]
    # only the wanted rows: the same indices there, each other row its own index
    query = torch.rand(2, 40, generator=rng) < 0.2
    some = nearest_allowed(points, allowed, query=query)
    assert torch.equal(some[query], out[query])
    assert torch.equal(some[~query], torch.arange(40).expand(2, 40)[~query])


@pytest.mark.parametrize("chunk_bytes", [100, 1 << 24])
def test_radius_edges_match_a_pair_by_pair_scan(rng, monkeypatch, chunk_bytes):
    monkeypatch.setattr(sampling, "CHUNK_BYTES", chunk_bytes)
    points = torch.rand(2, 30, 3, generator=rng)
    labels = torch.randint(0, 3, (2, 30), generator=rng)
    for same in (None, labels):
        src, dst = radius_edges(points, 0.3, same=same)
        want = {
            (b * 30 + i, b * 30 + j)
            for b in range(2)
            for i in range(30)
            for j in range(30)
            if i != j
            and float((points[b, i] - points[b, j]).norm()) < 0.3
            and (same is None or labels[b, i] == labels[b, j])
        }
        assert set(zip(src.tolist(), dst.tolist(), strict=True)) == want and len(src) == len(want)
        assert want  # the radius joins some pairs


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="query"):
        knn(torch.zeros(1, 4, 2), torch.zeros(1, 4, 3), 2)
    with pytest.raises(ValueError, match="m must be"):
        farthest_point_sampling(torch.zeros(1, 4, 3), 5)
    with pytest.raises(ValueError, match="at least one allowed"):
        nearest_allowed(torch.zeros(2, 4, 3), torch.tensor([[True] * 4, [False] * 4]))
    with pytest.raises(ValueError, match="query must be"):
        nearest_allowed(torch.zeros(1, 4, 3), torch.ones(1, 4, dtype=torch.bool), torch.ones(1, 4))
    with pytest.raises(ValueError, match="radius must be"):
        radius_edges(torch.zeros(1, 4, 3), 0.0)
    with pytest.raises(ValueError, match="same must be"):
        radius_edges(torch.zeros(1, 4, 3), 0.1, same=torch.zeros(1, 5, dtype=torch.long))
