"""Set-based activation of collision avoidance: when an instance acts, lets go, and how hard it pushes.

Hand-set cases, each checked against the rule of docs/theory.md ("Set-based
activation"), then closed-loop runs on the paper's conditions against the
paper's own activation.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from helpers import make_scenario

from musv.fleet import FleetState
from musv.guidance import Guidance
from musv.metrics import compute_metrics
from musv.simulate import simulate
from musv.tasks import TASK_TYPES

#: An obstacle of radius 20 m and influence radius 4 m at the origin: safe distance d = 24 m.
OBSTACLE = ((0.0, 0.0), 20.0, 4.0)


def set_based(scenario, margin=1.0, depth=2.0):
    """``scenario`` with set-based activation (release margin, push depth [m])."""
    params = scenario.guidance.params
    avoid = replace(params["collision_avoidance"], activation="set-based", release_margin_m=margin,
                    push_depth_m=depth)
    return replace(scenario, guidance=replace(scenario.guidance,
                                              params={**params, "collision_avoidance": avoid}))


def one_vessel(target, method="ansb"):
    """One vessel (v_max 1.5 m/s), the obstacle, the target; avoidance on top."""
    return set_based(make_scenario([[0.0, 30.0]], target=target, obstacles=[OBSTACLE], method=method))


def step(g, position, memory=None, free=None):
    fleet = FleetState.at_rest(np.array([position], dtype=float))
    memory = g.initial_memory(fleet) if memory is None else memory
    if free is not None:
        memory = replace(memory, free=np.array([free], dtype=float))
    return g.step(fleet, memory, levels=True)


def acting(out):
    return bool(out.active[0, out.labels.index("avoid_obstacle_1")])


def test_the_push_grows_with_depth_from_zero_at_the_boundary():
    """ANSB: |v_a| = v_max min((d - D_a) / h, 1), along u (not eq. 13's v_max at onset)."""
    g = Guidance.from_scenario(one_vessel(target=(0.0, -100.0)))
    for depth, speed in [(0.5, 1.5 * 0.5 / 2.0), (1.0, 0.75), (3.0, 1.5)]:
        out, _ = step(g, (0.0, 24.0 - depth))
        assert acting(out)
        np.testing.assert_allclose(out.task_velocity[0, 0], [0.0, speed], atol=1e-12)


def test_the_paper_activation_pushes_at_v_max_however_shallow():
    s = make_scenario([[0.0, 30.0]], target=(0.0, -100.0), obstacles=[OBSTACLE])
    g = Guidance.from_scenario(s)
    out, _ = step(g, (0.0, 23.9))
    np.testing.assert_allclose(out.task_velocity[0, 0], [0.0, 1.5], atol=1e-12)


def test_an_instance_acts_only_while_the_free_plan_leads_in():
    g = Guidance.from_scenario(one_vessel(target=(0.0, -100.0)))
    inward, outward = (0.0, -1.0), (0.0, 1.0)  # at (0, 23): u = (0, 1)
    assert acting(step(g, (0.0, 23.0), free=inward)[0])
    assert not acting(step(g, (0.0, 23.0), free=outward)[0])
    assert not acting(step(g, (0.0, 23.0), free=(1.0, 0.0))[0])  # tangential: u . v_free = 0, let go
    assert acting(step(g, (0.0, 23.0))[0])  # a first step (NaN): inside d, as the paper's


def test_an_acting_instance_holds_the_distance_past_d_until_the_margin():
    g = Guidance.from_scenario(one_vessel(target=(30.0, -100.0)))  # beyond the obstacle, off its axis
    out, memory = step(g, (0.0, 23.0))
    assert acting(out) and memory.instance[0, 0] == 0
    inward = np.array([[0.3, -1.0]])
    # Outside d, within the margin (d + 1 m): still acting, with zero error, so the
    # vessel is held at its distance: no radial velocity at all. Along the circle
    # (u = (0, 1), starboard of the approach t = (1, 0), the free plan's own
    # side), the avoidance adds what the free plan asked for inward less its own
    # slide: max(0, 1.0 - 0.3) = 0.7 m/s.
    out, memory = g.step(FleetState.at_rest(np.array([[0.0, 24.5]])), replace(memory, free=inward),
                         levels=True)
    assert acting(out)
    np.testing.assert_allclose(out.task_velocity[0, 0], [0.7, 0.0], atol=1e-12)
    assert abs(out.velocity[0, 1]) < 1e-12 and out.velocity[0, 0] > 0.0
    # Past the margin: let go, whatever the free plan.
    out, after = g.step(FleetState.at_rest(np.array([[0.0, 25.01]])), replace(memory, free=inward),
                        levels=True)
    assert not acting(out) and after.instance[0, 0] == -1
    # Not acting before, outside d: it does not start (the margin only delays a release).
    out, _ = g.step(FleetState.at_rest(np.array([[0.0, 24.5]])), replace(after, free=inward), levels=True)
    assert not acting(out)


@pytest.mark.parametrize(("free", "side", "circulation"), [
    # Straight at the centre: no slide of its own, round to starboard of the approach.
    # The approach is -y (heading -90 degrees); its starboard is +x.
    ((0.0, -1.0), -1.0, (1.0, 0.0)),
    # A slide to port (-x) of more than a tenth of the speed: that side is kept,
    # and the circulation makes up the rest: max(0, 1 - 0.5) along -x.
    ((-0.5, -1.0), 1.0, (-0.5, 0.0)),
    # A slide to port of less than a tenth: starboard all the same, against the
    # slide: max(0, 1 + 0.05) along +x.
    ((-0.05, -1.0), -1.0, (1.05, 0.0)),
])
def test_the_side_is_chosen_at_onset_and_kept(free, side, circulation):
    g = Guidance.from_scenario(one_vessel(target=(0.0, -100.0)))
    _, first = step(g, (0.0, 30.0))  # outside: nothing acts, the memory has a free plan
    out, memory = g.step(FleetState.at_rest(np.array([[0.0, 23.0]])), replace(first, free=np.array([free])),
                         levels=True)
    assert acting(out) and memory.onset[0, 0] == side
    push = 1.5 * 1.0 / 2.0  # depth 1 m of h = 2 m
    np.testing.assert_allclose(out.task_velocity[0, 0], np.add(circulation, (0.0, push)), atol=1e-12)
    # Kept: a later free plan sliding the other way does not change the side.
    other = (-free[0] if free[0] else 0.5, -1.0)
    _, later = g.step(FleetState.at_rest(np.array([[0.0, 23.0]])), replace(memory, free=np.array([other])),
                      levels=True)
    assert later.onset[0, 0] == side


def test_the_memory_carries_the_free_plan():
    """The free plan is the target-reaching velocity alone here (the only other level)."""
    g = Guidance.from_scenario(one_vessel(target=(0.0, -100.0)))
    out, memory = step(g, (0.0, 23.0))
    target = out.task_velocity[0, out.labels.index("target_reaching")]
    np.testing.assert_allclose(memory.free[0], target, atol=1e-12)
    assert target[1] < 0.0  # toward the target, into the obstacle


def test_vessels_avoid_each_other_set_based_with_the_margin():
    s = set_based(make_scenario([[0.0, 0.0], [0.0, 4.0]], target=(0.0, -100.0), safe=5.0))
    g = Guidance.from_scenario(s)
    fleet = FleetState.at_rest(np.array([[0.0, 0.0], [0.0, 5.5]]))
    memory = g.initial_memory(fleet)
    label = "avoid_usv_1"
    # USV2 outside d = 5 m and not acting before: not acting.
    out, memory = g.step(fleet, memory, levels=True)
    assert not out.active[1, out.labels.index(label)]
    # Inside d, free plan leading toward USV1 (its target is past it): acting.
    inside = FleetState.at_rest(np.array([[0.0, 0.0], [0.0, 4.5]]))
    out, memory = g.step(inside, memory, levels=True)
    assert out.active[1, out.labels.index(label)]
    # Back out to 5.5 m (inside the 1 m margin), the free plan still leads in: still acting.
    out, memory = g.step(fleet, memory, levels=True)
    assert out.active[1, out.labels.index(label)]


def passing(offset, method="ansb", model="kinematic", dt=1.0, activation="set-based"):
    """One vessel from (0, 0) to (200, 0) m past an obstacle (radius 10 m, influence 2 m) at (100, offset)."""
    s = make_scenario([[0.0, 0.0]], target=(200.0, 0.0), obstacles=[((100.0, offset), 10.0, 2.0)],
                      method=method)
    s = replace(s, simulation=replace(s.simulation, model=model, dt=dt))
    return set_based(s) if activation == "set-based" else s


def sailed(log):
    """Length of vessel 1's track [m], and its y [m] where it passes the obstacle (x = 100 m)."""
    track = log.positions[:, 0]
    length = float(np.sum(np.linalg.norm(np.diff(track, axis=0), axis=1)))
    return length, float(track[np.argmin(np.abs(track[:, 0] - 100.0)), 1])


@pytest.mark.parametrize("method", ["nsb", "ansb"])
@pytest.mark.parametrize("offset", [8.0, 3.0, 0.0])
def test_one_vessel_goes_round_an_obstacle_on_its_course_without_chatter(method, offset):
    """Issue 16: avoidance switches on once and off once, the track at most 1.3 times the straight
    line, and a course through the obstacle's centre goes round it to starboard (+y, east, for a
    vessel sailing north). Kinematic, 1 s steps."""
    log = simulate(passing(offset, method))
    m = compute_metrics(log)
    assert log.completed
    assert m.avoidance_switches == [2]
    assert m.heading_jumps[0] <= 1  # at most the one at onset
    length, y = sailed(log)
    assert length <= 1.3 * 200.0
    if offset == 0.0:
        assert y > 10.0  # round the starboard side of the obstacle (radius 10 m)
    else:
        assert y < offset - 10.0  # the short way round: the side away from the obstacle's centre
    assert m.min_obstacle_clearance_m > 0.0


def test_the_paper_activation_chatters_where_the_set_based_does_not():
    """The same pass under eqs. 12-13: on and off along the safe circle, each onset at v_max."""
    m = compute_metrics(simulate(passing(3.0, activation="paper")))
    assert m.avoidance_switches[0] > 10 and m.heading_jumps[0] > 10


def test_a_boat_goes_round_to_starboard_under_the_nominal_model():
    """Dolphin-I under PID control, 0.1 s cycles, ANSB, straight at the obstacle's centre."""
    log = simulate(passing(0.0, model="nomoto", dt=0.1))
    m = compute_metrics(log)
    assert log.completed and m.avoidance_switches == [2] and m.heading_jumps[0] <= 1
    length, y = sailed(log)
    assert length <= 1.3 * 200.0 and y > 10.0


def test_the_paper_activation_is_still_the_default():
    assert TASK_TYPES["collision_avoidance"].Params().activation == "paper"


@pytest.mark.parametrize("method", ["nsb", "ansb"])
@pytest.mark.parametrize("task_set", ["per-vessel", "barycentre"])
def test_a_pentagon_goes_round_an_obstacle_on_its_course(method, task_set):
    """Issue 16: a pentagon (20 m) sailing 400 m with an obstacle (radius 10 m, influence 2 m)
    on the course of its centre and of its leading vessel. Every vessel arrives within 1.3 times
    its straight line; the leader, straight at the obstacle's centre, goes round to starboard
    (+y), the others the short way round or clear of it; nobody enters the obstacle. Kinematic,
    1 s steps, set-based."""
    from musv.formations import SHAPES

    body = SHAPES["polygon"](5, 20.0)
    body = body - body.mean(axis=0)
    s = make_scenario(body.tolist(), target=(400.0, 0.0), obstacles=[((200.0, 0.0), 10.0, 2.0)],
                      method=method, size=20.0)
    s = set_based(replace(s, guidance=replace(s.guidance, task_set=task_set)))
    log = simulate(s)
    m = compute_metrics(log)
    assert log.completed
    assert m.min_obstacle_clearance_m > 0.0
    for i in range(5):
        track = log.positions[:, i]
        length = float(np.sum(np.linalg.norm(np.diff(track, axis=0), axis=1)))
        assert length <= 1.3 * float(np.linalg.norm(log.goals[i] - track[0]))
    abeam = log.positions[np.argmin(np.abs(log.positions[:, 0, 0] - 200.0)), 0]
    assert abeam[1] > 10.0  # the leader (slot 1, ahead of the centre) round the starboard side
    assert max(m.avoidance_switches) <= 4
