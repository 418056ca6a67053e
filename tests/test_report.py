"""The run folder of `musv run`: figures, animation, Parquet on request, and report.html."""

from __future__ import annotations

import base64
import csv
import json
import sys
from dataclasses import replace
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from helpers import make_scenario
from hypothesis import given
from hypothesis import strategies as st
from PIL import Image

from musv.cli import main
from musv.cli.run import Progress
from musv.metrics import compute_metrics
from musv.output import animation as animation_module
from musv.output.animation import MAX_FRAMES, frame_indices, write_animation
from musv.output.figures import plot_speeds, snapshot_every, write_run_figures
from musv.output.plots import NAMED_UP_TO, vessel_label
from musv.output.report import render_report, unit_of, write_report
from musv.scenario import parse_scenario
from musv.simulate import simulate

#: A name with markup and quotes: the report must show it as text, never as HTML.
TOY_NAME = 'toy <b>&amp;</b> "run"'

#: Three vessels past one obstacle, short enough for a test (about 100 steps).
TOY_TOML = f"""
[scenario]
name = '{TOY_NAME}'
description = "Three vessels <past> one obstacle & on to the target."

[simulation]
model = "kinematic"
dt_s = 1.0
max_time_s = 400.0

[mission]
target_m = [100.0, 10.0]

[formation]
shape = "polygon"
size_m = 6.0

[guidance]
method = "ansb"

[guidance.collision_avoidance]
vessel_safe_distance_m = 3.0

[fleet]
v_max_mps = 1.5

[[vessel]]
name = "USV1"
position_m = [0.0, -6.0]

[[vessel]]
name = "USV2"
position_m = [2.0, 0.0]

[[vessel]]
name = "USV3"
position_m = [0.0, 6.0]

[[obstacles]]
centre_m = [60.0, 8.0]
radius_m = 6.0
influence_radius_m = 2.0
"""

FIGURES = ("paths", "speed-usv1", "speeds", "formation-error", "distances")


def write_toy_scenario(folder: Path) -> Path:
    """The toy scenario as a file in ``folder``."""
    path = folder / "toy.toml"
    path.write_text(TOY_TOML, encoding="utf-8")
    return path


class _Images(HTMLParser):
    """Collects what a page would load: img sources, and any script, link or external URL."""

    def __init__(self) -> None:
        super().__init__()
        self.srcs: list[str] = []
        self.tags: set[str] = set()
        self.urls: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.add(tag)
        for key, value in attrs:
            if tag == "img" and key == "src":
                self.srcs.append(value or "")
            elif key in ("src", "href", "data", "poster") and value:
                self.urls.append(value)


def parse(path: Path) -> _Images:
    p = _Images()
    p.feed(path.read_text(encoding="utf-8"))
    return p


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    """A full `musv run` of the toy scenario: (run folder, exit status)."""
    folder = tmp_path_factory.mktemp("toy")
    out = folder / "run"
    status = main(["run", str(write_toy_scenario(folder)), "--out", str(out)])
    return out, status


def test_run_folder_has_every_output(toy_run):
    out, status = toy_run
    assert status == 0
    for name in ("metrics.json", "log.csv", "log.npz", "animation.gif", "report.html"):
        assert (out / name).stat().st_size > 0, name
    for stem in FIGURES:
        assert (out / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        svg = (out / f"{stem}.svg").read_text(encoding="utf-8")
        assert "<svg" in svg and svg.rstrip().endswith("</svg>")
    assert not (out / "log.parquet").exists()  # only with --parquet
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] and not metrics["interrupted"]


def test_report_is_one_self_contained_file(toy_run):
    out, _ = toy_run
    page = parse(out / "report.html")
    assert "script" not in page.tags and "link" not in page.tags  # no JavaScript, inline CSS only
    assert page.urls == []  # nothing fetched, nothing linked
    assert len(page.srcs) == len(FIGURES) + 1  # the figures and the animation
    assert all(s.startswith(("data:image/png;base64,", "data:image/gif;base64,")) for s in page.srcs)
    # The embedded bytes are the files of the run folder.
    embedded = {base64.b64decode(s.split(",", 1)[1]) for s in page.srcs}
    assert (out / "paths.png").read_bytes() in embedded
    assert (out / "animation.gif").read_bytes() in embedded


def test_report_escapes_text_and_shows_the_run(toy_run):
    out, _ = toy_run
    text = (out / "report.html").read_text(encoding="utf-8")
    assert "<b>" not in text and "<past>" not in text  # the name and description are text
    assert "toy &lt;b&gt;&amp;amp;&lt;/b&gt; &quot;run&quot;" in text
    for needed in ("Scenario", "Vessels", "Obstacles", "Guidance parameters", "Metrics",
                   "Figures", "Animation", "Reproduce", "musv run", "--method ansb",
                   "USV1", "USV3", "kinematic", "regulation_radius_m", "vessel_safe_distance_m",
                   "Arrived"):
        assert needed in text, needed
    # Units in the headers of the metrics and vessel tables.
    for header in ("Metric [unit]", "Sailing time (last vessel at its goal) [s]",
                   "Largest planned speed, any vessel [m/s]", "Closest approach of two vessels [m]",
                   "v_max [m/s]", "start x [m]", "arrival time [s]", "path length [m]"):
        assert header in text, header


def test_metric_units_come_from_the_field_names():
    assert unit_of("sailing_time_s") == "s"
    assert unit_of("max_expected_speed_mps") == "m/s"
    assert unit_of("formation_itae_m_s2") == "m·s²"
    assert unit_of("formation_iae_m_s") == "m·s"
    assert unit_of("peak_heading_rate_dps") == "deg/s"
    assert unit_of("steps") == ""


def test_no_animation_and_parquet_without_pyarrow(tmp_path, monkeypatch, capsys):
    # A None entry in sys.modules makes `import pyarrow` raise ImportError.
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    out = tmp_path / "run"
    assert main(["run", str(write_toy_scenario(tmp_path)), "--out", str(out), "--parquet",
                 "--no-animation"]) == 0
    captured = capsys.readouterr()
    assert "pyarrow" in captured.err and "pip install pyarrow" in captured.err
    assert (out / "log.csv").stat().st_size > 0 and not (out / "log.parquet").exists()
    assert not (out / "animation.gif").exists()
    text = (out / "report.html").read_text(encoding="utf-8")
    assert "No animation" in text and "--no-animation" in text
    assert "report" in captured.out


def test_parquet_has_the_csv_columns(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet", reason="pyarrow is optional")
    out = tmp_path / "run"
    assert main(["run", str(write_toy_scenario(tmp_path)), "--out", str(out), "--parquet",
                 "--no-animation"]) == 0
    table = pq.read_table(out / "log.parquet")
    with open(out / "log.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    assert table.column_names == rows[0]
    assert table.num_rows == len(rows) - 1


def test_interrupted_run_report_says_so(tmp_path, monkeypatch):
    real = simulate
    reached = []

    def interrupt_after_the_first_chunk(scenario, *, progress=None):
        def progress_then_stop(t, t_max):
            reached.append(t)
            raise KeyboardInterrupt  # what Ctrl-C raises in the loop
        return real(scenario, progress=progress_then_stop)

    monkeypatch.setattr("musv.simulate.simulate", interrupt_after_the_first_chunk)
    out = tmp_path / "partial"
    assert main(["run", str(write_toy_scenario(tmp_path)), "--out", str(out)]) == 130
    text = (out / "report.html").read_text(encoding="utf-8")
    assert "Interrupted" in text and "only the part of the run that was sailed" in text
    assert (out / "animation.gif").exists() and (out / "paths.png").exists()
    # the toy steps at 1 s: the steps of the first chunk, every one of them kept
    assert json.loads((out / "metrics.json").read_text())["steps"] == round(reached[0]) > 0


@given(st.integers(1, 5000), st.integers(1, 300))
def test_frames_are_evenly_spread_with_first_and_last(n_steps, max_frames):
    k = frame_indices(n_steps, max_frames)
    assert k[-1] == n_steps - 1  # the final state is always shown
    assert k[0] == 0 or len(k) == 1
    assert len(k) == min(n_steps, max_frames)  # distinct samples, as many as allowed
    assert np.all(np.diff(k) > 0)


def test_gif_is_subsampled_small_and_mp4_needs_ffmpeg(tmp_path, monkeypatch):
    s = make_scenario([[0.0, -5.0], [0.0, 5.0]], target=(400, 0), obstacles=[((200, 3), 10, 2)])
    log = simulate(s)
    assert log.n_steps > MAX_FRAMES
    monkeypatch.setattr(animation_module.shutil, "which", lambda name: None)  # no ffmpeg here
    files = write_animation(log, tmp_path)
    assert files.mp4 is None and not (tmp_path / "animation.mp4").exists()
    with Image.open(files.gif) as gif:
        assert gif.n_frames == files.frames == MAX_FRAMES
    assert files.gif.stat().st_size < 3e6


def test_mp4_when_ffmpeg_is_present(tmp_path):
    if not animation_module.ffmpeg_available():
        pytest.skip("ffmpeg is not on PATH")
    s = make_scenario([[0.0, -5.0], [0.0, 5.0]], target=(60, 0))
    files = write_animation(simulate(s), tmp_path, max_frames=20)
    assert files.mp4 is not None and files.mp4.stat().st_size > 0


def test_a_failing_ffmpeg_costs_the_mp4_only(tmp_path, monkeypatch):
    import subprocess

    from matplotlib.animation import FFMpegWriter

    from musv.exceptions import MusvWarning

    class BrokenFFMpeg(FFMpegWriter):
        def setup(self, *args, **kwargs):
            raise subprocess.CalledProcessError(1, "ffmpeg")  # e.g. no H.264 encoder

    monkeypatch.setattr(animation_module, "ffmpeg_available", lambda: True)
    monkeypatch.setattr(animation_module, "FFMpegWriter", BrokenFFMpeg)
    s = make_scenario([[0.0, -5.0], [0.0, 5.0]], target=(60, 0))
    with pytest.warns(MusvWarning, match="animation.mp4 not written"):
        files = write_animation(simulate(s), tmp_path, max_frames=10)
    assert files.mp4 is None and not (tmp_path / "animation.mp4").exists()
    assert files.gif.stat().st_size > 0


def test_outputs_of_degenerate_runs(tmp_path):
    # One vessel, no obstacle, a single logged sample: nothing to plot against
    # time, no separation, no clearance; every output must still be written.
    # The vessel starts within the arrival tolerance of its goal: the run ends at once.
    log = simulate(s := make_scenario([[0.0, 0.0]], target=(1, 0)))
    assert log.n_steps == 1 and log.completed
    figures = write_run_figures(log, s, tmp_path)
    files = write_animation(log, tmp_path)
    assert files.frames == 1
    path = write_report(log, compute_metrics(log), s, tmp_path, figures, animation=files.gif)
    assert len(parse(path).srcs) == len(FIGURES) + 1


def test_formation_snapshots():
    s = make_scenario([[0.0, -5.0], [0.0, 5.0]], target=(200, 0))
    log = simulate(s)
    assert snapshot_every(log, s) == 20  # the paper's ANSB figures
    short = replace(s, reference={"snapshot_every_s": 10.0})
    assert snapshot_every(log, short) == 10
    # 7000 samples of 0.1 s: the paper's 20 iterations would draw 350 outlines.
    fine = replace(log, dt=0.1, time=np.arange(7000) * 0.1)
    assert snapshot_every(fine) == 7000 // 25


def test_report_of_a_nomoto_run_names_the_model(tmp_path, paper_dir):
    # Scenario parsed in code (no file): the report says so and still reproduces.
    import tomllib

    data = tomllib.loads((paper_dir / "nominal" / "ansb-2m.toml").read_text())
    data["simulation"]["max_time_s"] = 5.0
    s = parse_scenario(data)
    log = simulate(s)
    figures = write_run_figures(log, s, tmp_path)
    text = render_report(log, compute_metrics(log), s, figures)
    assert "nomoto" in text and "Heading PID" in text and "K [1/s]" in text
    assert "Time limit" in text and "(built in code)" in text


def test_progress_bar_on_a_terminal_only(capsys):
    bar = Progress("run")
    assert not bar.tty  # pytest's captured stderr is not a terminal
    bar(50.0, 100.0)
    bar.close()
    assert capsys.readouterr().err == ""
    bar.tty, bar.last = True, -1.0
    bar(50.0, 100.0)
    err = capsys.readouterr().err
    assert err.startswith("\r") and "50%" in err and "t = 50/100 s" in err and "elapsed" in err
    assert "[" + "#" * 14 + "." * 14 + "]" in err
    bar.close()
    assert capsys.readouterr().err.strip() == ""


#: Every kind of thing a scenario may hold that the outputs must draw or describe:
#: mission legs with their own formation, a current, a polygon and a moving circle.
FEATURES_TOML = """
[simulation]
max_time_s = 60
[mission]
target_m = [160.0, 0.0]
[[mission.leg]]
waypoint_m = [60.0, 0.0]
[mission.leg.formation]
shape = "line_abreast"
spacing_m = 8.0
[environment]
current_mps = [0.0, 0.1]
[[vessel]]
position_m = [0.0, -8.0]
[[vessel]]
position_m = [0.0, 0.0]
[[vessel]]
position_m = [0.0, 8.0]
[[obstacles]]
shape = "polygon"
vertices_m = [[90.0, 20.0], [110.0, 20.0], [100.0, 35.0]]
influence_radius_m = 2.0
[[obstacles]]
radius_m = 3.0
track = [[0.0, 40.0, -40.0], [60.0, 40.0, 40.0]]
"""


def test_outputs_of_legs_currents_and_moving_obstacles(tmp_path):
    import tomllib

    s = parse_scenario(tomllib.loads(FEATURES_TOML), source="features.toml")
    log = simulate(s)
    figures = write_run_figures(log, s, tmp_path)
    files = write_animation(log, tmp_path, max_frames=30)
    assert files.frames == 30
    text = render_report(log, compute_metrics(log), s, figures, animation=files.gif)
    for needed in ("Mission legs", "line_abreast", "Current", "(0, 0.1) m/s", "polygon",
                   "track of 2 waypoints", "Time limit"):
        assert needed in text, needed


def test_a_large_fleet_shares_one_legend_entry():
    # Each vessel named up to NAMED_UP_TO; beyond, a legend naming every one
    # would fill the figure, so the vessels' lines share the first one's entry.
    small = simulate(make_scenario([[0.0, 0.0], [0.0, 12.0]], target=(60, 0)))
    assert [vessel_label(small, i, "planned") for i in range(2)] == ["USV1 planned", "USV2 planned"]
    grid = [[12.0 * (i % 5), 12.0 * (i // 5)] for i in range(NAMED_UP_TO + 3)]
    s = make_scenario(grid, target=(300, 20))
    large = simulate(replace(s, simulation=replace(s.simulation, max_time=5.0)))
    labels = [vessel_label(large, i) for i in range(large.positions.shape[1])]
    assert labels[0] == f"USV1-USV{NAMED_UP_TO + 3}" and set(labels[1:]) == {None}
    legend = plot_speeds(large).axes[0].get_legend()
    assert [t.get_text() for t in legend.get_texts()] == [f"USV1-USV{NAMED_UP_TO + 3} planned",
                                                        "maximum speed"]


def test_the_run_folder_writer_names_every_figure_as_the_figures_module_does():
    from musv.output import figures, run_folder

    assert run_folder.ALL_FIGURES == figures.RUN_FIGURES
    assert run_folder.FIGURE_FORMATS == figures.FORMATS
