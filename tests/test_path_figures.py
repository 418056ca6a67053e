"""The path figure: its legend names everything drawn, it covers no track or start, and the
chart is not mostly blank."""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest

from musv.output.plots import chart_box, on_page, plot_paths
from musv.scenario import parse_scenario
from musv.simulate import simulate

matplotlib.use("Agg")


def _fleet(obstacles, target=(400.0, 30.0)):
    return parse_scenario({
        "simulation": {"max_time_s": 800.0},
        "mission": {"target_m": list(target)},
        "formation": {"shape": "polygon", "size_m": 8.0},
        "obstacles": obstacles,
        "vessel": [{"name": f"USV{k + 1}", "position_m": [0.0, 8.0 * (k - 1)]} for k in range(3)],
    }, source="figure-test")


@pytest.fixture(scope="module")
def fixed_log():
    """A long narrow run, 400 m north, past a fixed buoy with a margin."""
    return simulate(_fleet([{"centre_m": [200.0, 14.0], "radius_m": 5.0, "influence_radius_m": 8.0}]))


@pytest.fixture(scope="module")
def crossing_log():
    """A vessel crossing the fleet's course from starboard (east) to port."""
    return simulate(_fleet([{"centre_m": [60.0, 60.0], "radius_m": 3.0, "influence_radius_m": 10.0,
                             "velocity_mps": [0.0, -1.0]}], target=(120.0, 0.0)))


def _labels(fig):
    return [t.get_text() for t in fig.axes[0].get_legend().get_texts()]


@pytest.mark.parametrize("view", ["chart", "paper"])
def test_the_legend_names_the_starts_the_obstacle_its_margin_and_the_snapshots(fixed_log, view):
    labels = _labels(plot_paths(fixed_log, formation_every=20, view=view))
    assert {"USV1", "USV2", "USV3", "start", "obstacle", "its influence margin", "target"} <= set(labels)
    assert f"formation, every {20 * fixed_log.dt:g} s" in labels
    assert len(labels) == len(set(labels))  # each named once


def test_a_moving_obstacle_is_drawn_where_it_came_closest_with_its_track_named(crossing_log):
    log = crossing_log
    # Independently of the log's distances: the fleet's nearest approach to the circle's edge.
    gaps = np.linalg.norm(log.positions - log.obstacle_centres[:, None, 0, :], axis=-1).min(axis=1) - 3.0
    k = int(np.argmin(gaps))
    fig = plot_paths(log, formation_every=20)
    labels = _labels(fig)
    assert "moving obstacle's track" in labels and "its influence margin" in labels
    assert f"moving obstacle at t = {log.time[k]:.0f} s (closest)" in labels
    ax = fig.axes[0]
    body = next(p for p in ax.patches if p.get_label().startswith("moving obstacle at"))
    assert body.center == pytest.approx(tuple(on_page(log.obstacle_centres[k, 0])))
    # The formation is drawn at that sample too, so that the chart shows the encounter.
    outline = on_page(log.positions[k], "chart")
    snapshots = [line for line in ax.get_lines()
                 if line.get_linestyle() == ":" and line.get_color() == "black"]
    assert any(np.allclose(np.sort(line.get_xdata()[:-1]), np.sort(outline[:, 0])) for line in snapshots)


def test_the_legend_lies_beside_the_chart(fixed_log):
    fig = plot_paths(fixed_log, formation_every=20)
    fig.draw_without_rendering()
    ax = fig.axes[0]
    chart, legend = ax.get_window_extent(), ax.get_legend().get_window_extent()
    assert legend.x0 >= chart.x1  # so it hides no start and no track
    assert legend.y0 >= 0 and legend.x1 <= fig.bbox.x1 + 1  # and it is on the page


@pytest.mark.parametrize("view", ["chart", "paper"])
def test_the_tracks_fill_the_chart(fixed_log, view):
    fig = plot_paths(fixed_log, formation_every=20, view=view)
    ax = fig.axes[0]
    p = on_page(fixed_log.positions.reshape(-1, 2), view)
    target = on_page(fixed_log.target, view)
    drawn = np.vstack([p, target])
    span = drawn.max(axis=0) - drawn.min(axis=0)
    limits = np.array([np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim())])
    # The long side: the tracks take at least 85 % of it; the narrow side at least
    # 60 %, unless the chart's box had to be widened to its 1.8 in minimum.
    long = int(np.argmax(span))
    assert span[long] / limits[long] >= 0.85
    box_w, box_h = chart_box(*limits)
    assert limits[0] / limits[1] == pytest.approx(box_w / box_h, rel=1e-6)  # the box is all chart
    if min(box_w, box_h) > 1.8:
        assert span[1 - long] / limits[1 - long] >= 0.6
    # And the axes get at least the box planned for them (90 %), at equal scale: the
    # figure is not drawn larger than its chart, which would leave white bands.
    fig.draw_without_rendering()
    taken = ax.get_position()
    width, height = fig.get_size_inches()
    assert ax.get_aspect() == 1.0
    assert taken.width * width >= 0.9 * box_w and taken.height * height >= 0.9 * box_h


def test_a_long_title_is_wrapped_to_the_figure(crossing_log):
    fig = plot_paths(crossing_log, formation_every=20, title="x" * 40 + " " + "y" * 40 + " " + "z" * 40)
    fig.draw_without_rendering()
    title = fig._suptitle
    assert title is not None and title.get_text().count("\n") >= 1
    box = title.get_window_extent()
    assert box.x0 >= -1 and box.x1 <= fig.bbox.x1 + 1


def test_current_regions_are_shaded_with_an_arrow_of_their_set_and_a_uniform_current_named(
        tmp_path, monkeypatch):
    from matplotlib.patches import Polygon
    from matplotlib.text import Annotation

    region = [[40.0, -100.0], [80.0, -100.0], [80.0, 100.0], [40.0, 100.0]]
    s = parse_scenario({
        "simulation": {"max_time_s": 400.0},
        "mission": {"target_m": [120.0, 0.0]},
        "environment": {"current_mps": [0.1, 0.1],
                        "current_region": [{"vertices_m": region, "current_mps": [0.0, -0.3]}]},
        "vessel": [{"name": "A", "position_m": [0.0, -5.0]}, {"name": "B", "position_m": [0.0, 5.0]}],
    }, source="currents")
    log = simulate(s)
    for view in ("chart", "paper"):
        fig = plot_paths(log, formation_every=20, view=view, currents=s.environment)
        ax = fig.axes[0]
        labels = _labels(fig)
        assert "current region" in labels
        # (0.1, 0.1) m/s: 0.14 m/s toward 045 deg, from x (north) toward y (east).
        assert "current 0.14 m/s toward 045 deg elsewhere" in labels
        shaded = next(p for p in ax.patches if isinstance(p, Polygon) and p.get_label() == "current region")
        assert np.allclose(shaded.get_xy()[:-1], on_page(np.array(region), view))
        arrow = next(a for a in ax.texts if isinstance(a, Annotation) and a.arrow_patch is not None)
        direction = np.subtract(arrow.xy, arrow.xyann)
        expected = on_page(np.array([0.0, -0.3]), view)
        assert np.allclose(direction / np.linalg.norm(direction), expected / np.linalg.norm(expected))
    # musv run's figure draws them (the scenario's environment passed on).
    from musv.output import figures

    drawn = []
    real = figures.plot_paths

    def spy(*args, **kwargs):
        drawn.append(kwargs.get("currents"))
        return real(*args, **kwargs)

    monkeypatch.setattr(figures, "plot_paths", spy)
    figures.write_run_figures(log, s, tmp_path, formats=("png",), stems=("paths",))
    assert drawn == [s.environment]


def test_a_small_obstacle_on_a_long_chart_gets_an_inset(fixed_log):
    from musv.output.plots import INSET_BELOW

    s = parse_scenario({
        "simulation": {"max_time_s": 2500.0},
        "mission": {"target_m": [2000.0, 800.0]},
        "formation": {"shape": "polygon", "size_m": 8.0},
        "obstacles": [{"centre_m": [150.0, 50.0], "radius_m": 10.0, "influence_radius_m": 4.0}],
        "vessel": [{"name": f"USV{k + 1}", "position_m": [0.0, 8.0 * (k - 1)]} for k in range(3)],
    }, source="long")
    log = simulate(s)
    for view in ("chart", "paper"):
        ax = plot_paths(log, formation_every=20, view=view).axes[0]
        assert 14.0 < INSET_BELOW * max(np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim()))
        (inset,) = ax.child_axes
        centre = on_page(np.array([150.0, 50.0]), view)
        assert np.mean(inset.get_xlim()) == pytest.approx(centre[0])
        assert np.mean(inset.get_ylim()) == pytest.approx(centre[1])
        assert np.ptp(inset.get_xlim()) == pytest.approx(6 * 14.0)
        assert len([line for line in inset.get_lines() if line.get_linestyle() == "-"]) == 3  # the tracks
        # The inset does not cover the obstacle it magnifies (its box in the chart's coordinates).
        ax.figure.draw_without_rendering()
        corner, far = ax.transData.inverted().transform(inset.get_window_extent().get_points())
        assert not np.all((centre > corner) & (centre < far))
    # A 13 m reach on a 400 m chart is large enough to read: no inset.
    assert plot_paths(fixed_log, formation_every=20).axes[0].child_axes == []

