"""Keeping to the right in a counterflow (NavigationSettings.keep_right): lanes form and head-on crowds pass.

The counterflow corridor of ``benchmarks.scenarios`` (4 m wide, two groups
starting at either end), run by our shipped SIMULATE systems with and
without the custom; the lane order Phi is the scenario's (1: every agent's
neighbours ahead and behind walk its way, 0: mixed).
"""

from __future__ import annotations

import pytest

from benchmarks import scenarios
from engine.errors import InvalidValueError
from systems.navigation_settings import NavigationSettings


def counterflow(seed: int, per_side: int, **settings) -> tuple[int, int, float]:
    """(agents through, agents, Phi while the middle is busy) of our counterflow with ``settings`` overridden."""
    scenarios.OURS.clear()
    scenarios.OURS.update(settings)
    try:
        scn = scenarios.counterflow(seed, per_side)
        run = scenarios.run_ours(scn)
        lanes = scenarios.measure_counterflow(run, scn, {})
    finally:
        scenarios.OURS.clear()
    return lanes["passed"], run.agents, lanes["phi_busy"]


def test_keeping_right_forms_stronger_lanes_than_no_custom():
    """20 a side on four seeds: everyone passes either way, and with the default custom every seed's lane order
    is at least 0.65 and their mean at least 0.1 above that of the same crowds with none (0.70-0.79 against
    0.55-0.63 when this was written)."""
    kept, none = [], []
    for seed in range(4):
        for phis, keep in ((kept, NavigationSettings().keep_right), (none, 0.0)):
            passed, agents, phi = counterflow(seed, 20, keep_right=keep)
            assert passed == agents == 40, (seed, keep)
            phis.append(phi)
    assert min(kept) >= 0.65, kept
    assert sum(kept) / 4 >= sum(none) / 4 + 0.1, (kept, none)


def test_a_seed_that_jams_without_the_custom_passes_with_it():
    """Seed 14 of the 40-a-side census (``benchmarks.counterflow_seeds``) locks with no custom (fewer than 95%
    through in 60 s) and empties with the default one."""
    passed, agents, _ = counterflow(14, 40, keep_right=0.0)
    assert passed < 0.95 * agents
    passed, agents, _ = counterflow(14, 40)
    assert passed == agents == 80


def test_a_packed_counterflow_knot_unties_to_the_right():
    """Seed 3 of the packed census (100 a side, 2.6 /m^2 each way): blocked walkers that see someone coming judge
    a side-step to their right freer (``kernels.ASIDE``), so the knot where the groups meet unties and at least
    95% get through in 60 s; without that (b1c0d10) 72 of 200 did."""
    passed, agents, _ = counterflow(3, 100)
    assert agents == 200 and passed >= 0.95 * agents, passed


def test_keeping_to_the_left_mirrors_the_lanes():
    """keep_right < 0 with passing < 0 keeps to the left (as on the roads of Japan or Britain): lanes form as
    strongly."""
    s = NavigationSettings()
    left = [counterflow(seed, 20, keep_right=-s.keep_right, passing=-s.passing) for seed in range(2)]
    assert all(passed == agents for passed, agents, _ in left)
    assert min(phi for _, _, phi in left) >= 0.6, left


@pytest.mark.parametrize("value", [2.5, -3.0, float("nan"), "right"])
def test_keep_right_out_of_range_is_refused_by_name(value):
    with pytest.raises(InvalidValueError, match="keep_right must be in -2..2"):
        NavigationSettings(keep_right=value)
