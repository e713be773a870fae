"""Goals: flow fields to destinations and steering along them."""

from systems.goals.system import FlowField, Goals, build_flow_field

__all__ = ["FlowField", "Goals", "build_flow_field"]
