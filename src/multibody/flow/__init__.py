"""Scene flow: the per-pair flow memory and the cold-start flow sources."""

from multibody.flow.memory import FlowMemory
from multibody.flow.sources import (
    FlowSource,
    NeuralPriorFlow,
    NoisyGroundTruthFlow,
    PrecomputedFlow,
    chamfer_per_pair,
)

__all__ = [
    "FlowMemory",
    "FlowSource",
    "NeuralPriorFlow",
    "NoisyGroundTruthFlow",
    "PrecomputedFlow",
    "chamfer_per_pair",
]
