"""SceneFlowMetrics by hand, and its independence of batching."""

from __future__ import annotations

import pytest
import torch

from multibody.metrics import SceneFlowMetrics


def test_flow_metrics_by_hand():
    # GT flow 1 cm along x for 4 points; errors 0.005, 0.015, 0.05, 0 (t = 0.01).
    gt = torch.tensor([[[0.01, 0, 0]] * 4])
    pred = gt + torch.tensor([[[0.005, 0, 0], [0, 0.015, 0], [0, 0, 0.05], [0, 0, 0]]])
    m = SceneFlowMetrics(threshold=0.01)
    m.update(pred, gt)
    out = m.compute()
    assert out["EPE3D"] == pytest.approx((0.005 + 0.015 + 0.05) / 4)
    # rel errors 0.5, 1.5, 5, 0: AccS err < .01 -> points 0, 3; AccR err < .02 -> 0, 1, 3.
    assert out["AccS"] == pytest.approx(0.5)
    assert out["AccR"] == pytest.approx(0.75)
    # Outlier: err > .06 none, but rel > 0.1 for points 0, 1, 2.
    assert out["Outlier"] == pytest.approx(0.75)


def test_relative_error_rescues_accuracy_but_not_outliers():
    # 1 m GT flow with a 4 cm error: rel = 0.04 makes it strict-accurate, but err > 6t = 3 cm
    # still makes it an outlier (OGC's Outlier is "err > 6t OR rel > 0.1").
    gt = torch.tensor([[[1.0, 0, 0]]])
    out_metric = SceneFlowMetrics(threshold=0.005)
    out_metric.update(gt + torch.tensor([[[0, 0.04, 0]]]), gt)
    out = out_metric.compute()
    assert out["AccS"] == 1.0 and out["AccR"] == 1.0 and out["Outlier"] == 1.0


def test_mean_over_frames_whatever_the_batching():
    torch.manual_seed(0)
    gt, pred = torch.randn(6, 32, 3) * 0.05, torch.randn(6, 32, 3) * 0.05
    one, many = SceneFlowMetrics(0.01), SceneFlowMetrics(0.01)
    one.update(pred, gt)
    for i in range(0, 6, 4):
        many.update(pred[i:i + 4], gt[i:i + 4])
    a, b = SceneFlowMetrics(0.01), SceneFlowMetrics(0.01)
    a.update(pred[:2], gt[:2])
    b.update(pred[2:], gt[2:])
    a.merge_state(b)
    assert many.compute() == pytest.approx(one.compute())
    assert a.compute() == pytest.approx(one.compute())
    err = (pred - gt).norm(dim=-1)
    assert one.compute()["EPE3D"] == pytest.approx(err.mean().item())


def test_bad_flow_input():
    with pytest.raises(ValueError, match="pred flow must have the shape"):
        SceneFlowMetrics().update(torch.zeros(1, 4, 3), torch.zeros(1, 5, 3))
    with pytest.raises(ValueError, match="threshold"):
        SceneFlowMetrics(threshold=0)
