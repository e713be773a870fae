"""Settings shared by the navigation systems (a resource)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from engine.errors import InvalidValueError


@dataclass(frozen=True)
class NavigationSettings:
    """Parameters of walking in a city.

    max_step : m, the largest height difference an agent steps up or down.
    turn_step : rad, heading increment tried when a step is refused (the
        thesis' small angle), alternately left and right, up to half a turn.
    look_ahead : steps tested ahead (1: the thesis' plain rule; 2 or more:
        the look-ahead variant, which turns before reaching the wall).
    probe : m, the shortest step tested, so a tiny ``dt`` still sees a wall.
    max_dt : s, a larger ``dt`` is clamped to it (motion per step is bounded;
        the lost time is not made up).
    arrival : m, distance at which a goal counts as reached.
    arrival_spread : m, each agent turns for its next goal at its own
        distance in [arrival, arrival + arrival_spread) (a fixed function of
        its id and goal), so crowds disperse around a goal instead of piling
        up on its point.
    route : what an agent does on arrival: "random" (another goal, drawn
        from the world's generator) or "cycle" (the next goal, a patrol).
    smoothing : s, the time the ``velocity`` column averages over (what
        neighbours predict from, and what patience reads).
    patience : s an agent walks slower than ``slow`` times its speed before
        it gives up its goal for another (inf: never).
    slow : the fraction of its speed below which an agent counts as held up.
    turn_rate : rad/s, how fast agents turn their ``bearing`` (the way they
        mean to walk) towards their goal's direction.
    face_rate : rad/s, how fast a body (its ``heading``, what the renderers
        draw) turns to the way it walks (:mod:`systems.facing`).
    headway : s, time gap kept to what is ahead: the speed is at most the
        free distance ahead over ``headway`` (Moussaid et al.'s tau).
    repulsion : push apart of agents closer than their radii, relative to
        the goal direction at full overlap.
    passing : the passing side, as a shift (in sums of radii) of where an
        oncoming neighbour is judged to be: > 0 keeps to the right, < 0 to
        the left, 0 no preference. 0.5 jams the 40-a-side counterflow on 3
        of 40 seeds, 0.25 / 0.375 / 0.75 / 1 on 5 / 6 / 17 / 26, with the same
        lane order (``docs/report/counterflow_seeds_passing.txt``).
    keep_right : keeping to one side in a counterflow, a custom of the
        road: an agent that compares directions while it sees someone
        coming at it (anyone within sight, not only the neighbours it
        weighs, faster than 0.3 m/s against its planned direction:
        ``systems.inter_collision.kernels.ONCOMING``) scores a direction
        turned by a rad (> 0 to the right) ``keep_right`` x a x h better,
        h the distance it gets along it: right turns gain, left turns lose
        (< 0: the other way round, with ``passing`` < 0 too; 0: no custom);
        blocked, it judges a side-step turned by s rad ``ASIDE`` (0.15 m per rad)
        x keep_right x s m freer than it is. So two groups meeting head-on
        each take their right-hand side, form lanes, and untie their knots
        to the right. 0.75: the 40-a-side counterflow jams on none of 40
        seeds, lane order 0.78 (0: 3 jam, 0.36; 1.0: none, 0.83), the packed
        100-a-side one falls short of 95% in 60 s on 2 of 10 seeds (all out by
        65 s: ``docs/report/counterflow_seeds_out_times.txt``; 0: all 10 jam;
        1.0: none short), and the city
        walks further than ORCA at 20, 60 and 100 s
        (``docs/report/counterflow_seeds_aside.txt``,
        ``docs/report/navigation_aside.txt``); 1.0, before the side-step's
        custom, fell below ORCA at 20 s
        (``docs/report/navigation_keep_right_1_coming_beyond.txt``; 0 as
        measured in ``docs/report/counterflow_seeds_keep_right.txt``).
    sight : m, how far the steering looks for neighbours (Moussaid et al.'s
        d_max). 3: 2.4 m jams the 40-a-side counterflow scenario on one seed
        of seven and 2 m on five of ten, and both pass fewer through the
        0.7 m door (``docs/report/scenarios_sight.txt``).
    look_behind : m, how far behind (along its planned direction) an agent
        sees its neighbours: those further behind are not weighed nor
        counted in a stream (unless they overlap it), as people look
        ahead. A rule on the neighbour's place, so the steering is the
        same on any collision-grid cell (before it, the steering skipped
        the grid's cells wholly behind: it saw up to about 1.8 m behind
        on 1 m cells and 3.2 m on 2 m ones). 1 m: the 40-a-side
        counterflow jams on 3 of 40 seeds (the old rule: 7 to 8; 0.5 to
        3 m: 5 to 11, ``docs/report/counterflow_seeds.txt``).
    congestion : weight of the crowd's slowdown in the routes' costs
        (:mod:`systems.congestion`; 0: static shortest paths). 9 (it was
        3) also thins a crowd queueing for one door, so the 0.7 m door of
        the bottleneck scenario stopped clogging, and the small CI city
        keeps under 2% stuck (README, Measured).
        With the navigation plugin's wall cost it may not make a cell cost
        more than ``systems.goals.kernels.MAX_COST_RATIO`` times another
        (refused at set-up).
    reroute_batch : goals whose fields are recomputed together (in
        parallel, a thread each); a fixed number rather than the thread
        count, so a crowd steps bit for bit the same on any number of
        threads (2: the cores of the machine the figures come from).
    reroute : s in which every goal's flow field is recomputed once with
        the crowd's congestion (a goal or a few per step).
    rerouting : ``"at_once"``: a batch of goals is recomputed on the step
        it is due, so that step pays all of it (3-4x the median
        step at 10,000 and 100,000 agents, README, Measured);
        ``"spread"``: its work is spread over the steps until the next
        batch is due (the crowd's congestion factor,
        :class:`systems.congestion.FactorPass`, then the fields,
        :class:`systems.goals.FieldBatch`), each step paying its
        share, and the new fields come into use together when done, up
        to ``reroute * reroute_batch / goals`` s after the positions they
        were computed from (for a real-time frame rate; the same fields
        bit for bit, later).
    resteer : steps between an agent's looks round its neighbours: in
        between it keeps its last turn from the planned direction and its
        last speed (capped by the plan's), a reaction time (4: 0.13 s at 30
        steps a second); 1: every step. It is
        a count of steps, so a longer time at a larger dt (1 suits steps
        of 0.1 s or more). An agent pushed apart or stepping aside keeps
        no look and looks again at the next step. The step resolution runs
        every step whatever this is, so no pair overlaps. 4 (3 until the
        relaxation's share was taken per step since the last look) takes
        the inter-collision grid 368 ms a step at 1M agents against 418
        with 3 (``docs/report/settings_ab_1m.txt``) and keeps every
        scenario target on ten seeds and the city's progress above ORCA's
        (README, Measured). With keep_right, 6 and 8 no longer jam the
        40-a-side counterflow, but 8 falls below ORCA's progress at 20 s
        and 6 saves about a tenth of the step at 1M for thinner margins
        (``docs/report/resteer_keep_right.txt``). Before ae71968 only free walkers (at
        full speed) kept a look: that saved little, as most walkers in a
        crowd are slowed by it, and with ``congestion`` 3 then it cut the
        flow through a 0.9 m door to a third.
    relaxation : s, the time agents in a queue or a stream take to speed
        up (Moussaid et al.'s tau, dv/dt = (v0 - v) / tau): a step walking
        on among people going the same way may gain ``dt / relaxation`` of
        the way from the last speed to the preferred one for each step
        since the agent's last look (compounded), so a queue starts
        moving in a wave at this pace whatever ``resteer`` is (before
        a1c378c the share was taken once a look, so a queue sped up
        ``resteer`` times slower); slowing down, side-steps and steps among
        people coming the other way are immediate (0: no delay anywhere).
        It sets how fast a queue at a door empties: 0.65 s keeps the
        bottleneck scenario's J/b inside the measured 1.2 .. 1.9 /m/s at
        every width on five seeds with resteer 1
        (``docs/report/relaxation_sweep.txt``) and on ten with resteer 4
        (``docs/report/scenarios_seeds_resteer4.txt``).
    """

    max_step: float = 0.5
    turn_step: float = math.radians(15.0)
    look_ahead: int = 2
    probe: float = 0.4
    max_dt: float = 0.25
    arrival: float = 3.0
    arrival_spread: float = 12.0
    route: str = "random"
    patience: float = 1.5
    slow: float = 0.4
    smoothing: float = 0.5
    turn_rate: float = math.radians(240.0)
    face_rate: float = math.radians(360.0)
    headway: float = 0.65
    repulsion: float = 2.0
    passing: float = 0.5
    keep_right: float = 0.75
    sight: float = 3.0
    look_behind: float = 1.0
    congestion: float = 9.0
    reroute: float = 4.0
    reroute_batch: int = 2
    rerouting: str = "at_once"
    resteer: int = 4
    relaxation: float = 0.65

    def __post_init__(self) -> None:
        for name in ("max_step", "turn_step", "probe", "max_dt", "arrival", "turn_rate", "face_rate", "headway",
                     "sight", "smoothing", "slow", "reroute"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InvalidValueError(f"NavigationSettings.{name} must be a positive number, got {value!r}")
        for name in ("arrival_spread", "repulsion", "congestion", "relaxation", "look_behind"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise InvalidValueError(f"NavigationSettings.{name} must be a number >= 0, got {value!r}")
        if not (isinstance(self.patience, (int, float)) and self.patience > 0):  # inf allowed: never
            raise InvalidValueError(f"NavigationSettings.patience must be > 0 s (inf: never), got {self.patience!r}")
        if self.route not in ("random", "cycle"):
            raise InvalidValueError(f"NavigationSettings.route must be 'random' or 'cycle', got {self.route!r}")
        if self.rerouting not in ("at_once", "spread"):
            raise InvalidValueError(f"NavigationSettings.rerouting must be 'at_once' or 'spread', got "
                                    f"{self.rerouting!r}")
        if not (isinstance(self.passing, (int, float)) and -1.0 <= self.passing <= 1.0):
            raise InvalidValueError(f"NavigationSettings.passing must be in -1..1, got {self.passing!r}")
        if not (isinstance(self.keep_right, (int, float)) and -2.0 <= self.keep_right <= 2.0):
            raise InvalidValueError(f"NavigationSettings.keep_right must be in -2..2, got {self.keep_right!r}")
        if not isinstance(self.resteer, int) or not 1 <= self.resteer <= 8:
            raise InvalidValueError(f"NavigationSettings.resteer must be an integer in 1..8, got {self.resteer!r}")
        if not isinstance(self.reroute_batch, int) or not 1 <= self.reroute_batch <= 64:
            raise InvalidValueError(f"NavigationSettings.reroute_batch must be an integer in 1..64, got "
                                    f"{self.reroute_batch!r}")
        if not isinstance(self.look_ahead, int) or not 1 <= self.look_ahead <= 8:
            raise InvalidValueError(f"NavigationSettings.look_ahead must be an integer in 1..8, got {self.look_ahead!r}")
        if self.turn_step > math.pi:
            raise InvalidValueError("NavigationSettings.turn_step must be at most pi")

    @classmethod
    def overrides(cls, items: list[str]) -> dict:
        """``NAME=VALUE`` strings (a command line's ``--set``) as overrides of the defaults, each of its default's
        type (str, int or float); :class:`InvalidValueError` names an unknown name or a bad value."""
        out = overrides_of(cls, items, "--set", (str, int, float))
        cls(**out)  # the values' own checks
        return out

    def speed_up(self, dt: float) -> float:
        """The share of the way to the preferred speed a step of ``dt`` may speed up by (1: at once)."""
        return min(1.0, dt / self.relaxation) if self.relaxation > 0 else 1.0

    def clamp_dt(self, dt: float) -> float:
        """The ``dt`` the navigation systems use: ``min(dt, max_dt)``."""
        return min(float(dt), self.max_dt)


def overrides_of(cls, items: list[str], option: str, kinds: tuple[type, ...]) -> dict:
    """``NAME=VALUE`` strings (a command line's ``option``) as overrides of the dataclass ``cls``'s fields whose
    defaults are of one of ``kinds``, each converted to its default's type; :class:`InvalidValueError` names an
    unknown name or a bad value (the values' own checks are the caller's)."""
    defaults, out = cls(), {}
    names = {f.name for f in fields(cls) if isinstance(getattr(defaults, f.name), kinds)}
    for item in items:
        name, _, value = item.partition("=")
        if name not in names:
            raise InvalidValueError(f"{option} {item}: {cls.__name__} has no {name!r} to set (it has "
                                    f"{', '.join(sorted(names))})")
        kind = type(getattr(defaults, name))
        try:
            out[name] = kind(value)
        except ValueError:
            raise InvalidValueError(f"{option} {item}: {name} takes {kind.__name__} values") from None
    return out
