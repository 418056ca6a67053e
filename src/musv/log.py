"""SimLog: the per-step record of a run, in arrays, with readable files on disk.

Sample ``k`` holds the fleet at ``time[k]`` and the plan the guidance computed
from that state (applied over the following step). Arrays are shaped
(T steps, N vessels, ...) and (T, N, L levels, ...) for per-level data.
"""

from __future__ import annotations

import csv
import io
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from musv.geometry import FloatArray

#: Unit written in the CSV for each command column (angles go out in degrees).
COMMAND_UNITS = {"heading": "deg", "speed": "mps", "rudder": "deg", "voltage": "V"}

#: Rows of ``log.csv`` formatted at once (a bound on the memory it takes).
CSV_ROWS_AT_ONCE = 4096
#: zlib level of ``log.npz``: 1, five times as fast as NumPy's ``savez_compressed`` (6)
#: for files about a fifth larger.
NPZ_LEVEL = 1


@dataclass(frozen=True)
class SimLog:
    """Everything logged by one run.

    Attributes:
        scenario: name of the scenario; ``method``: "ansb" or "nsb";
            ``model``: "kinematic" or "nomoto".
        vessel_names: N names; ``labels``: L stack-level names, highest first.
        time: (T,) [s].
        positions: (T, N, 2) [m].
        velocity: (T, N, 2) [m/s] planned (fused, bounded) velocity.
        unbounded_velocity: (T, N, 2) [m/s] fused velocity before the bound.
        heading: (T, N) [rad] expected heading.
        task_velocity: (T, N, L, 2) [m/s] each level's own velocity (eq. 8).
        contribution: (T, N, L, 2) [m/s] each level's share of ``velocity``.
        active: (T, N, L) bool.
        arrived: (T, N) bool, sticky once a vessel has reached its goal.
        actual_heading, actual_speed, yaw_rate: (T, N) [rad, m/s, rad/s] what
            the vessels did (equal to the plan for the kinematic model).
        command: (T, N, n_u) command applied over the following step, columns
            ``command_names`` (heading, speed for the kinematic model; rudder
            [rad], voltage [V] for the Nomoto model).
        goals: (N, 2) [m] at the final target; target: (2,) [m].
        waypoints: (L, 2) [m] each mission leg's end (the last is the target).
        leg: (T,) the leg each plan was made for.
        leg_offsets: (L, N, 2) [m] each leg's slot offsets (the last: ``slot_offsets``).
        obstacle_specs: the M obstacles as plain dicts (fields of
            :class:`musv.obstacles.Obstacle`).
        obstacle_distance: (T, N, M) [m] each vessel's signed distance from
            each obstacle's boundary (negative inside).
        obstacle_centres: (T, M, 2) [m] circle centres over time (a polygon's
            first vertex).
        v_max: (N,) [m/s]; slot_offsets: (N, 2) [m].
        completed: every vessel arrived before ``max_time``.
        interrupted: the run was stopped by the user; the log holds what was done.
        formation_offsets: (T, N, 2) [m] each vessel's formation slot at each
            step, which the formation error is measured against: as the
            guidance set it (a formation that turns with its path), else the
            leg's (``leg_offsets``); None: not recorded (then the leg's).
        path_points: (P, 2) [m] the vertices of the path the fleet's centre
            followed (``[mission.path]``), None without one.
        heading_reference: (T, N) [rad] the heading handed to the autopilot (or
            sailed by the kinematic vessel) over the following step: ``heading``
            steered against the vessel's drift estimate when it compensates a
            current, and turned at no more than its turn rate under
            ``[simulation] heading_rate_limit``; None: not recorded (a live
            session's, where the boat's own autopilot takes ``heading``).
        filter_status: (T, N) int8, the safety filter's status of each plan
            (:class:`musv.safety.Status`: 0 feasible, 1 infeasible, the safest
            velocity taken); None: the filter was off (``[guidance.safety_filter]``).
        traffic: the ships in traffic (``[[traffic]]``), each as
            :meth:`musv.traffic.Ship.record` gives it: name, size, safe domain,
            and ``obstacle``, the index of the moving circle that sailed it.
    """

    scenario: str
    method: str
    model: str
    vessel_names: tuple[str, ...]
    labels: tuple[str, ...]
    command_names: tuple[str, ...]
    time: FloatArray
    positions: FloatArray
    velocity: FloatArray
    unbounded_velocity: FloatArray
    heading: FloatArray
    task_velocity: FloatArray
    contribution: FloatArray
    active: np.ndarray
    arrived: np.ndarray
    actual_heading: FloatArray
    actual_speed: FloatArray
    yaw_rate: FloatArray
    command: FloatArray
    goals: FloatArray
    waypoints: FloatArray
    leg: np.ndarray
    leg_offsets: FloatArray
    target: FloatArray
    obstacle_specs: tuple[dict, ...]
    obstacle_distance: FloatArray
    obstacle_centres: FloatArray
    v_max: FloatArray
    slot_offsets: FloatArray
    dt: float
    completed: bool
    interrupted: bool = False
    meta: dict[str, Any] = field(default_factory=dict)
    formation_offsets: FloatArray | None = None
    path_points: FloatArray | None = None
    heading_reference: FloatArray | None = None
    filter_status: np.ndarray | None = None
    traffic: tuple[dict, ...] = ()

    @property
    def n_steps(self) -> int:
        """T, the number of logged samples."""
        return int(self.time.shape[0])

    @property
    def speed(self) -> FloatArray:
        """(T, N) [m/s] planned speed."""
        return np.linalg.norm(self.velocity, axis=-1)

    def arrival_times(self) -> FloatArray:
        """(N,) [s] first time each vessel was at its goal; NaN if never."""
        hit = self.arrived.any(axis=0)
        first = np.argmax(self.arrived, axis=0)
        return np.where(hit, self.time[first], np.nan)

    def save(self, directory: str | Path) -> None:
        """Write ``log.npz`` (every array) and ``log.csv`` (one row per step and vessel)."""
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, Any] = {k: v for k, v in self.__dict__.items() if isinstance(v, np.ndarray)}
        header = {k: v for k, v in self.__dict__.items() if not isinstance(v, np.ndarray)}
        write_npz(out / "log.npz", header=np.asarray(json.dumps(header, default=list)), **arrays)
        self.write_csv(out / "log.csv")

    def write_csv(self, path: str | Path) -> None:
        """One row per (step, vessel): position, planned velocity, heading, active levels.

        Formatted column by column (a run of the nominal model has a quarter of
        a million rows): the numbers with ``%`` formats, the same digits as
        ``f"{x:.4f}"``; names and level lists quoted as :mod:`csv` quotes them.
        """
        n_vessels, n_steps = len(self.vessel_names), self.n_steps
        angle = {c for c in self.command_names if COMMAND_UNITS.get(c) == "deg"}
        header = ["time_s", "vessel", "x_m", "y_m", "planned_vx_mps", "planned_vy_mps",
                  "planned_speed_mps", "planned_heading_deg", "speed_mps", "heading_deg",
                  *(f"command_{c}_{COMMAND_UNITS.get(c, 'si')}" for c in self.command_names),
                  "arrived", "active_levels"]
        # Each (step, vessel)'s active levels, as text: one string per distinct pattern.
        active = self.active.reshape(n_steps * n_vessels, -1)
        if active.shape[0] and 0 < active.shape[1] <= 62:
            # Each row as the bits of one integer: np.unique of integers hashes, where
            # np.unique(axis=0) sorts the rows (0.7 s for a nominal run's 256 000).
            bits = np.arange(active.shape[1], dtype=np.int64)
            codes, which = np.unique(active.astype(np.int64) @ (np.int64(1) << bits), return_inverse=True)
            patterns = ((codes[:, None] >> bits) & 1).astype(bool)
        elif active.shape[0] and active.shape[1]:
            patterns, which = np.unique(active, axis=0, return_inverse=True)
        else:  # no steps, or no level columns
            patterns, which = np.zeros((1, active.shape[1]), dtype=bool), np.zeros(active.shape[0], dtype=int)
        levels = [_csv_field(";".join(lab for lab, a in zip(self.labels, row, strict=True) if a))
                  for row in patterns]
        names = [_csv_field(name) for name in self.vessel_names]
        columns = [
            np.repeat(self.time, n_vessels), None,
            self.positions[..., 0], self.positions[..., 1], self.velocity[..., 0], self.velocity[..., 1],
            self.speed, np.degrees(self.heading), self.actual_speed, np.degrees(self.actual_heading),
            *(np.degrees(self.command[..., c]) if name in angle else self.command[..., c]
              for c, name in enumerate(self.command_names)),
            self.arrived.astype(np.int64),
        ]
        row = ("%.3f,%s,%.4f,%.4f,%.5f,%.5f,%.5f,%.3f,%.5f,%.3f,"
               + "".join("%.5f," for _ in self.command_names) + "%d,%s\r\n")
        with open(path, "w", newline="", encoding="utf-8") as fh:
            csv.writer(fh).writerow(header)
            rows = n_steps * n_vessels
            for first in range(0, rows, CSV_ROWS_AT_ONCE):
                part = slice(first, min(rows, first + CSV_ROWS_AT_ONCE))
                values = [[names[k % n_vessels] for k in range(part.start, part.stop)] if c is None
                          else np.ravel(c)[part].tolist() for c in columns]
                values.append([levels[k] for k in np.ravel(which)[part]])
                fh.write("".join(map(row.__mod__, zip(*values, strict=True))))

    @classmethod
    def load(cls, directory: str | Path) -> SimLog:
        """Read a log written by :meth:`save`."""
        with np.load(Path(directory) / "log.npz") as data:
            header = json.loads(str(data["header"]))
            arrays = {k: data[k] for k in data.files if k != "header"}
        header["vessel_names"] = tuple(header["vessel_names"])
        header["labels"] = tuple(header["labels"])
        header["command_names"] = tuple(header["command_names"])
        header["obstacle_specs"] = tuple(header["obstacle_specs"])
        header["traffic"] = tuple(header.get("traffic", ()))
        return cls(**header, **arrays)


def _csv_field(text: str) -> str:
    """``text`` as :mod:`csv` writes one field (quoted if it must be)."""
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="").writerow([text])
    return buffer.getvalue()


def write_npz(path: str | Path, **arrays: np.ndarray) -> None:
    """``np.savez_compressed``'s file (``np.load`` reads it), compressed at :data:`NPZ_LEVEL`."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=NPZ_LEVEL) as zf:
        for name, value in arrays.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(value), allow_pickle=False)
