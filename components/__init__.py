"""Agent component schemas: each column declared once (name, dtype, shape, default, doc)."""

from components.agent import CORE_COLUMNS, HEADING, POSITION
from components.column import Column

__all__ = ["Column", "CORE_COLUMNS", "POSITION", "HEADING"]
