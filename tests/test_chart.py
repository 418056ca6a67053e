"""The track figures are charts: north (x) up, east (y) to the right, axes that name the frame;
the reproduction's figures keep the paper's axes and say that they are a chart mirrored."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import make_scenario

from musv.output.animation import build_animation
from musv.output.plots import VIEW_LABELS, on_page, plot_paths
from musv.simulate import simulate


@pytest.fixture(scope="module")
def east_log():
    """One vessel sailing east (+y, 90 deg), past an obstacle north-east of its start."""
    s = make_scenario([[0.0, 0.0]], target=(0.0, 120.0), method="ansb", size=1e-9,
                      obstacles=[((20.0, 60.0), 5.0, 1.0)])
    return simulate(s)


def test_a_chart_puts_north_up_and_east_right(east_log):
    fig = plot_paths(east_log)
    ax = fig.axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == VIEW_LABELS["chart"]
    assert ax.get_xlabel().startswith("east") and ax.get_ylabel().startswith("north")
    # The vessel's track: sailing east, it runs left to right along the page.
    track = next(line for line in ax.get_lines() if line.get_label() == "USV1")
    x, y = np.asarray(track.get_xdata()), np.asarray(track.get_ydata())
    assert x[-1] - x[0] == pytest.approx(120.0, abs=3.5) and abs(y[-1] - y[0]) < 3.5
    # The obstacle, 20 m north of the track, is drawn above it.
    centre = next(p for p in ax.patches if hasattr(p, "center")).center
    assert centre == pytest.approx((60.0, 20.0))
    # The page's axes: east across, north up, equal scale.
    assert ax.get_aspect() == 1.0


def test_the_paper_view_keeps_the_papers_axes_and_says_so(east_log):
    ax = plot_paths(east_log, view="paper").axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == VIEW_LABELS["paper"]
    assert "mirrored" in ax.get_ylabel()
    track = next(line for line in ax.get_lines() if line.get_label() == "USV1")
    assert np.ptp(track.get_ydata()) > 100.0  # y (east) up the page


def test_the_animation_is_a_chart_too(east_log, tmp_path):
    from matplotlib.animation import PillowWriter

    fig, anim, _ = build_animation(east_log, max_frames=2)
    ax = fig.axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == VIEW_LABELS["chart"]
    lo, hi = ax.get_xlim()
    assert lo < 0.0 and hi > 120.0  # east across the page
    anim.save(tmp_path / "a.gif", writer=PillowWriter(fps=2))
    # The vessel's mark in the last frame: east of its start, across the page.
    mark = next(line for line in ax.get_lines() if line.get_label() == "USV1")
    assert mark.get_xdata()[0] > 100.0


def test_on_page_swaps_for_a_chart_only():
    p = np.array([[1.0, 2.0], [3.0, 4.0]])
    np.testing.assert_array_equal(on_page(p), [[2.0, 1.0], [4.0, 3.0]])
    np.testing.assert_array_equal(on_page(p, "paper"), p)
    with pytest.raises(ValueError, match="view"):
        on_page(p, "mercator")


def test_no_line_hides_another(east_log):
    """The expected speed is drawn over the (wider, paler) actual speed; two vessels nearest
    each other, whose separation curves are one, are drawn in two widths."""
    from dataclasses import replace

    from musv.output.plots import plot_separation, plot_speed

    nomoto = replace(east_log, model="nomoto", actual_speed=east_log.speed * 0.98)
    lines = {line.get_label(): line for line in plot_speed(nomoto).axes[0].get_lines()}
    expected, actual = lines["expected speed"], lines["actual speed"]
    assert expected.get_zorder() > actual.get_zorder()
    assert actual.get_linewidth() > expected.get_linewidth()
    s = make_scenario([[0.0, 0.0], [0.0, 10.0]], target=(100.0, 0.0), method="ansb", size=10.0, safe=1.0)
    two = simulate(s)
    curves = [line for line in plot_separation(two).axes[0].get_lines() if line.get_label().startswith("USV")]
    np.testing.assert_array_equal(curves[0].get_ydata(), curves[1].get_ydata())  # one curve, two vessels
    assert curves[0].get_linewidth() > curves[1].get_linewidth()  # the later one drawn thinner, over it
