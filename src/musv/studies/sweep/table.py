"""The sweep's table: its columns, the streamed ``runs.csv``, and ``summary.md``.

``runs.csv`` holds one row per finished run. Rows are appended and flushed as
runs finish, in whatever order they finish, so an interrupted sweep keeps
every row written; a run counts as done when its row is in the file. When a
session ends normally the file is rewritten sorted by ``run_id`` (atomically),
so a finished sweep's table does not depend on the order the workers finished.

Cells: numbers in Python's shortest round-trip form (a float read back is the
same float), booleans ``True`` / ``False``, an empty cell for "undefined"
(NaN, e.g. the sailing time of a run that did not arrive).
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from musv.studies.sweep.spec import LABELS, SweepError, SweepSpec

ID_COLUMNS = ("run_id", "grid_point", "sample")
#: Outcome and metrics of a run (see :func:`judge` and ``musv.metrics.Metrics``).
METRIC_COLUMNS = (
    "success",                      # completed, no obstacle entered, no collision
    "failure",                      # why not: "timeout", "obstacle", "collision", "error", joined by "+"
    "completed",                    # every vessel reached its goal before max_time
    "sailing_time_s",               # when the last vessel reached its goal; empty if not
    "max_expected_speed_mps",       # largest planned speed of any vessel
    "formation_rms_error_m",        # RMS over time and vessels of the formation error
    "final_formation_error_m",      # largest formation error at the end
    "min_inter_vessel_distance_m",  # closest approach of two vessels (between samples too)
    "min_inter_vessel_time_s",      # when it happened (0: the start already was the closest)
    "min_obstacle_clearance_m",     # closest approach to an obstacle's boundary, < 0 inside
    "speed_bound_violations",       # samples with a planned speed above v_max
    "steps",                        # logged samples
    "error",                        # the exception, if the run raised one
)
#: Per-run compute time [s]; differs between machines and runs, so never compared.
TIMING_COLUMNS = ("wall_time_s",)
INT_COLUMNS = frozenset({"run_id", "grid_point", "sample", "steps", "speed_bound_violations"})
BOOL_COLUMNS = frozenset({"success", "completed"})
TEXT_COLUMNS = frozenset({"method", "safety_filter", "failure", "error"})
FAILURES = ("timeout", "obstacle", "collision", "error")


def parameter_columns(spec: SweepSpec) -> list[str]:
    """The method, every gridded and perturbed scalar, and the largest displacements."""
    cols = ["method"] + [name for name, _ in spec.grid if name != "method"]
    cols += [name for name, _ in spec.distributions]
    if spec.perturbs_starts:
        cols.append("start_shift_max_m")
    if spec.perturbs_obstacles:
        cols.append("obstacle_shift_max_m")
    return cols


def position_columns(spec: SweepSpec) -> list[str]:
    """Perturbed start positions and obstacle centres, 1-based, ``x`` then ``y``."""
    cols = []
    if spec.perturbs_starts:
        cols += [f"start_{i}_{a}_m" for i in range(1, spec.base.n_vessels + 1) for a in "xy"]
    if spec.perturbs_obstacles:
        cols += [f"obstacle_{k}_{a}_m" for k in range(1, len(spec.base.obstacles) + 1) for a in "xy"]
    return cols


def columns(spec: SweepSpec) -> list[str]:
    """Every column of ``runs.csv``, in order."""
    return [*ID_COLUMNS, *parameter_columns(spec), *METRIC_COLUMNS, *position_columns(spec),
            *TIMING_COLUMNS]


@dataclass(frozen=True)
class Swept:
    """A column the results are summarised and plotted against.

    Attributes:
        name: the column.
        continuous: values are drawn at random and grouped into bins;
            otherwise each value is a group of its own.
    """

    name: str
    continuous: bool

    @property
    def label(self) -> str:
        """The column's label in the summary and the plots, with its unit (its name if it has none)."""
        return LABELS.get(self.name, self.name)


def swept(spec: SweepSpec) -> list[Swept]:
    """The columns to summarise by: gridded values, perturbed scalars and displacements."""
    out = [Swept(name, False) for name, values in spec.grid if len(values) > 1]
    out += [Swept(name, True) for name, _ in spec.distributions]
    if spec.perturbs_starts:
        out.append(Swept("start_shift_max_m", True))
    if spec.perturbs_obstacles:
        out.append(Swept("obstacle_shift_max_m", True))
    return out


def judge(metrics: Mapping[str, Any], collision_distance: float) -> tuple[bool, str]:
    """``(success, failure)`` of a run from its metrics (``Metrics.to_dict()``, NaN as ``None``).

    Success: every vessel arrived before ``max_time``, no vessel entered an
    obstacle (clearance >= 0; the obstacle is the disc of ``radius_m``, not the
    influence ring), and no two vessels came closer than
    ``collision_distance`` [m]. A fleet of one vessel or a scenario without
    obstacles cannot fail the respective check.
    """
    reasons = []
    if not metrics["completed"]:
        reasons.append("timeout")
    clearance = metrics["min_obstacle_clearance_m"]
    if clearance is not None and clearance < 0:
        reasons.append("obstacle")
    closest = metrics["min_inter_vessel_distance_m"]
    if closest is not None and closest < collision_distance:
        reasons.append("collision")
    return not reasons, "+".join(reasons)


# --------------------------------------------------------------------------- cells


def format_cell(value: Any) -> str:
    """One CSV cell (see the module docstring)."""
    if value is None:
        return ""
    if isinstance(value, bool | np.bool_):
        return "True" if value else "False"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return "" if math.isnan(value) else repr(float(value))
    return " ".join(str(value).split())  # one line: a row is one line of the file


def parse_cell(column: str, text: str) -> Any:
    """A cell read back: int, bool, str or float (NaN for an empty numeric cell)."""
    if column in TEXT_COLUMNS:
        return text
    if column in BOOL_COLUMNS:
        return text == "True"
    if text == "":
        return math.nan
    return int(text) if column in INT_COLUMNS else float(text)


def parse_rows(rows: Iterable[Mapping[str, str]]) -> list[dict[str, Any]]:
    """Typed copies of raw rows."""
    return [{k: parse_cell(k, v) for k, v in row.items()} for row in rows]


# --------------------------------------------------------------------------- the file


class RunsTable:
    """``runs.csv``: append-only while a sweep runs, read back to resume.

    Args:
        path: the file.
        columns: its header; a file with another header is refused.
    """

    def __init__(self, path: str | Path, columns: Sequence[str]) -> None:
        """Name the file and its header; nothing is opened until the first :meth:`append`."""
        self.path = Path(path)
        self.columns = list(columns)
        self._fh: Any = None
        self._writer: Any = None

    def read(self) -> list[dict[str, str]]:
        """The complete rows on disk, first occurrence of each run id, in file order.

        A last line cut short (the process was killed while writing it) is
        removed from the file, so the run is simply done again.
        """
        if not self.path.exists():
            return []
        self._repair_tail()
        with open(self.path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                return []
            if header != self.columns:
                raise SweepError(f"{self.path}: its columns are not this sweep's; use --restart "
                                 "to start over or --out for another folder")
            rows, seen = [], set()
            for line, cells in enumerate(reader, 2):
                if len(cells) != len(self.columns):
                    raise SweepError(f"{self.path}: line {line}: expected {len(self.columns)} "
                                     f"cells, got {len(cells)}; the file was edited or corrupted")
                row = dict(zip(self.columns, cells, strict=True))
                if row["run_id"] not in seen:
                    seen.add(row["run_id"])
                    rows.append(row)
        return rows

    def finished_ids(self) -> set[int]:
        """Run ids with a row on disk."""
        return {int(r["run_id"]) for r in self.read()}

    def _repair_tail(self) -> None:
        with open(self.path, "rb+") as fh:
            data = fh.read()
            if data and not data.endswith(b"\n"):
                fh.truncate(data.rfind(b"\n") + 1)

    def append(self, row: Mapping[str, Any]) -> None:
        """Write one row and flush it to the operating system (the header first, once)."""
        if self._fh is None:
            new = not self.path.exists() or self.path.stat().st_size == 0
            self._fh = open(self.path, "a", newline="", encoding="utf-8")  # noqa: SIM115
            self._writer = csv.writer(self._fh, lineterminator="\n")
            if new:
                self._writer.writerow(self.columns)
        self._writer.writerow([format_cell(row.get(c)) for c in self.columns])
        self._fh.flush()  # a killed sweep keeps every row reported as done

    def close(self) -> None:
        """Close the file if :meth:`append` opened it (the next append opens it again)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = self._writer = None

    def __enter__(self) -> RunsTable:
        """The table itself, closed on leaving the ``with`` block."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the file, whether or not the block raised."""
        self.close()

    def rewrite_sorted(self) -> None:
        """Rewrite the file sorted by run id, atomically (a reader never sees half a file)."""
        self.close()
        rows = sorted(self.read(), key=lambda r: int(r["run_id"]))
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(self.columns)
            w.writerows([r[c] for c in self.columns] for r in rows)
            fh.flush()
            os.fsync(fh.fileno())
        tmp.replace(self.path)


# --------------------------------------------------------------------------- grouping


@dataclass(frozen=True)
class Group:
    """Runs sharing a value (or a bin of values) of one swept column.

    Attributes:
        label: the value, or the bin as ``[low, high)``.
        rows: the typed rows.
    """

    label: str
    rows: tuple[dict[str, Any], ...]


def _label(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def group_by(rows: Sequence[Mapping[str, Any]], column: Swept, bins: int = 5) -> list[Group]:
    """Groups of ``rows`` by ``column``: one per value, or up to ``bins`` equal-count bins."""
    if not column.continuous:
        values = sorted({r[column.name] for r in rows}, key=lambda v: (isinstance(v, str), v))
        return [Group(_label(v), tuple(r for r in rows if r[column.name] == v)) for v in values]
    x = np.array([r[column.name] for r in rows], dtype=float)
    finite = x[np.isfinite(x)]
    if finite.size == 0:
        return []
    edges = np.unique(np.quantile(finite, np.linspace(0.0, 1.0, bins + 1)))
    if edges.size < 2:  # every draw the same value
        return [Group(f"{edges[0]:.3g}", tuple(rows))]
    # Bin k holds edges[k] <= x < edges[k+1]; the last bin is closed on the right.
    index = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, edges.size - 2)
    out = []
    for k in range(edges.size - 1):
        members = tuple(r for r, i, ok in zip(rows, index, np.isfinite(x), strict=True) if ok and i == k)
        close = "]" if k == edges.size - 2 else ")"
        out.append(Group(f"[{edges[k]:.3g}, {edges[k + 1]:.3g}{close}", members))
    return out


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a success rate (95 % for ``z = 1.96``); ``(nan, nan)`` for n = 0.

    Preferred to the normal approximation because sweeps often sit at 0 or 100 %
    with few runs per value, where that approximation collapses to a point.
    """
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    # At 0 and n successes the bound is exactly 0 or 1; say so rather than round near it.
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high


@dataclass(frozen=True)
class Stats:
    """Outcome of a group of runs. Times [s], distances [m]; NaN where no run qualifies.

    Attributes:
        runs: number of runs; ``successes``: of them successful.
        ci: Wilson 95 % interval of the success rate.
        failures: count per reason (a run may have several).
        sailing: (median, q1, q3) over the runs that arrived.
        formation: (median, q1, q3) formation RMS error over runs without an error.
        closest: smallest inter-vessel distance; ``clearance``: smallest obstacle clearance.
        over_vmax: runs with a planned speed above ``v_max``.
    """

    runs: int
    successes: int
    ci: tuple[float, float]
    failures: dict[str, int]
    sailing: tuple[float, float, float]
    formation: tuple[float, float, float]
    closest: float
    clearance: float
    over_vmax: int

    @property
    def rate(self) -> float:
        """Fraction of the runs that succeeded (NaN for no runs)."""
        return self.successes / self.runs if self.runs else math.nan


def _quartiles(values: Sequence[float]) -> tuple[float, float, float]:
    v = np.asarray([x for x in values if math.isfinite(x)], dtype=float)
    if v.size == 0:
        return math.nan, math.nan, math.nan
    q1, med, q3 = np.quantile(v, [0.25, 0.5, 0.75])
    return float(med), float(q1), float(q3)


def _nanmin(values: Iterable[float]) -> float:
    v = [x for x in values if math.isfinite(x)]
    return min(v) if v else math.nan


def stats(rows: Sequence[Mapping[str, Any]]) -> Stats:
    """:class:`Stats` of ``rows`` (typed rows)."""
    ok = [r for r in rows if not r["error"]]
    failures = {f: sum(f in r["failure"].split("+") for r in rows) for f in FAILURES}
    n_ok = sum(bool(r["success"]) for r in rows)
    return Stats(
        runs=len(rows), successes=n_ok, ci=wilson(n_ok, len(rows)), failures=failures,
        sailing=_quartiles([r["sailing_time_s"] for r in ok if r["completed"]]),
        formation=_quartiles([r["formation_rms_error_m"] for r in ok]),
        closest=_nanmin(r["min_inter_vessel_distance_m"] for r in ok),
        clearance=_nanmin(r["min_obstacle_clearance_m"] for r in ok),
        over_vmax=sum(r["speed_bound_violations"] > 0 for r in ok),
    )


# --------------------------------------------------------------------------- summary.md


def _f(value: float, digits: int) -> str:
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _median_iqr(q: tuple[float, float, float], digits: int) -> str:
    med, q1, q3 = q
    return "n/a" if not math.isfinite(med) else f"{med:.{digits}f} ({q1:.{digits}f}-{q3:.{digits}f})"


def _pct(s: Stats) -> str:
    lo, hi = s.ci
    return "n/a" if not s.runs else f"{100 * s.rate:.0f} % ({100 * lo:.0f}-{100 * hi:.0f})"


HEADER = ("runs", "success (95 % CI)", "timeout", "obstacle", "collision", "error",
          "sailing time (s), median (IQR)", "formation RMS (m), median (IQR)",
          "closest vessels (m), min", "obstacle clearance (m), min", "runs over v_max")


def _cells(s: Stats) -> list[str]:
    return [str(s.runs), _pct(s), *(str(s.failures[f]) for f in FAILURES),
            _median_iqr(s.sailing, 0), _median_iqr(s.formation, 1), _f(s.closest, 2),
            _f(s.clearance, 2), str(s.over_vmax)]


def _table(first: str, lines: list[tuple[str, Stats]]) -> list[str]:
    out = ["| " + " | ".join((first, *HEADER)) + " |", "|" + "---|" * (len(HEADER) + 1)]
    out += ["| " + " | ".join([label, *_cells(s)]) + " |" for label, s in lines]
    return out


def method_groups(spec: SweepSpec, rows: Sequence[Mapping[str, Any]],
                  column: Swept) -> list[tuple[str | None, list[Mapping[str, Any]]]]:
    """Rows split by method when several are swept, else one group with method ``None``.

    NSB and ANSB sail on different time scales, so pooling them would hide
    both. A sweep over the method itself is one group too: ``column`` splits it.
    """
    if column.name == "method" or len(spec.methods) < 2:
        return [(None, list(rows))]
    return [(m, [r for r in rows if r["method"] == m]) for m in spec.methods]


def summary_markdown(spec: SweepSpec, rows: Sequence[Mapping[str, Any]]) -> str:
    """``summary.md``: the whole sweep, then one table per swept column, grouped by value."""
    total = stats(rows)
    state = "complete" if len(rows) == spec.n_runs else f"partial: {len(rows)} of {spec.n_runs} runs"
    grid = ", ".join(f"{n} = [{', '.join(_label(v) for v in vals)}]" for n, vals in spec.grid) or "none"
    perturb = [f"{n} ~ {d.kind}[{d.low:g}, {d.high:g}]" for n, d in spec.distributions]
    if spec.perturbs_starts:
        perturb.append(f"start positions + N(0, {spec.start_position_sigma:g} m) per axis")
    if spec.perturbs_obstacles:
        perturb.append(f"obstacle centres uniform in a {spec.obstacle_shift:g} m disc")
    lines = [
        f"# Sweep {spec.name} ({state})", "",
        f"Base scenario `{Path(spec.base_path).name}` ({spec.base.name}); methods "
        f"{', '.join(m.upper() for m in spec.methods)}; grid: {grid}; perturbations: "
        f"{'; '.join(perturb) or 'none'}; {spec.samples} sample(s) per grid point "
        f"({'paired' if spec.paired else 'independent'} draws), seed {spec.seed}.", "",
        f"Success: every vessel arrived (time limit "
        f"{spec.max_time if spec.max_time is not None else spec.base.simulation.max_time:g} s), "
        f"no vessel entered an obstacle, no two vessels closer than {spec.collision_distance:g} m. "
        "Sailing times are over the runs that arrived; values are pooled over the other "
        "swept parameters; 95 % intervals are Wilson score intervals.", "",
        "## All runs", "",
    ]
    overall = [("all", total)]
    if len(spec.methods) > 1:  # pooled NSB and ANSB times mean little: each on its own first
        overall = [(m.upper(), stats([r for r in rows if r["method"] == m])) for m in spec.methods] + overall
    lines += [*_table("", overall), ""]
    for column in swept(spec):
        for method, subset in method_groups(spec, rows, column):
            title = column.name + ("" if method is None else f", {method.upper()}")
            lines += [f"## {title}: {column.label}", ""]
            groups = [(g.label, stats(g.rows)) for g in group_by(subset, column)]
            lines += [*_table(column.name, groups), ""]
    return "\n".join(lines)
