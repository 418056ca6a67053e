"""The guidance law on its own: fleet state in, planned velocities out.

:class:`Guidance` is everything the NSB/ANSB guidance needs that does not change
during a mission (the ordered tasks, the fusion, the bound). Its
:meth:`Guidance.step` is a pure function of the fleet's state and a
:class:`GuidanceMemory`, the only thing carried between calls (the onset
errors ``d - D_a0`` of eq. 13 and the last heading command). The simulator is
one caller; a bridge to real boats is another.

One step, for all vessels at once:

1. every task is evaluated (eq. 8) with its gain law;
2. the active instances are fused in priority order by null-space projection
   (eq. 4, :func:`musv.nsb.fuse`);
3. under ANSB the fused speed is bounded by each vessel's ``v_max`` keeping
   priority (:func:`musv.nsb.bound_speed`);
4. the expected heading (eq. 7) and speed are derived.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from musv.commands import heading_speed_command
from musv.fleet import FleetState
from musv.geometry import FloatArray
from musv.nsb import FusionResult, bound_speed, fuse
from musv.scenario.schema import GuidanceSpec, Scenario
from musv.tasks import TASK_TYPES, Task, TaskEval


@dataclass(frozen=True)
class GuidanceMemory:
    """What the guidance remembers between steps.

    Attributes:
        onset_error: one (N, K_task) array per task: the error norm each
            instance had when it became active (``d - D_a0`` for avoidance,
            eq. 13), NaN while inactive.
        heading: (N,) [rad] last heading command, held when the planned speed vanishes.
        leg: the mission leg being sailed (0 first; the last leg is the target).
    """

    onset_error: tuple[FloatArray, ...]
    heading: FloatArray
    leg: int = 0


@dataclass(frozen=True)
class GuidanceOutput:
    """One guidance step for N vessels and L stack levels.

    Attributes:
        velocity: (N, 2) [m/s] planned (fused, bounded) velocity.
        heading: (N,) [rad] expected heading, eq. 7.
        speed: (N,) [m/s] expected speed ``|velocity|``.
        unbounded_velocity: (N, 2) [m/s] the fused velocity before the speed bound.
        task_velocity: (N, L, 2) [m/s] each level's own velocity (eq. 8).
        contribution: (N, L, 2) [m/s] what each level adds to ``velocity``.
        active: (N, L) bool, which levels act.
        scale: (N, L) speed-bound factor applied to each contribution.
        labels: the L level names (``"avoid_obstacle_1"``, ``"target_reaching"``, ...).
        leg: the mission leg this plan was made for.
    """

    velocity: FloatArray
    heading: FloatArray
    speed: FloatArray
    unbounded_velocity: FloatArray
    task_velocity: FloatArray
    contribution: FloatArray
    active: np.ndarray
    scale: FloatArray
    labels: tuple[str, ...]
    leg: int = 0


@dataclass(frozen=True)
class Guidance:
    """NSB / ANSB guidance for one fleet.

    Attributes:
        leg_tasks: per mission leg, the behaviours, highest priority first
            (one entry for a mission without waypoints).
        v_max: (N,) [m/s] each vessel's maximum speed.
        spec: fusion settings (method, projection, bound).
        waypoints: (L, 2) [m] each leg's end (the last is the target).
        arrival_radii: (L,) [m] a leg is done when the formation centre is
            this close to its end (the last leg ends on arrival at the goals).
    """

    leg_tasks: tuple[tuple[Task, ...], ...]
    v_max: FloatArray
    spec: GuidanceSpec
    waypoints: FloatArray
    arrival_radii: FloatArray

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> Guidance:
        """Build the task stack named by ``scenario.guidance.priority``, for every leg."""
        spec = scenario.guidance
        legs = []
        for k in range(scenario.n_legs):
            leg = scenario.leg_scenario(k)
            tasks = []
            for kind in spec.priority:
                task_type = TASK_TYPES[kind]
                params = spec.params.get(kind) or task_type.Params()
                tasks.append(task_type.from_scenario(leg, params))
            legs.append(tuple(tasks))
        radii = [leg.arrival_radius for leg in scenario.legs] + [0.0]
        return cls(leg_tasks=tuple(legs), v_max=scenario.v_max(), spec=spec,
                   waypoints=scenario.waypoints(), arrival_radii=np.array(radii))

    @property
    def tasks(self) -> tuple[Task, ...]:
        """The behaviours of the first leg (every leg has the same kinds, in the same order)."""
        return self.leg_tasks[0]

    @property
    def labels(self) -> tuple[str, ...]:
        """Names of the stack levels, highest first."""
        return tuple(label for task in self.tasks for label in task.labels())

    def initial_memory(self, fleet: FleetState) -> GuidanceMemory:
        """Memory for the first step: nothing active yet, headings as the fleet's."""
        n = fleet.n_vessels
        onset = tuple(np.full((n, t.n_instances), np.nan) for t in self.tasks)
        return GuidanceMemory(onset_error=onset, heading=fleet.headings.copy())

    def step(
        self, fleet: FleetState, memory: GuidanceMemory
    ) -> tuple[GuidanceOutput, GuidanceMemory]:
        """Plan every vessel's velocity for this instant.

        Args:
            fleet: positions (and headings, speeds) now.
            memory: from :meth:`initial_memory` or the previous step.

        Returns:
            The plan, and the memory to pass to the next call.
        """
        evals: list[TaskEval] = []
        onsets: list[FloatArray] = []
        tasks = self.leg_tasks[memory.leg]
        for task, onset in zip(tasks, memory.onset_error, strict=True):
            ev = task.evaluate(fleet, onset, self.v_max)
            # An instance's onset error is taken when it becomes active and
            # released when it ends (D_a0 of eq. 13).
            onsets.append(np.where(ev.active, np.where(np.isnan(onset), ev.error, onset), np.nan))
            evals.append(ev)
        # Every instance is a level of its own, in task order then instance order.
        jacobians = [ev.jacobian[:, k] for ev in evals for k in range(ev.jacobian.shape[1])]
        velocities = [ev.velocity[:, k] for ev in evals for k in range(ev.velocity.shape[1])]
        active = np.concatenate([ev.active for ev in evals], axis=1)
        # A level no vessel has active is exactly a no-op (J = 0, v = 0: its
        # projector is I, its contribution 0), so it is left out of the fusion.
        kept = np.flatnonzero(active.any(axis=0))
        if kept.size == 0:
            kept = np.array([len(velocities) - 1])
        fused_kept = fuse([jacobians[k] for k in kept], [velocities[k] for k in kept],
                          self.spec.projection)
        n, n_levels = active.shape
        contributions = np.zeros((n, n_levels, 2))
        contributions[:, kept] = fused_kept.contributions
        if self.spec.bounded and self.spec.projection == "weighted":
            # A weight-based helm has no priorities to keep: scale the whole sum.
            size = np.linalg.norm(fused_kept.velocity, axis=-1)
            factor = np.minimum(1.0, self.v_max / np.maximum(size, 1e-300))
            scale = np.broadcast_to(factor[:, None], (n, n_levels)).copy()
            velocity = fused_kept.velocity * factor[:, None]
        elif self.spec.bounded:
            scale_kept, velocity = bound_speed(fused_kept.contributions, self.v_max)
            # A left-out level is scaled as the bound would have scaled a zero
            # contribution there: whole while nothing above it was cut, else dropped.
            scale = np.ones((n, n_levels))
            cut = np.zeros(n, dtype=bool)
            j = 0
            for k in range(n_levels):
                if j < kept.size and kept[j] == k:
                    scale[:, k] = scale_kept[:, j]
                    cut |= scale_kept[:, j] < 1.0
                    j += 1
                else:
                    scale[:, k] = np.where(cut, 0.0, 1.0)
        else:
            scale, velocity = np.ones((n, n_levels)), fused_kept.velocity
        fused = FusionResult(contributions=contributions, velocity=contributions.sum(axis=1))
        heading, speed = heading_speed_command(
            velocity, memory.heading, self.spec.heading_hold_speed
        )
        out = GuidanceOutput(
            velocity=velocity,
            heading=heading,
            speed=speed,
            unbounded_velocity=fused_kept.velocity,
            task_velocity=np.stack(velocities, axis=1),
            contribution=fused.contributions * scale[..., None],
            active=active,
            scale=scale,
            labels=self.labels,
            leg=memory.leg,
        )
        leg = memory.leg
        if leg < len(self.leg_tasks) - 1:
            centre = fleet.positions.mean(axis=0)
            if np.linalg.norm(centre - self.waypoints[leg]) <= self.arrival_radii[leg]:
                leg += 1  # the next plan is for the next leg
        return out, GuidanceMemory(onset_error=tuple(onsets), heading=heading, leg=leg)
