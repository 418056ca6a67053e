"""Nothing stalls silently (issue 16): over 1000 random missions, a run that ends short says who and where.

For every run that did not arrive, ``Metrics.short_of_goal`` names each
vessel that had not arrived, with its last position and distance to its
goal, and says whether it was held there, and ``musv run``'s warning and the
report say the same (:func:`musv.metrics.short_text`). Whether a vessel was
held at the end is checked against the watchdog's rule computed here from
the track alone (over the last minute it moved less than 2 m and came less
than 1 % closer), not against the watchdog's own code.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from helpers import make_scenario
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from musv.metrics import HOLD_MOVE_M, HOLD_PROGRESS, HOLD_WINDOW_S, compute_metrics, short_text
from musv.simulate import simulate
from musv.tasks import TASK_TYPES

coord = st.floats(-80.0, 80.0, allow_nan=False)


@st.composite
def missions(draw):
    """Small fleets, often with an obstacle in the way, and too little time to finish now and then."""
    n = draw(st.integers(1, 4))
    starts = [(draw(coord), draw(coord)) for _ in range(n)]
    target = (draw(st.floats(50.0, 250.0)), draw(st.floats(-60.0, 60.0)))
    obstacles = [((draw(st.floats(20.0, 200.0)), draw(st.floats(-40.0, 40.0))), draw(st.floats(2.0, 20.0)),
                  draw(st.floats(0.5, 5.0))) for _ in range(draw(st.integers(0, 3)))]
    method = draw(st.sampled_from(["nsb", "ansb"]))
    s = make_scenario(starts, target=target, obstacles=obstacles, method=method,
                      safe=draw(st.floats(1.0, 8.0)), size=draw(st.floats(2.0, 30.0)))
    params = dict(s.guidance.params)
    params["collision_avoidance"] = replace(params["collision_avoidance"],
                                            activation=draw(st.sampled_from(["paper", "set-based"])))
    params["target_reaching"] = TASK_TYPES["target_reaching"].Params(gain_per_s=draw(st.floats(0.001, 0.05)))
    sim = replace(s.simulation, max_time=draw(st.floats(60.0, 400.0)))
    return replace(s, simulation=sim, guidance=replace(s.guidance, params=params))


def held_at_the_end(log, i: int) -> bool:
    """The watchdog's rule on vessel ``i``'s last minute, from its track."""
    t, p = log.time, log.positions[:, i]
    start = np.searchsorted(t, t[-1] - HOLD_WINDOW_S, side="left")
    if t[-1] - t[start] < HOLD_WINDOW_S - 0.5 * log.dt:
        return False  # not a whole minute sailed
    goal = log.goals[i]
    before, after = np.linalg.norm(p[start] - goal), np.linalg.norm(p[-1] - goal)
    return bool(np.linalg.norm(p[-1] - p[start]) < HOLD_MOVE_M and before - after < HOLD_PROGRESS * before)


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario=missions())
def test_a_run_short_of_its_goals_says_who_and_where(scenario):
    log = simulate(scenario)
    m = compute_metrics(log)
    if log.completed:
        assert m.short_of_goal == []
        return
    short = {e["vessel"] - 1: e for e in m.short_of_goal}
    assert set(short) == set(np.flatnonzero(~log.arrived[-1]).tolist())
    assert short, "a run that did not arrive has a vessel short of its goal"
    for i, e in short.items():
        np.testing.assert_allclose([e["x_m"], e["y_m"]], log.positions[-1, i], atol=1e-9)
        assert math.isclose(e["distance_m"], float(np.linalg.norm(log.positions[-1, i] - log.goals[i])),
                            abs_tol=1e-9)
        # Held at the end by the rule: the watchdog says so. The watchdog may also find a hold
        # whose window ends at the last sample when the last minute alone is not held.
        if held_at_the_end(log, i):
            assert e["held"], (i, e)
        text = short_text(e)
        assert text.startswith(e["name"] + (" held near (" if e["held"] else " still under way at ("))
        assert f"{e['distance_m']:.1f} m short of its goal" in text
