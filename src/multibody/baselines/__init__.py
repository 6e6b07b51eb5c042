"""Classical clustering baselines on coordinates + scene flow, and their LightningModule."""

from multibody.baselines.clustering import (
    DBSCANBaseline,
    SSCBaseline,
    TrajAffnBaseline,
    WardBaseline,
)
from multibody.baselines.common import ClusteringBaseline, labels_to_masks
from multibody.baselines.module import ClusteringModel

__all__ = [
    "ClusteringBaseline",
    "ClusteringModel",
    "DBSCANBaseline",
    "SSCBaseline",
    "TrajAffnBaseline",
    "WardBaseline",
    "labels_to_masks",
]
