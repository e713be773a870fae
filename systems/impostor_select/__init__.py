"""Impostor selection: culling, polygon/impostor choice, sample choice, instance packing."""

from systems.impostor_select.system import CrowdTemplate, DrawList, ImpostorSelect, RenderSettings

__all__ = ["CrowdTemplate", "DrawList", "ImpostorSelect", "RenderSettings"]
