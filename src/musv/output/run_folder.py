"""The run folder: the one writer behind ``musv run``, ``live``, ``reproduce`` and ``sweep --replay``.

A run folder (``docs/outputs.md``) holds

* the *record*: ``log.npz``, ``log.csv`` and ``metrics.json``;
* the *views* made from it: ``log.parquet`` (on request), the figures as PNG
  and SVG, ``animation.gif`` (and ``.mp4`` with ffmpeg) and ``report.html``.

:func:`write_run_folder` writes them in that order, cheapest and most needed
first: a Ctrl-C while the views are being made (a second one, after the one
that ended the simulation early) still leaves a readable log and its metrics.
Each file of the record is written beside its place and moved in whole, so a
reader, or a ``musv live`` session that rewrites its log every few seconds
(:func:`save_log`), never finds half a file.

What each command writes:

======================  ==========  ====================  ==============  ===========
command                 record      figures               animation       report
======================  ==========  ====================  ==============  ===========
``musv run``            yes         all, PNG and SVG      unless told     yes
``musv live``           yes         with ``--report``     no              ``--report``
``musv reproduce``      yes         (the paper's, beside the run folders)
``musv sweep --replay`` yes         paths, speed, PNG     no              no
======================  ==========  ====================  ==============  ===========

matplotlib is imported only when a figure or the animation is drawn.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from musv.exceptions import MusvWarning

if TYPE_CHECKING:
    from musv.log import SimLog
    from musv.metrics import Metrics
    from musv.output.animation import AnimationFiles
    from musv.output.figures import RunFigure
    from musv.scenario import Scenario

#: The files of the log in a run folder (:meth:`musv.log.SimLog.save`).
LOG_FILES = ("log.npz", "log.csv")
#: The metrics of a run folder (:class:`musv.metrics.Metrics`).
METRICS_NAME = "metrics.json"
#: Every figure of a run folder, in the report's order (:data:`musv.output.figures.RUN_FIGURES`).
ALL_FIGURES = ("paths", "speed-usv1", "speeds", "formation-error", "distances")
#: Formats of each figure (:data:`musv.output.figures.FORMATS`).
FIGURE_FORMATS = ("png", "svg")

#: Where a line of progress goes (``print``), or ``None`` for silence.
Say = Callable[[str], None] | None


@dataclass
class RunFolder:
    """What :func:`write_run_folder` wrote.

    Attributes:
        path: the folder.
        metrics: the run's metrics (as in ``metrics.json``).
        figures: the figures, in the report's order (empty when none were asked for).
        animation: the GIF (and MP4), or ``None``.
        report: ``report.html``, or ``None``.
        parquet: ``log.parquet``, or ``None``.
    """

    path: Path
    metrics: Metrics
    figures: list[RunFigure] = field(default_factory=list)
    animation: AnimationFiles | None = None
    report: Path | None = None
    parquet: Path | None = None


def save_log(log: SimLog, out: str | Path) -> None:
    """Write ``log.npz`` and ``log.csv`` into ``out``, each replaced whole.

    Both are written into a hidden scratch folder inside ``out`` and moved into
    place, so the folder always holds a complete log (the previous one until
    the new one is ready): safe to call again and again while a session runs,
    and to interrupt.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix=".partial-", dir=out))
    try:
        log.save(scratch)
        for name in LOG_FILES:
            os.replace(scratch / name, out / name)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def write_metrics(log: SimLog, out: str | Path, scenario: Scenario | None = None) -> Metrics:
    """Compute the run's metrics and write ``metrics.json`` into ``out`` (replaced whole).

    With the ``scenario``, the file also holds the run's ``"provenance"``
    (:func:`musv.output.provenance.provenance`).
    """
    from musv.metrics import compute_metrics

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    metrics = compute_metrics(log)
    scratch = out / f".{METRICS_NAME}.tmp"
    record = metrics.to_dict()
    if scenario is not None:
        from musv.output.provenance import provenance

        record["provenance"] = provenance(scenario)
    scratch.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    os.replace(scratch, out / METRICS_NAME)
    return metrics


def write_parquet(out: str | Path) -> Path | None:
    """``log.parquet`` beside ``log.csv``, the same table with typed columns.

    pyarrow is optional (not a dependency of musv): without it nothing is
    written, a :class:`~musv.exceptions.MusvWarning` says so, and ``None`` is returned.
    """
    try:
        import pyarrow.csv as pa_csv
        import pyarrow.parquet as pa_parquet
    except ImportError:
        warnings.warn("log.parquet not written: Parquet needs the package pyarrow "
                      "(pip install pyarrow); log.csv has the same columns", MusvWarning, stacklevel=2)
        return None
    out = Path(out)
    path = out / "log.parquet"
    pa_parquet.write_table(pa_csv.read_csv(out / "log.csv"), path)
    return path


def stale_views(
    out: Path,
    *,
    figures: tuple[str, ...] = ALL_FIGURES,
    formats: tuple[str, ...] = FIGURE_FORMATS,
    animation: bool = True,
    report: bool = True,
    parquet: bool = False,
) -> list[Path]:
    """The views in ``out`` that a run folder written with these settings would not replace.

    Only files a run folder can hold are named (:data:`ALL_FIGURES` in
    :data:`FIGURE_FORMATS`, the animation, the report, ``log.parquet``); a
    user's own files in the folder are never among them.
    """
    if not out.is_dir():
        return []
    kept = {f"{stem}.{fmt}" for stem in figures for fmt in formats}
    if animation:
        kept |= {"animation.gif", "animation.mp4"}
    if report:
        kept.add("report.html")
    if parquet:
        kept.add("log.parquet")
    views = {f"{stem}.{fmt}" for stem in ALL_FIGURES for fmt in FIGURE_FORMATS}
    views |= {"animation.gif", "animation.mp4", "report.html", "log.parquet"}
    return [out / name for name in sorted(views - kept) if (out / name).is_file()]


def write_run_folder(
    log: SimLog,
    scenario: Scenario,
    out: str | Path,
    *,
    figures: tuple[str, ...] = ALL_FIGURES,
    formats: tuple[str, ...] = FIGURE_FORMATS,
    animation: bool = True,
    report: bool = True,
    parquet: bool = False,
    command: str | None = None,
    log_saved: bool = False,
    on_record: Callable[[Metrics], None] | None = None,
    say: Say = None,
    verbose: bool = False,
) -> RunFolder:
    """Write a run folder: the record first, then the views asked for.

    Args:
        log: the run (complete, stopped at the time limit, or interrupted).
        scenario: the scenario that was run (with the method actually used).
        out: the folder (created if missing).
        figures: which figures to draw, of :data:`ALL_FIGURES` (``()``: none).
        formats: the file formats of each figure.
        animation: write ``animation.gif`` (and ``.mp4`` with ffmpeg).
        report: write ``report.html`` (it embeds the figures and the animation written here).
        parquet: also write ``log.parquet`` (needs pyarrow; see :func:`write_parquet`).
        command: the command line that makes the same folder, for the report.
        log_saved: the log is already in ``out`` (:func:`save_log`); only the metrics are written.
        on_record: called with the metrics once the record is on disk, before
            the views (``musv run`` prints its summary there).
        say: where the lines naming each view, its size and its time go.
        verbose: one line per figure with its own time (``musv run --verbose``),
            instead of one line for all of them.

    A folder used before keeps no view of the earlier run that this one does
    not write (an ``animation.gif`` left from a run with animation, when this
    one has ``--no-animation``): it would be read as this run's.
    :func:`stale_views` names what is removed; other files are left alone.

    Returns:
        What was written.
    """
    out = Path(out)
    for path in stale_views(out, figures=figures, formats=formats, animation=animation,
                            report=report, parquet=parquet):
        path.unlink()
        (say or (lambda line: None))(f"  removed               {path.name} (of an earlier run; "
                                     "this one does not write it)")
    if not log_saved:
        save_log(log, out)
    folder = RunFolder(path=out, metrics=write_metrics(log, out, scenario))
    if on_record is not None:
        on_record(folder.metrics)
    tell = say or (lambda line: None)
    if parquet:
        folder.parquet = write_parquet(out)
        if folder.parquet is not None:
            tell("  log.parquet           written (the columns of log.csv)")
    if figures:
        from musv.output.figures import write_run_figures

        t0 = time.perf_counter()
        kinds = " and ".join(f.upper() for f in formats)
        if verbose:
            for stem in (s for s in ALL_FIGURES if s in figures):
                t1 = time.perf_counter()
                folder.figures += write_run_figures(log, scenario, out, formats=formats, stems=(stem,))
                tell(f"  figure {stem:<15}{kinds} ({time.perf_counter() - t1:.1f} s)")
        else:
            folder.figures = write_run_figures(log, scenario, out, formats=formats, stems=figures)
        tell(f"  figures               {len(folder.figures)} as {kinds} "
             f"({', '.join(f.stem for f in folder.figures)}; {time.perf_counter() - t0:.1f} s)")
    if animation:
        from musv.output.animation import write_animation

        t0 = time.perf_counter()
        anim = folder.animation = write_animation(log, out)
        if anim.mp4 is None and (out / "animation.mp4").is_file():
            (out / "animation.mp4").unlink()  # an earlier run's (this machine has no ffmpeg)
        made = anim.gif.name + (f" and {anim.mp4.name}" if anim.mp4 else " (no ffmpeg: no MP4)")
        tell(f"  animation             {made}, {anim.frames} frames, "
             f"{anim.gif.stat().st_size / 1e6:.1f} MB ({time.perf_counter() - t0:.1f} s)")
    if report:
        from musv.output.report import write_report

        anim = folder.animation
        folder.report = write_report(log, folder.metrics, scenario, out, folder.figures,
                                     animation=anim.gif if anim else None,
                                     mp4=anim.mp4 if anim else None, command=command)
        tell(f"  report                {folder.report} ({folder.report.stat().st_size / 1e6:.1f} MB)")
    return folder
