"""Goals: flow fields to destinations and steering along them."""

from systems.goals.system import FieldBatch, FlowField, Goals, build_flow_field

__all__ = ["FieldBatch", "FlowField", "Goals", "build_flow_field"]
