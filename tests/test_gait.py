"""Gait matched to each template: the stride measured from the keyframes, feet that do not slide, per-template
walk cycles in the locomotion."""

from __future__ import annotations

import numpy as np
import pytest

from engine.character.gait import contact_tracks, foot_slide, measured_cycle_length
from engine.character.model import CharacterModel
from engine.character.procedural import CROWD, VARIANTS, WalkerSpec, make_walker
from game.scene import template_gait
from engine.render.templates import TemplateSource
from systems.locomotion import Gait


def straight_walk_slide(model, cycle, speed=1.3, dt=1 / 30, frames=90, heading=0.7):
    """Foot speeds over the ground of one agent walking straight at ``speed`` with the cycle advanced by
    distance at ``cycle`` metres."""
    forward = np.array([np.sin(heading), 0.0, np.cos(heading)])
    position, phase, out = np.array([[1.0e5, 0.0, -3.0e4]]), np.zeros(1), []
    h = np.full(1, heading)
    for _ in range(frames):
        before = (position.copy(), h, phase.copy())
        position = position + speed * dt * forward
        phase = (phase + speed * dt / cycle) % 1.0
        out.append(foot_slide([model], np.zeros(1, np.int64), before, (position.copy(), h, phase.copy()), dt))
    return np.concatenate(out)


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_the_measured_stride_is_the_walkers_own_and_its_feet_stay_put(variant):
    model = make_walker(WalkerSpec(**{**VARIANTS[variant], "detail": 8}))
    measured = measured_cycle_length(model)
    assert abs(measured - model.cycle_length) < 0.03 * model.cycle_length
    own = straight_walk_slide(model, model.cycle_length)
    assert len(own) > 40, "feet on the ground in most frames"
    assert own.max() < 0.01, "m/s: a planted foot does not move over the ground"
    wrong = straight_walk_slide(model, 1.5 * model.cycle_length)
    assert wrong.mean() > 0.2, "m/s: another body's stride makes the feet slide"


def test_a_template_that_does_not_walk_has_no_stride_and_no_slide():
    still = make_walker(WalkerSpec(detail=8, keyframes=2))
    frozen = CharacterModel(np.repeat(still.vertices[:1], 4, axis=0), still.faces, still.albedo, still.region,
                            still.region_names, 0.0, name="statue")
    assert measured_cycle_length(frozen) == 0.0
    points, down = contact_tracks(frozen)
    assert points.shape == (4, 2, 3) and down.all()
    assert foot_slide([frozen], np.zeros(0, np.int64), (np.zeros((0, 3)), np.zeros(0), np.zeros(0)),
                      (np.zeros((0, 3)), np.zeros(0), np.zeros(0)), 1 / 30).shape == (0,)


def test_each_template_of_a_crowd_walks_at_its_own_stride():
    sources = [TemplateSource(make_walker(WalkerSpec(**{**VARIANTS[v], "detail": 8}))) for v in CROWD]
    gait = template_gait(sources, Gait())
    assert gait.per_template == tuple(s.model.cycle_length for s in sources)
    assert len(set(gait.per_template)) == len(CROWD), "the bodies' strides differ"
    np.testing.assert_allclose(gait.inverse_cycles(), [1 / s.model.cycle_length for s in sources])
    assert template_gait(sources[:1], Gait()).per_template == (), "one template: one cycle for the crowd"
    with pytest.raises(ValueError, match="cycle_length"):
        Gait(1.0, (1.0, float("nan")))
