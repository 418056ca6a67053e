"""Running a sweep: on Dask, streamed to ``runs.csv``, resumable.

The client (this process) plans the runs (:mod:`musv.studies.sweep.design`), sends
batches of plain :class:`~musv.studies.sweep.design.RunSettings` to the workers with
the spec (scattered once, so the base scenario travels as data and the
workers need no shared file system, only the same musv), and appends each
row as its batch comes back. Only runs without a row in ``runs.csv`` are
submitted, so a rerun resumes an interrupted sweep; ``sweep.json`` records
the sweep's fingerprint so that a folder is never resumed by another sweep.

A run that raises is recorded with its error (it would raise again: the
runs are deterministic); a batch lost by the cluster (a worker died) is not
recorded and is run again by the next invocation.
"""

from __future__ import annotations

import json
import logging
import math
import shutil
import time
import warnings
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from musv import __version__
from musv.exceptions import MusvWarning
from musv.metrics import Metrics, compute_metrics, json_safe
from musv.sim import runs as batch_runs
from musv.sim.runs import RunSummary, batch_problems, group_batches
from musv.simulate import simulate
from musv.studies.sweep.design import RunSettings, parameter_row, plan_run, plan_runs, scenario_for
from musv.studies.sweep.spec import SweepError, SweepSpec
from musv.studies.sweep.table import METRIC_COLUMNS, RunsTable, columns, judge, parse_rows, summary_markdown

Report = Callable[[str], None]

RUNS_FILE = "runs.csv"
MANIFEST_FILE = "sweep.json"
SUMMARY_FILE = "summary.md"
PLOTS_DIR = "plots"
#: Largest number of runs per Dask task (see :func:`auto_batch`): simulated one by
#: one, and stepped together by the compiled batch runner (see :func:`execute_runs`).
MAX_BATCH = 10
MAX_STEPPED_BATCH = 500
#: Seconds to wait for an existing scheduler to answer.
CONNECT_TIMEOUT_S = 10.0


# --------------------------------------------------------------------------- one run (on a worker)


@dataclass(frozen=True)
class RunResult:
    """A finished run.

    Attributes:
        row: every column of the run's row.
        interrupted: the simulation was stopped by a Ctrl-C reaching the
            worker; such a run is never written and is run again later.
    """

    row: dict[str, Any]
    interrupted: bool = False


def execute_run(spec: SweepSpec, settings: RunSettings) -> RunResult:
    """Simulate one run and build its row (parameters, outcome, metrics, wall time)."""
    start = time.perf_counter()
    interrupted = False
    try:
        metrics = compute_metrics(simulate(scenario_for(spec, settings))).to_dict()
        interrupted = bool(metrics["interrupted"])
    except Exception as exc:  # noqa: BLE001 - one failing run must not end a sweep of thousands
        return RunResult(_row(spec, settings, None, time.perf_counter() - start, exc))
    return RunResult(_row(spec, settings, metrics, time.perf_counter() - start), interrupted)


def execute_runs(spec: SweepSpec, batch: Sequence[RunSettings], *, parallel: bool = False
                 ) -> list[RunResult]:
    """The rows of ``batch``'s runs, in its order.

    Runs of one leg are grouped by what a batch must share
    (:func:`musv.sim.runs.group_batches`) and each group runs together
    through :func:`musv.sim.runs.run_batch`: the loop of
    :func:`musv.simulate.simulate`, without its log, so with the same
    trajectories and the metrics of :mod:`musv.metrics` to round-off
    (tests/test_sim_runs.py); runs with waypoints are simulated one by one.
    Each batched run's wall time is its share of the batch's.
    """
    results: list[RunResult | None] = [None] * len(batch)
    scenarios, ready = [], []
    for k, settings in enumerate(batch):
        try:
            scenarios.append(scenario_for(spec, settings))
            ready.append(k)
        except Exception:  # noqa: BLE001 - execute_run records the error
            results[k] = execute_run(spec, settings)
    groups, refused = group_batches(scenarios)
    for q in refused:
        results[ready[q]] = execute_run(spec, batch[ready[q]])
    for group in groups:
        start = time.perf_counter()
        try:
            summary = batch_runs.run_batch([scenarios[q] for q in group], parallel=parallel)
        except Exception:  # noqa: BLE001 - one by one, each run records its own error
            for q in group:
                results[ready[q]] = execute_run(spec, batch[ready[q]])
            continue
        share = (time.perf_counter() - start) / len(group)
        for r, q in enumerate(group):
            if summary.left_out[r]:
                warnings.warn(f"{scenarios[q].name}: vessels had more obstacles or vessels inside "
                              "their safe distances than the guidance keeps at once (16 each); the "
                              "rest were left out", MusvWarning, stacklevel=2)
            results[ready[q]] = RunResult(_row(spec, batch[ready[q]], _metrics(summary, r), share))
    return [r for r in results if r is not None]


def _metrics(summary: RunSummary, r: int) -> dict[str, Any]:
    """Run ``r`` of a compiled batch as the entries of ``Metrics.to_dict()`` the table keeps."""
    return json_safe({
        "completed": bool(summary.arrived[r]), "interrupted": False,
        "sailing_time_s": float(summary.sailing_time_s[r]),
        "max_expected_speed_mps": float(summary.max_expected_speed_mps[r]),
        "formation_rms_error_m": float(summary.formation_rms_error_m[r]),
        "final_formation_error_m": float(summary.final_formation_error_m[r]),
        "min_inter_vessel_distance_m": float(summary.min_inter_vessel_distance_m[r]),
        "min_inter_vessel_time_s": float(summary.min_inter_vessel_time_s[r]),
        "min_obstacle_clearance_m": float(summary.min_obstacle_clearance_m[r]),
        "speed_bound_violations": int(summary.speed_bound_violations[r]),
        "steps": int(summary.steps[r]),
    })


def _row(spec: SweepSpec, settings: RunSettings, metrics: dict[str, Any] | None, wall_time: float,
         error: Exception | None = None) -> dict[str, Any]:
    """A run's row: its parameters, then its outcome and metrics (or its error), then its wall time."""
    row = parameter_row(spec, settings)
    if metrics is None:
        row.update(success=False, failure="error", completed=False, error=f"{type(error).__name__}: {error}")
    else:
        success, failure = judge(metrics, spec.collision_distance)
        row.update({c: metrics[c] for c in METRIC_COLUMNS if c in metrics})
        row.update(success=success, failure=failure, error="")
    row["wall_time_s"] = wall_time
    return row


def run_batch(spec: SweepSpec, batch: Sequence[RunSettings]) -> list[RunResult]:
    """:func:`execute_runs`: the function a Dask task runs."""
    return execute_runs(spec, batch)


def _worker_version() -> str:
    """The version of musv on a worker (fails there when the worker cannot import musv)."""
    import musv

    return musv.__version__


def auto_batch(n_runs: int, threads: int, stepped: bool = False) -> int:
    """Runs per Dask task: about ten tasks per worker thread, at most :data:`MAX_BATCH`.

    At most :data:`MAX_STEPPED_BATCH` for runs the compiled batch runner steps
    together (``stepped``). A task costs a few milliseconds of scheduling and a simulated run 0.1-2 s,
    so one run per task is fine for small sweeps; large sweeps batch to keep
    the scheduler's load down, but not so much that an interrupted batch loses
    much work or progress moves in big jumps. A run stepped in a compiled
    batch takes about a millisecond (kinematic) to a few tens (the Nomoto
    model at 0.1 s), so its tasks hold hundreds.
    """
    cap = MAX_STEPPED_BATCH if stepped else MAX_BATCH
    return max(1, min(cap, n_runs // (10 * max(1, threads))))


def stepped_together(spec: SweepSpec, plans: Sequence[RunSettings]) -> bool:
    """Whether the compiled batch runner steps the sweep's runs together, judged by the first.

    The runs share the base's model and legs; a swept current may still send
    some of them to the simulator. Only the batch size follows from it:
    :func:`execute_runs` sorts every run.
    """
    try:
        return bool(plans) and not batch_problems(scenario_for(spec, plans[0]))
    except Exception:  # noqa: BLE001 - the run records its error when it runs
        return False


# --------------------------------------------------------------------------- progress


class Progress:
    """``[done/total] runs done`` lines, at most one every ``every`` seconds, and the last.

    Args:
        total: runs in the sweep.
        done: runs already in the table.
        session: runs submitted now (for the time estimate).
        report: where lines go.
        every: seconds between lines.
    """

    def __init__(self, total: int, done: int, session: int, report: Report, every: float) -> None:
        """Start the clock; no line written yet (see the class for the arguments)."""
        self.total, self.done, self.session = total, done, session
        self.finished = self.unsuccessful = 0
        self.report, self.every = report, every
        self.start = time.monotonic()
        self.first = math.nan
        self.last = -math.inf

    def update(self, success: bool) -> None:
        """Count one finished run (``success`` or not); write a line if one is due.

        A line is due ``every`` seconds and after the session's last run. Its
        time estimate is measured from the first finished run, so the cluster's
        start-up does not inflate it.
        """
        self.done += 1
        self.finished += 1
        self.unsuccessful += not success
        now = time.monotonic()
        if self.finished == 1:
            self.first = now
        if now - self.last >= self.every or self.finished == self.session:
            self.last = now
            # The rate is measured from the first finished run, so the cluster's
            # start-up and the workers' first imports do not inflate the estimate.
            rate = (self.finished - 1) / (now - self.first) if now > self.first else 0.0
            left = f", about {(self.session - self.finished) / rate:.0f} s left" if rate > 0 else ""
            self.report(f"[{self.done}/{self.total}] runs done, {self.unsuccessful} unsuccessful "
                        f"this session; {now - self.start:.0f} s elapsed{left}")


# --------------------------------------------------------------------------- executors


@contextmanager
def dask_client(scheduler: str | None, workers: int, report: Report) -> Iterator[Any]:
    """A ``distributed.Client``: on an existing scheduler, or on a new ``LocalCluster``.

    The local cluster runs ``workers`` processes of one thread each (the
    engine is NumPy on small arrays: processes, not threads, give the
    parallelism) and is shut down on exit; an existing cluster is left running.
    """
    import importlib.util

    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise SweepError("running on Dask needs dask.distributed: pip install 'musv[sweep]' "
                         "(or run in this process with --workers 0)") from None

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise SweepError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        except ValueError as exc:  # distributed's word for a malformed address
            raise SweepError(f"--scheduler {scheduler}: {exc}; expected e.g. tcp://HOST:8786") from None
        try:
            _check_workers(client, report)
            yield client
        finally:
            client.close()
        return
    dashboard = ":0" if importlib.util.find_spec("bokeh") else None  # a free port, if available
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=dashboard, silence_logs=logging.ERROR)
    try:
        client = Client(cluster)
        try:
            if dashboard:
                report(f"Dask dashboard: {client.dashboard_link}")
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def _check_workers(client: Any, report: Report) -> None:
    """Fail early when the cluster's workers cannot import musv; warn on another version."""
    try:
        versions = client.run(_worker_version)
    except Exception as exc:  # noqa: BLE001 - whatever the worker raised, the message says it
        raise SweepError(f"the Dask workers cannot run musv ({type(exc).__name__}: {exc}); install "
                         f"musv {__version__} on every worker") from None
    threads = sum(client.nthreads().values())
    report(f"connected to {client.scheduler.address}: {len(versions)} worker(s), {threads} thread(s)"
           + ("; runs wait until workers join" if not versions else ""))
    other = sorted({v for v in versions.values() if v != __version__})
    if other:
        warnings.warn(f"Dask workers run musv {', '.join(other)}, this client {__version__}: their "
                      "rows may differ from a local run", MusvWarning, stacklevel=2)


def _run_in_process(spec: SweepSpec, plans: Sequence[RunSettings], record: Callable[[RunResult], None],
                    stepped: bool) -> list[str]:
    # Simulated runs one at a time (a Ctrl-C stops at the run it reached);
    # runs stepped together in batches on every core, recorded batch by batch.
    size = auto_batch(len(plans), 1, stepped=True) if stepped else 1
    for first in range(0, len(plans), size):
        for result in execute_runs(spec, plans[first:first + size], parallel=True):
            if result.interrupted:  # simulate() swallowed the Ctrl-C: pass it on
                raise KeyboardInterrupt
            record(result)
    return []


def _run_on_dask(spec: SweepSpec, plans: Sequence[RunSettings], record: Callable[[RunResult], None],
                 client: Any, batch: int | None, report: Report, stepped: bool) -> list[str]:
    """Submit ``plans`` in batches, a bounded number in flight; return the errors of lost batches."""
    from distributed import as_completed

    if not client.nthreads():
        client.wait_for_workers(1)  # an existing cluster may still be scaling up
    threads = max(1, sum(client.nthreads().values()))
    size = batch or auto_batch(len(plans), threads, stepped)
    queue = deque(plans[i:i + size] for i in range(0, len(plans), size))
    remote_spec = client.scatter(spec, broadcast=True, hash=False)
    in_flight: dict[Any, Sequence[RunSettings]] = {}
    done = as_completed()
    errors: list[str] = []
    window = {"size": 0, "checked": -math.inf}

    def window_size() -> int:
        # A bounded window keeps the scheduler's memory flat for sweeps of any
        # size and lets Ctrl-C cancel little; four tasks per worker thread keep
        # the workers busy. Rechecked every second: workers may join or leave.
        now = time.monotonic()
        if now - window["checked"] >= 1.0:
            window["size"] = max(8, 4 * sum(client.nthreads().values()))
            window["checked"] = now
        return int(window["size"])

    def top_up() -> None:
        while queue and len(in_flight) < window_size():
            chunk = queue.popleft()
            future = client.submit(run_batch, remote_spec, chunk, pure=False)
            in_flight[future] = chunk
            done.add(future)

    report(f"{len(plans)} runs in tasks of {size} on {threads} worker thread(s)")
    top_up()
    try:
        for future in done:
            chunk = in_flight.pop(future)
            try:
                results = future.result()
            except Exception as exc:  # noqa: BLE001 - a lost batch is retried by the next invocation
                errors.append(f"runs {chunk[0].run_id}-{chunk[-1].run_id}: {type(exc).__name__}: {exc}")
            else:
                for result in results:
                    if not result.interrupted:
                        record(result)
            top_up()
    finally:
        if in_flight:
            client.cancel(list(in_flight))
    return errors


# --------------------------------------------------------------------------- the sweep


@dataclass(frozen=True)
class SweepOutcome:
    """What a sweep invocation did.

    Attributes:
        out: the output folder.
        total: runs in the sweep; ``done``: rows in the table now.
        ran: runs finished in this invocation; ``successes``: successful rows in the table.
        lost: runs whose batch the cluster lost (rerun to retry), with ``errors``.
        elapsed_s: wall-clock time of the invocation [s].
    """

    out: Path
    total: int
    done: int
    ran: int
    successes: int
    lost: int
    errors: tuple[str, ...]
    elapsed_s: float

    @property
    def complete(self) -> bool:
        """Whether every run of the sweep is in the table."""
        return self.done == self.total


def prepare(spec: SweepSpec, out: Path, restart: bool = False) -> RunsTable:
    """The folder's table, after checking that it belongs to ``spec`` (or clearing it on restart)."""
    out.mkdir(parents=True, exist_ok=True)
    table = RunsTable(out / RUNS_FILE, columns(spec))
    manifest_path = out / MANIFEST_FILE
    if restart:
        for name in (RUNS_FILE, RUNS_FILE + ".tmp", MANIFEST_FILE, SUMMARY_FILE):
            (out / name).unlink(missing_ok=True)
        shutil.rmtree(out / PLOTS_DIR, ignore_errors=True)
    if table.path.exists():
        if not manifest_path.exists():
            raise SweepError(f"{table.path} exists without {MANIFEST_FILE}, so the sweep that wrote "
                             "it is unknown; use --restart to start over or --out for another folder")
        manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
        if manifest.get("fingerprint") != spec.fingerprint():
            raise SweepError(f"{table.path} was written by another sweep (the base scenario, grid, "
                             "perturbations, seed, samples or success criteria differ); use "
                             "--restart to start over or --out for another folder")
        if manifest.get("musv_version") != __version__:
            warnings.warn(f"{table.path}: written by musv {manifest.get('musv_version')}, resumed by "
                          f"{__version__}", MusvWarning, stacklevel=2)
        return table
    manifest = {"name": spec.name, "fingerprint": spec.fingerprint(), "runs": spec.n_runs,
                "sweep_file": spec.source, "base": spec.base_path, "seed": spec.seed,
                "musv_version": __version__, "columns": columns(spec)}
    tmp = manifest_path.with_name(MANIFEST_FILE + ".tmp")
    tmp.write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    tmp.replace(manifest_path)
    return table


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    scheduler: str | None = None,
    workers: int = 2,
    restart: bool = False,
    limit: int | None = None,
    batch: int | None = None,
    report: Report = print,
    progress_every: float = 2.0,
    plots: bool = True,
) -> SweepOutcome:
    """Run the runs of ``spec`` that ``out/runs.csv`` does not hold yet; write the summary and plots.

    Args:
        spec: the sweep.
        out: output folder (``runs.csv``, ``sweep.json``, ``summary.md``, ``plots/``).
        scheduler: address of an existing Dask scheduler (``tcp://HOST:PORT``);
            ``None`` starts a ``LocalCluster``.
        workers: local worker processes; 0 runs in this process without Dask.
        restart: discard the folder's earlier results first.
        limit: run at most this many of the missing runs (lowest ids first).
        batch: runs per Dask task (default :func:`auto_batch`).
        report: where progress lines go.
        progress_every: seconds between progress lines.
        plots: write the figures.

    Raises:
        SweepError: the folder belongs to another sweep, or the cluster cannot be used.
        KeyboardInterrupt: after closing the table and the cluster; rows written are kept.
    """
    started = time.monotonic()
    out = Path(out)
    table = prepare(spec, out, restart)
    finished = table.finished_ids()
    missing = [i for i in range(spec.n_runs) if i not in finished]
    todo = missing if limit is None else missing[:max(0, limit)]
    where = ("this process" if scheduler is None and workers == 0 else
             f"the Dask cluster at {scheduler}" if scheduler else f"a Dask LocalCluster of {workers} "
             "worker process(es)")
    plans = plan_runs(spec, todo)  # before any cluster starts: a bad draw fails fast
    stepped = stepped_together(spec, plans)
    how = " (stepped together in compiled batches)" if stepped else ""
    report(f"sweep {spec.name}: {spec.n_runs} runs ({spec.n_points} grid point(s) x {spec.samples} "
           f"sample(s)); {len(finished)} already in {table.path}; running {len(todo)} on {where}{how}")
    errors: list[str] = []
    ran = 0
    if todo:
        progress = Progress(spec.n_runs, len(finished), len(todo), report, progress_every)

        def record(result: RunResult) -> None:
            nonlocal ran
            table.append(result.row)
            ran += 1
            progress.update(bool(result.row["success"]))

        with table:
            if scheduler is None and workers == 0:
                errors = _run_in_process(spec, plans, record, stepped)
            else:
                with dask_client(scheduler, workers, report) as client:
                    errors = _run_on_dask(spec, plans, record, client, batch, report, stepped)
    rows = []
    if table.path.exists():
        table.rewrite_sorted()
        rows = parse_rows(table.read())
    if rows:
        write_reports(spec, out, rows, plots=plots)
    for line in errors[:5]:
        report(f"lost: {line}")
    # Runs submitted but not written: in a lost batch, or stopped by a Ctrl-C on a worker.
    lost = len(todo) - ran
    return SweepOutcome(out=out, total=spec.n_runs, done=len(rows), ran=ran,
                        successes=sum(bool(r["success"]) for r in rows), lost=lost,
                        errors=tuple(errors), elapsed_s=time.monotonic() - started)


def write_reports(spec: SweepSpec, out: Path, rows: Sequence[dict[str, Any]], *,
                  plots: bool = True) -> list[Path]:
    """Write ``summary.md`` and (with ``plots``) the figures; return the files written."""
    written = [out / SUMMARY_FILE]
    tmp = out / (SUMMARY_FILE + ".tmp")
    tmp.write_text(summary_markdown(spec, rows), encoding="utf-8")
    tmp.replace(written[0])
    if plots:
        from musv.studies.sweep.plots import write_plots

        written += write_plots(spec, rows, out / PLOTS_DIR)
    return written


def report_only(spec: SweepSpec, out: str | Path, *, plots: bool = True) -> list[Path]:
    """Rewrite ``summary.md`` and the figures from ``out/runs.csv`` without running anything."""
    out = Path(out)
    table = RunsTable(out / RUNS_FILE, columns(spec))
    if not table.path.exists():
        raise SweepError(f"{table.path}: no such file; run the sweep first")
    prepare(spec, out)  # checks the folder belongs to this sweep
    rows = parse_rows(table.read())
    if not rows:
        raise SweepError(f"{table.path}: no finished runs yet")
    return write_reports(spec, out, rows, plots=plots)


def replay(spec: SweepSpec, run_id: int, out: str | Path) -> Metrics:
    """Rerun one run of the sweep in this process and write its run folder as ``musv run`` does.

    Writes ``log.csv``, ``log.npz``, ``metrics.json``, ``paths.png`` and
    ``speed-usv1.png`` to ``out`` (:func:`musv.output.run_folder.write_run_folder`),
    to look at a run the table flags.
    """
    from musv.output.run_folder import write_run_folder

    if not 0 <= run_id < spec.n_runs:
        raise SweepError(f"run {run_id}: the sweep has runs 0 to {spec.n_runs - 1}")
    scenario = scenario_for(spec, plan_run(spec, run_id))
    log = simulate(scenario)
    folder = write_run_folder(log, scenario, out, figures=("paths", "speed-usv1"), formats=("png",),
                              animation=False, report=False)
    return folder.metrics


def describe(spec: SweepSpec, first: int = 3) -> str:
    """What the sweep will run, for ``--dry-run``: counts, axes, columns and the first runs."""
    lines = [f"sweep {spec.name}: {spec.n_runs} runs = {spec.n_points} grid point(s) x "
             f"{spec.samples} sample(s); base {spec.base_path} ({spec.base.name}); seed {spec.seed}, "
             f"{'paired' if spec.paired else 'independent'} draws"]
    lines += [f"  grid {name}: {', '.join(str(v) for v in values)}" for name, values in spec.grid]
    if spec.fixed_method:
        lines.append(f"  method: {spec.fixed_method}")
    lines += [f"  perturb {n}: {d.kind} [{d.low:g}, {d.high:g}]" for n, d in spec.distributions]
    if spec.perturbs_starts:
        lines.append(f"  perturb start positions: N(0, {spec.start_position_sigma:g} m) per axis")
    if spec.perturbs_obstacles:
        lines.append(f"  perturb obstacle centres: uniform in a {spec.obstacle_shift:g} m disc")
    lines.append(f"  columns: {', '.join(columns(spec))}")
    for settings in plan_runs(spec, range(min(first, spec.n_runs))):
        values = ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}"
                           for k, v in settings.values)
        lines.append(f"  run {settings.run_id}: {values}")
    return "\n".join(lines)
