"""Evaluation metrics: OGC's segmentation protocol, scene flow errors, per-part motion errors."""

from multibody.metrics.flow import SceneFlowMetrics
from multibody.metrics.motion import MotionMetrics
from multibody.metrics.segmentation import SegmentationMetrics

__all__ = ["MotionMetrics", "SceneFlowMetrics", "SegmentationMetrics"]
