"""Training: the LightningModule, its losses, the strategy callbacks and the run pipeline."""

from multibody.training.callbacks import ColdStartFlowIngest, ConsensusReweighting, OnlineFlowUpdate
from multibody.training.losses import SmoothnessConfig, SupervisedLoss, UnsupervisedLoss
from multibody.training.module import MultibodyModule

__all__ = [
    "ColdStartFlowIngest",
    "ConsensusReweighting",
    "MultibodyModule",
    "OnlineFlowUpdate",
    "SmoothnessConfig",
    "SupervisedLoss",
    "UnsupervisedLoss",
]
