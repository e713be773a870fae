"""Shared fixtures: worlds are closed after each test so esper contexts do not leak."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from engine import World  # noqa: E402


@pytest.fixture
def world():
    w = World(seed=1, capacity=8)
    yield w
    w.close()
