"""geometry."""

from multibody.geometry.components import radius_connected_components, split_disconnected_slots

__all__ = ["radius_connected_components", "split_disconnected_slots"]
