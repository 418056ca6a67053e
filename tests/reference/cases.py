"""Random fleets for comparing the engine with the reference (Hypothesis strategies).

A case is a scenario (method, projection, bound, priority order, gains,
inter-vessel rule, motion compensation, heading hold, formation, waypoints,
obstacles: fixed and moving circles, convex and concave polygons) and a
fleet state that is often awkward on purpose: vessels inside each other's
and the obstacles' safe distances, two vessels on one point, a vessel on a
circle's centre, on a polygon's outline, inside a polygon, or on its own goal.

Scenarios are built as ``tests/helpers.py`` builds them, with the tasks'
``Params`` dataclasses as their guidance parameters (inputs only: the
reference itself imports nothing from the engine, the tasks or the fusion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import shapely
from helpers import make_scenario
from hypothesis import assume
from hypothesis import strategies as st

from musv.formations import SHAPES
from musv.scenario import LegSpec, ObstacleSpec, Scenario
from musv.tasks import TASK_TYPES
from reference.behaviours import obstacle_motion

KINDS = ("collision_avoidance", "target_reaching", "formation")

coord = st.floats(-60.0, 60.0, allow_nan=False)
point = st.tuples(coord, coord)
# A fraction of a safe distance, kept clear of 1 so that no vessel sits on the
# edge of a safe distance, where activity would be decided by rounding.
fraction = st.floats(0.0, 1.3).filter(lambda f: abs(f - 1.0) > 1e-6)
#: The fleet sizes of the issue.
FLEET_SIZES = st.integers(2, 8)


@dataclass(frozen=True)
class Case:
    """A scenario and the fleet's state at one instant."""

    scenario: Scenario
    positions: np.ndarray
    headings: np.ndarray
    speeds: np.ndarray
    time: float


@st.composite
def obstacles(draw) -> ObstacleSpec:
    """A circle (fixed, at a constant velocity, or on a timed track) or a star-shaped polygon."""
    kind = draw(st.sampled_from(["circle", "moving", "track", "polygon", "polygon"]))
    # None, or one well above rounding: a vessel on a polygon's outline is active iff r_in > 0.
    influence = draw(st.one_of(st.just(0.0), st.floats(0.01, 5.0)))
    if kind == "polygon":
        k = draw(st.integers(3, 7))
        centre = np.array(draw(point))
        jitter = draw(st.lists(st.floats(-0.3, 0.3), min_size=k, max_size=k))
        radii = draw(st.lists(st.floats(2.0, 15.0), min_size=k, max_size=k))
        turn = draw(st.floats(-math.pi, math.pi))
        angles = turn + 2.0 * math.pi * (np.arange(k) + np.array(jitter)) / k
        if draw(st.booleans()):
            angles = angles[::-1]  # clockwise outlines too
        vertices = centre + np.array(radii)[:, None] * np.column_stack([np.cos(angles), np.sin(angles)])
        assume(shapely.Polygon(vertices).is_valid)
        return ObstacleSpec(shape="polygon", vertices=tuple(map(tuple, vertices.tolist())),
                            influence_radius=influence)
    radius = draw(st.floats(0.5, 15.0))
    if kind == "track":
        times = np.cumsum(draw(st.lists(st.floats(1.0, 30.0), min_size=2, max_size=3)))
        times -= draw(st.floats(0.0, 10.0))
        track = tuple((float(t), *draw(point)) for t in times)
        return ObstacleSpec(centre=track[0][1:], radius=radius, influence_radius=influence, track=track)
    velocity = draw(st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0))) if kind == "moving" else (0.0, 0.0)
    return ObstacleSpec(centre=draw(point), radius=radius, influence_radius=influence, velocity=velocity)


@st.composite
def scenarios(draw, n_vessels=FLEET_SIZES, methods=("nsb", "ansb"),
              projections=("successive", "augmented", "weighted")) -> Scenario:
    """A random scenario: fleet, mission, obstacles and every guidance setting the engine offers."""
    n = draw(n_vessels)
    method = draw(st.sampled_from(methods))
    starts = draw(st.lists(point, min_size=n, max_size=n))
    target = draw(st.tuples(st.floats(-150.0, 150.0), st.floats(-150.0, 150.0)))
    v_max = draw(st.lists(st.floats(0.2, 3.0), min_size=n, max_size=n))
    base = make_scenario(starts, target=target, method=method, v_max=v_max)
    priority = list(draw(st.permutations(KINDS)))
    if draw(st.integers(0, 5)) == 0:  # now and then a stack without one of the behaviours
        priority.pop(draw(st.integers(0, 2)))
    params = {
        "target_reaching": TASK_TYPES["target_reaching"].Params(
            gain_per_s=draw(st.floats(1e-4, 0.05)), regulation_radius_m=draw(st.floats(1.0, 100.0))),
        "formation": TASK_TYPES["formation"].Params(
            gain_per_s=draw(st.floats(1e-3, 0.2)), threshold_m=draw(st.floats(1.0, 50.0))),
        "collision_avoidance": TASK_TYPES["collision_avoidance"].Params(
            gain_per_s=draw(st.floats(1e-3, 0.5)), vessel_safe_distance_m=draw(st.floats(0.5, 20.0)),
            inter_vessel_rule=draw(st.sampled_from(["logical", "symmetric"])),
            compensate_vessel_motion=draw(st.booleans()),
            activation=draw(st.sampled_from(["paper", "set-based"])),
            release_margin_m=draw(st.sampled_from([0.0, 1.0, 3.0])), push_depth_m=draw(st.floats(0.1, 5.0))),
    }
    hold = draw(st.one_of(st.sampled_from([0.0, 1e-3]), st.floats(0.0, 3.0)))
    guidance = replace(base.guidance, priority=tuple(priority), params=params,
                       projection=draw(st.sampled_from(projections)),
                       speed_bound=draw(st.sampled_from([None, True, False])), heading_hold_speed=hold)
    orientation = draw(st.one_of(st.none(), st.floats(-math.pi, math.pi)))
    formation = replace(base.formation, shape=draw(st.sampled_from(sorted(SHAPES))),
                        size=draw(st.floats(2.0, 30.0)), orientation=orientation,
                        assignment=draw(st.sampled_from(["optimal", "fixed"])))
    obs = tuple(draw(st.lists(obstacles(), min_size=0, max_size=3)))
    legs: tuple[LegSpec, ...] = ()
    if draw(st.integers(0, 3)) == 0:  # now and then a mission with waypoints
        legs = tuple(LegSpec(waypoint=draw(point), arrival_radius=draw(st.floats(1.0, 150.0)))
                     for _ in range(draw(st.integers(1, 2))))
    return replace(base, guidance=guidance, formation=formation, obstacles=obs, legs=legs)


@st.composite
def positions_in(draw, scenario: Scenario, t: float) -> np.ndarray:
    """Fleet positions for ``scenario`` at time ``t``, with the awkward placements listed above."""
    n = scenario.n_vessels
    safe = scenario.guidance.params["collision_avoidance"].vessel_safe_distance_m
    goals = scenario.leg_scenario(0).goals()
    out = np.zeros((n, 2))
    for i in range(n):
        options = ["free", "goal"]
        if i > 0:
            options += ["near_vessel", "near_vessel", "on_vessel"]
        if scenario.obstacles:
            options += ["near_obstacle", "near_obstacle", "on_obstacle"]
        how = draw(st.sampled_from(options))
        if how == "free":
            out[i] = draw(point)
        elif how == "goal":
            out[i] = goals[i]
        elif how in ("near_vessel", "on_vessel"):
            j = draw(st.integers(0, i - 1))
            rho = draw(fraction) * safe if how == "near_vessel" else 0.0
            angle = draw(st.floats(-math.pi, math.pi))
            out[i] = out[j] + rho * np.array([math.cos(angle), math.sin(angle)])
        else:
            o = scenario.obstacles[draw(st.integers(0, len(scenario.obstacles) - 1))]
            angle = draw(st.floats(-math.pi, math.pi))
            direction = np.array([math.cos(angle), math.sin(angle)])
            if o.shape == "polygon":
                v = np.asarray(o.vertices)
                if how == "on_obstacle":  # the middle of an edge
                    k = draw(st.integers(0, len(v) - 1))
                    out[i] = 0.5 * (v[k] + v[(k + 1) % len(v)])
                else:  # anywhere from inside to beyond the influence radius
                    out[i] = v.mean(axis=0) + draw(st.floats(0.0, 20.0)) * direction
            else:
                centre, _ = obstacle_motion(o, t)
                rho = 0.0 if how == "on_obstacle" else draw(fraction) * (o.radius + o.influence_radius)
                out[i] = centre + rho * direction
    return out


@st.composite
def cases(draw, **kwargs) -> Case:
    """A scenario and a fleet state (positions, headings, speeds, time) in it."""
    scenario = draw(scenarios(**kwargs))
    n = scenario.n_vessels
    t = draw(st.floats(0.0, 60.0))
    return Case(scenario=scenario, positions=draw(positions_in(scenario, t)),
                headings=np.array(draw(st.lists(st.floats(-math.pi, math.pi), min_size=n, max_size=n))),
                speeds=np.array(draw(st.lists(st.floats(0.0, 3.0), min_size=n, max_size=n))), time=t)
