"""geometry."""

from multibody.geometry.chirality import handedness_coordinates
from multibody.geometry.components import radius_connected_components, split_disconnected_slots

__all__ = ["handedness_coordinates", "radius_connected_components", "split_disconnected_slots"]
