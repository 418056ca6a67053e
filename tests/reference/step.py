"""One guidance step computed from the maths, for checking the compiled engine against.

:func:`reference_step` plans every vessel of a fleet as a reader of the paper
would: each behaviour's task velocity (eq. 8, :mod:`reference.behaviours`),
their fusion down the priority stack (eq. 4) and the ANSB speed bound
(:mod:`reference.fusion`), then the expected heading (eq. 7) and speed. It
shares no code with the guidance engine; it reads the scenario (its goals,
slot offsets, obstacles, ``v_max`` and guidance parameters) as input only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from reference.behaviours import Instance, stack_levels
from reference.fusion import bounded, contributions


@dataclass(frozen=True)
class ReferenceMemory:
    """What carries over from one step to the next.

    Attributes:
        onset: the onset error ``e0 = d - D_a0`` (eq. 13) [m] of every avoidance
            instance acting on a vessel, keyed by ``(vessel, instance)`` with the
            instance ``("obstacle", k)`` or ``("vessel", j)`` (0-based).
        heading: (N,) [rad] the last heading command, held while the planned speed is too small.
        leg: the mission leg being sailed (0 first).
        free: (N, 2) [m/s] the free plan, the fused velocity of every level but the
            avoidance's, unbounded; NaN before a first step (or None).
    """

    onset: Mapping[tuple[int, Instance], float] = field(default_factory=dict)
    heading: np.ndarray = field(default_factory=lambda: np.zeros(0))
    leg: int = 0
    free: np.ndarray | None = None


@dataclass(frozen=True)
class ReferencePlan:
    """One step for N vessels and L stack levels (the levels in ``labels`` order).

    Attributes:
        velocity: (N, 2) [m/s] the planned velocity (fused, bounded when the bound is on).
        heading: (N,) [rad] expected heading, eq. 7, in ``(-pi, pi]`` (or held).
        speed: (N,) [m/s] ``|velocity|``.
        unbounded_velocity: (N, 2) [m/s] the fused velocity before the speed bound.
        task_velocity: (N, L, 2) [m/s] each level's own velocity (eq. 8).
        contribution: (N, L, 2) [m/s] what each level adds to ``velocity`` (after the bound).
        active: (N, L) whether each level acts.
        scale: (N, L) the bound's factor of each level (1 without the bound).
        labels: the L level names.
        leg: the mission leg this plan is for.
        touching: (N,) vessels whose bounded running sum reached ``v_max`` within
            rounding with a level added whole (an ANSB avoidance at onset, a capped
            feed-forward): there the bound's factors below are decided at the
            limit ``|S| = v_max`` (:mod:`reference.fusion`), where a plain
            floating-point root would be off by up to ``sqrt(SATURATED) v_max``.
        left_out: (N,) avoidance instances each vessel left out (more than 16
            obstacles or 16 vessels inside its safe distances at once).
        gain: (N, L) [1/s] each acting avoidance level's gain (0 for the other
            levels): how far its task velocity moves per metre its error is off.
        lever: (N, L) [m] the distance each acting avoidance level's direction is
            taken over (inf for the other levels).
    """

    velocity: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    unbounded_velocity: np.ndarray
    task_velocity: np.ndarray
    contribution: np.ndarray
    active: np.ndarray
    scale: np.ndarray
    labels: tuple[str, ...]
    leg: int = 0
    touching: np.ndarray | None = None
    left_out: np.ndarray | None = None
    gain: np.ndarray | None = None
    lever: np.ndarray | None = None


def initial_memory(headings: np.ndarray) -> ReferenceMemory:
    """The memory of a first step: no avoidance acting yet, the heading commands the fleet's (N,) [rad]."""
    return ReferenceMemory(onset={}, heading=np.array(headings, dtype=float), leg=0)


def eq7(velocity: np.ndarray) -> np.ndarray:
    """Eq. 7, the four-quadrant arctangent of (N, 2) velocities, in ``(-pi, pi]`` [rad]."""
    psi = np.arctan2(velocity[:, 1], velocity[:, 0])
    return np.where(psi == -math.pi, math.pi, psi)  # eq. 7 takes v_y = -0 as v_y >= 0


def reference_step(scenario: Any, positions: np.ndarray, headings: np.ndarray, speeds: np.ndarray,
                   memory: ReferenceMemory, time: float = 0.0) -> tuple[ReferencePlan, ReferenceMemory]:
    """Plan every vessel's velocity, heading and speed for this instant.

    Args:
        scenario: a ``musv.scenario.Scenario`` (its guidance settings, fleet, obstacles and mission).
        positions: (N, 2) [m] the vessels' positions.
        headings: (N,) [rad] their headings (for the closing speed of a vessel avoided).
        speeds: (N,) [m/s] their speeds over ground (likewise).
        memory: from :func:`initial_memory` or the previous call.
        time: [s] since the start of the mission (where moving obstacles are).

    Returns:
        The plan and the memory for the next call: each acting avoidance
        instance keeps the onset error it had when it started, and the heading
        commands are this plan's.
    """
    positions = np.asarray(positions, dtype=float)
    headings = np.asarray(headings, dtype=float)
    speeds = np.asarray(speeds, dtype=float)
    spec = scenario.guidance
    v_max = scenario.v_max()
    leg = scenario.leg_scenario(memory.leg)
    levels, left_out = stack_levels(scenario, leg, positions, headings, speeds, float(time), memory.onset,
                                    memory.free)

    task_velocity = np.stack([lv.velocity for lv in levels], axis=1)
    active = np.stack([lv.active for lv in levels], axis=1)
    contrib = contributions([lv.jacobian for lv in levels], task_velocity, spec.projection)
    unbounded = contrib.sum(axis=1)
    if spec.bounded:
        scale, touching = bounded(contrib, v_max, spec.projection)
    else:
        scale, touching = np.ones(active.shape), np.zeros(len(positions), bool)
    scaled = contrib * scale[..., None]
    velocity = scaled.sum(axis=1) if spec.bounded else unbounded
    speed = np.linalg.norm(velocity, axis=1)
    heading = np.where(speed < spec.heading_hold_speed, memory.heading, eq7(velocity))

    onset: dict[tuple[int, Instance], float] = {}
    for lv in levels:
        if lv.instance is None:
            continue
        for i in np.flatnonzero(lv.active):
            onset[(int(i), lv.instance)] = float(lv.kept[i])
    next_leg = memory.leg
    if next_leg < scenario.n_legs - 1:
        waypoint = scenario.waypoints()[next_leg]
        if np.linalg.norm(positions.mean(axis=0) - waypoint) <= scenario.legs[next_leg].arrival_radius:
            next_leg += 1
    # The free plan: the levels that are not avoidance, fused among themselves alone.
    mission = [k for k, lv in enumerate(levels) if lv.instance is None]
    free = np.zeros((len(positions), 2))
    if mission:
        free = contributions([levels[k].jacobian for k in mission], task_velocity[:, mission],
                             spec.projection).sum(axis=1)
    plan = ReferencePlan(velocity=velocity, heading=heading, speed=speed, unbounded_velocity=unbounded,
                         task_velocity=task_velocity, contribution=scaled, active=active, scale=scale,
                         labels=tuple(lv.label for lv in levels), leg=memory.leg,
                         touching=touching, left_out=left_out,
                         gain=np.stack([np.zeros(len(positions)) if lv.gain is None else lv.gain
                                        for lv in levels], axis=1),
                         lever=np.stack([np.full(len(positions), np.inf) if lv.lever is None else lv.lever
                                         for lv in levels], axis=1))
    return plan, ReferenceMemory(onset=onset, heading=heading, leg=next_leg, free=free)
