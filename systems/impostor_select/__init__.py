"""Impostor selection per view: culling, polygon/impostor choice, sample choice; then the instance gather."""

from systems.impostor_select.system import GatherInstances, ImpostorSelect

__all__ = ["GatherInstances", "ImpostorSelect"]
