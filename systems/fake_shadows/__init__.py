"""Fake ground shadows: each agent's impostor seen from the sun, projected onto the ground under its feet."""

from systems.fake_shadows.system import FakeShadowPass, FakeShadowSelect, sun_records

__all__ = ["FakeShadowPass", "FakeShadowSelect", "sun_records"]
