"""The safety filter (musv.safety): ORCA's half-planes, the exact 2-D program, the guarantee on fleets.

* The half-plane against cases derived by hand (head-on, a slow approach, a collision).
* The program against an independent solver: on random problems the filtered
  velocity meets every line and the speed bound and is no further from the
  desired velocity than SLSQP's best from several starts; an infeasible
  verdict is checked with linear programs over polygons inside and around the
  speed disc, and the safest velocity's largest violation is no worse than theirs.
* The guarantee of docs/safety.md on random fleets (single integrator,
  ``p += v dt``): a pair that starts a step at least ``R`` apart (or less than
  ``TOUCH R`` inside), both of whose vessels are FEASIBLE that step, is never
  closer than ``min(R, its distance at the start)`` less 1e-10 m over the whole
  step (continuous time, not only at its end), and no vessel enters an obstacle.
  ``pytest tests/test_safety_filter.py -k fleets -s`` prints the counts.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog, minimize

from musv.safety import FilterParameters, Status, filter_velocities
from musv.safety.orca import (
    INFEASIBLE_SAFEST,
    TOUCH,
    linear_program2,
    nearest_neighbours,
    orca_line,
    solve_velocity,
)

# --- helpers ------------------------------------------------------------------------------------


def slack(lines: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Signed distance of ``v`` into each line's allowed side, (v - p) . n with n = (-dy, dx)."""
    nx, ny = -lines[:, 3], lines[:, 2]
    return (v[0] - lines[:, 0]) * nx + (v[1] - lines[:, 1]) * ny


def polygon_lp(lines: np.ndarray, n_hard: int, v_max: float, circumscribed: bool,
               sides: int = 256) -> float | None:
    """max s over v in a regular polygon (inside or around the speed disc): soft slacks >= s, hard >= 0.

    None if the hard lines and the polygon have no common point.
    """
    angles = 2.0 * np.pi * np.arange(sides) / sides
    apothem = v_max if circumscribed else v_max * math.cos(math.pi / sides)
    # Polygon: c_k . v <= apothem.
    a_ub = [[math.cos(a), math.sin(a), 0.0] for a in angles]
    b_ub = [apothem] * sides
    for k, (px, py, dx, dy) in enumerate(lines):
        nx, ny = -dy, dx
        # -(n . v) + s <= -(n . p); hard lines without s.
        a_ub.append([-nx, -ny, 0.0 if k < n_hard else 1.0])
        b_ub.append(-(nx * px + ny * py))
    res = linprog([0.0, 0.0, -1.0], A_ub=np.array(a_ub), b_ub=np.array(b_ub),
                  bounds=[(None, None), (None, None), (None, 10.0 * (1.0 + v_max) + 100.0)], method="highs")
    if res.status == 2:
        return None
    assert res.status == 0, res.message
    return -res.fun


def qp_reference(lines: np.ndarray, v_max: float, desired: np.ndarray,
                 starts: list[np.ndarray]) -> float | None:
    """min |v - desired|^2 by SLSQP from several starts: the best point that meets every constraint exactly.

    SLSQP solves the problem tightened by 1e-9 (lines and disc), so that its answers meet the
    original constraints without a tolerance: any of them bounds the exact minimum from above.
    """
    tight = 1e-9
    cons = [{"type": "ineq", "fun": (lambda v, row=row: slack(row[None, :], v)[0] - tight)} for row in lines]
    cons.append({"type": "ineq", "fun": lambda v: (v_max - tight) ** 2 - v @ v})
    best = None
    for x0 in starts:
        res = minimize(lambda v: float((v - desired) @ (v - desired)), x0, method="SLSQP", constraints=cons,
                       options={"ftol": 1e-15, "maxiter": 500})
        v = res.x
        if (len(lines) and slack(lines, v).min() < 0.0) or v @ v > v_max * v_max:
            continue
        value = float((v - desired) @ (v - desired))
        best = value if best is None else min(best, value)
    return best


def make_lines(data: list[tuple[float, float, float]]) -> np.ndarray:
    lines = np.empty((len(data), 4))
    for k, (px, py, angle) in enumerate(data):
        lines[k] = px, py, math.cos(angle), math.sin(angle)
    return lines


# --- the half-plane by hand ---------------------------------------------------------------------


def test_head_on_half_plane_by_hand():
    # i at the origin heading north at 1.5 m/s, j 20 m north heading south at 1.5 m/s;
    # R = 5 m, tau = 10 s. r = (20, 0), w = (3, 0); the cut-off centre r / tau = (2, 0)
    # is behind w, so w is nearest a leg: the cone's half-angle is alpha = asin(R / |r|) = asin(1/4).
    # w is exactly along r (a tie): the left leg, d = (cos a, sin a); u = (w . d) d - w,
    # |u| = |w| sin a = 0.75, n = (-sin a, cos a) = u / |u| (w is inside the cone, u points out).
    # The line's point v_i + u / 2 = (1.5 - 0.09375, 0.75 cos a / 2), on the leg through the origin:
    # i keeps v_y >= tan(a) v_x, to starboard (east).
    a = math.asin(0.25)
    px, py, dx, dy = orca_line(20.0, 0.0, 3.0, 0.0, 5.0, 0.1, 10.0, 0.5, 1.5, 0.0)
    assert (dx, dy) == pytest.approx((math.cos(a), math.sin(a)), abs=1e-15)
    assert (px, py) == pytest.approx((1.5 - 0.75 * math.sin(a) / 2, 0.75 * math.cos(a) / 2), abs=1e-15)
    n = np.array([-dy, dx])
    assert n @ np.array([px, py]) == pytest.approx(0.0, abs=1e-15)  # offset 0: through the origin
    # j's half-plane mirrors it: the same normal reversed, through the origin too.
    qx, qy, ex, ey = orca_line(-20.0, 0.0, -3.0, 0.0, 5.0, 0.1, 10.0, 0.5, -1.5, 0.0)
    assert (ex, ey) == pytest.approx((-dx, -dy), abs=1e-15)
    assert (qx, qy) == pytest.approx((-px, -py), abs=1e-15)
    # Least change at v_max = 1.5: the projection of (1.5, 0) onto the leg, 1.5 cos a (cos a, sin a).
    out, status = filter_velocities([[0.0, 0.0], [20.0, 0.0]], [[1.5, 0.0], [-1.5, 0.0]],
                                    [[1.5, 0.0], [-1.5, 0.0]], 1.5,
                                    FilterParameters(separation=5.0, dt=0.1, tau=10.0, neighbour_range=40.0))
    expected = 1.5 * math.cos(a) * np.array([math.cos(a), math.sin(a)])
    np.testing.assert_allclose(out, [expected, -expected], atol=1e-14)
    assert list(status) == [Status.FEASIBLE, Status.FEASIBLE]


def test_slow_approach_half_plane_by_hand():
    # The same pair closing at 0.5 m/s each: w = (1, 0), the cut-off centre (2, 0) is ahead of it and
    # w is nearest the cut-off circle's front: u = (R / tau - |w - r / tau|) (-1, 0) = (0.5, 0).
    # i keeps v_x <= 0.5 + 0.25 = 0.75 (n = (-1, 0)); j keeps v_x >= -0.75: they close at
    # (|r| - R) / tau = 1.5 m/s at most, reaching R at tau exactly.
    px, py, dx, dy = orca_line(20.0, 0.0, 1.0, 0.0, 5.0, 0.1, 10.0, 0.5, 0.5, 0.0)
    assert (px, py, dx, dy) == pytest.approx((0.75, 0.0, 0.0, 1.0), abs=1e-15)  # n = (-dy, dx) = (-1, 0)
    assert np.array([-dy, dx]) @ (np.array([0.75 + 1e-6, 0.3]) - [px, py]) < 0  # faster: cut off
    assert np.array([-dy, dx]) @ (np.array([0.75, 0.3]) - [px, py]) == 0


def test_collision_half_plane_by_hand():
    # 3 m apart (R = 5 m), at rest, dt = 0.1 s: the disc D(r / dt, R / dt) = D((30, 0), 50);
    # u = (50 - 30) (-1, 0): each moves 10 m/s away, 2 m in a step, and they are 5 m apart.
    px, py, dx, dy = orca_line(3.0, 0.0, 0.0, 0.0, 5.0, 0.1, 10.0, 0.5, 0.0, 0.0)
    assert (px, py, dx, dy) == pytest.approx((-10.0, 0.0, 0.0, 1.0), abs=1e-12)


def test_touching_pair_does_not_close_in():
    # Within TOUCH of R: the half-plane w . r <= 0 through the current velocity's relative part
    # (no one-step disc): a tangential relative velocity is kept, any approach is cut.
    r = 5.0 * (1.0 - TOUCH / 2)
    px, py, dx, dy = orca_line(r, 0.0, 0.0, 1.0, 5.0, 0.2, 10.0, 0.5, 0.0, 1.0)
    n = np.array([-dy, dx])
    assert n == pytest.approx([-1.0, 0.0], abs=1e-12)
    assert n @ (np.array([0.0, 1.0]) - [px, py]) == pytest.approx(0.0, abs=1e-12)


# --- the program against independent solvers ----------------------------------------------------

LINE = st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(0, 2 * math.pi))


@settings(max_examples=120, deadline=None)
@given(data=st.lists(LINE, min_size=0, max_size=8), v_max=st.floats(0.1, 3.0),
       desired=st.tuples(st.floats(-4, 4), st.floats(-4, 4)))
# A line far outside a small disc (|p| = 2.7 m/s, v_max = 0.125 m/s): RVO2's chord
# formula put the answer 1.4e-12 of v_max^2 outside the disc (CI, found by Hypothesis).
@example(data=[(0.0, 2.26953125, 0.0), (2.5, -1.0, 3.75)], v_max=0.125, desired=(0.0, 0.0))
def test_the_program_is_the_exact_minimiser(data, v_max, desired):
    lines = make_lines(data)
    n = len(data)
    want = np.array(desired)
    x, y, status = solve_velocity(lines, 0, n, v_max, want[0], want[1], np.empty_like(lines))
    v = np.array([x, y])
    assert np.all(np.isfinite(v))
    assert v @ v <= v_max * v_max * (1 + 1e-12) + 1e-15
    if status == Status.FEASIBLE:
        if n:
            assert slack(lines, v).min() >= -1e-9
        starts = [np.zeros(2), want, want * min(1.0, v_max / max(np.linalg.norm(want), 1e-12)), v,
                  np.array([v_max, 0.0]) * 0.5, np.array([0.0, -v_max]) * 0.5]
        best = qp_reference(lines, v_max, want, starts)
        assume(best is not None)
        # The exact minimum is at most any feasible point's value; SLSQP's is within ~1e-9 of it.
        assert float((v - want) @ (v - want)) <= best + 1e-12
    else:
        assert status == INFEASIBLE_SAFEST
        s_in = polygon_lp(lines, 0, v_max, circumscribed=False)
        s_out = polygon_lp(lines, 0, v_max, circumscribed=True)
        # Infeasible: even a polygon around the disc leaves no point inside every line
        # (beyond the polygon's excess over the disc, 7.5e-5 v_max).
        assert s_out is not None and s_out <= 8e-5 * v_max + 1e-9
        # The safest velocity: its largest violation no worse than an independent solution's.
        assert -slack(lines, v).min() <= -s_in + 1e-7


HARD = st.tuples(st.floats(0, 2 * math.pi), st.floats(0, 1.0))


@settings(max_examples=80, deadline=None)
@given(hard=st.lists(HARD, min_size=1, max_size=3), data=st.lists(LINE, min_size=1, max_size=8),
       v_max=st.floats(0.2, 3.0), desired=st.tuples(st.floats(-4, 4), st.floats(-4, 4)))
def test_the_safest_velocity_keeps_the_hard_lines(hard, data, v_max, desired):
    # Hard lines (obstacles) that keep v = 0, as an obstacle's line does: normal at angle a, offset -c <= 0.
    rows = [(-c * math.cos(a), -c * math.sin(a), math.sin(a), -math.cos(a)) for a, c in hard]
    lines = np.vstack([np.array(rows), make_lines(data)])
    n_hard = len(rows)
    x, y, status = solve_velocity(lines, n_hard, len(lines), v_max, desired[0], desired[1],
                                  np.empty_like(lines))
    v = np.array([x, y])
    assert np.all(np.isfinite(v)) and v @ v <= v_max * v_max * (1 + 1e-12) + 1e-15
    assert slack(lines[:n_hard], v).min() >= -1e-9
    if status == INFEASIBLE_SAFEST:
        s_in = polygon_lp(lines, n_hard, v_max, circumscribed=False)
        s_out = polygon_lp(lines, n_hard, v_max, circumscribed=True)
        assert s_in is not None and s_out is not None and s_out <= 8e-5 * v_max + 1e-9
        assert -slack(lines[n_hard:], v).min() <= -s_in + 1e-7
    else:
        assert slack(lines, v).min() >= -1e-9


def test_the_program_matches_a_grid_search():
    # A second, cruder independent check on fixed seeds: a fine polar grid of the speed disc.
    rng = np.random.default_rng(7)
    radii = np.linspace(0.0, 1.0, 401)
    angles = np.linspace(0.0, 2 * np.pi, 1441)
    for _ in range(40):
        n = int(rng.integers(1, 6))
        lines = make_lines([(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0, 2 * np.pi))
                            for _ in range(n)])
        v_max = rng.uniform(0.5, 2.0)
        want = rng.uniform(-3, 3, 2)
        x, y, status = solve_velocity(lines, 0, n, v_max, want[0], want[1], np.empty_like(lines))
        grid = v_max * radii[:, None, None] * np.stack([np.cos(angles), np.sin(angles)], -1)[None]
        grid = grid.reshape(-1, 2)
        ok = np.all((grid[:, :1] - lines[:, 0]) * -lines[:, 3]
                    + (grid[:, 1:] - lines[:, 1]) * lines[:, 2] >= 0, 1)
        if status == Status.FEASIBLE and ok.any():
            best = np.min(np.sum((grid[ok] - want) ** 2, 1))
            assert (x - want[0]) ** 2 + (y - want[1]) ** 2 <= best + 1e-12
        if ok.any():
            assert status == Status.FEASIBLE


def test_lines_that_hold_leave_the_desired_velocity():
    lines = make_lines([(0.0, -5.0, 0.0)])  # v_y >= -5
    failed, x, y = linear_program2(lines, 1, 2.0, 1.0, 0.5, False)
    assert (failed, x, y) == (1, 1.0, 0.5)


# --- a boxed-in vessel --------------------------------------------------------------------------


@pytest.mark.parametrize("reciprocal", [False, True])
def test_a_boxed_in_vessel_takes_the_safest_velocity(reciprocal):
    # Six vessels 5.5 m round vessel 0 (R = 5 m), closing on it at 2 m/s; vessel 0 is slow (0.5 m/s).
    angles = np.arange(6) * np.pi / 3
    ring = 5.5 * np.stack([np.cos(angles), np.sin(angles)], 1)
    pos = np.vstack([[0.0, 0.0], ring])
    vel = np.vstack([[0.0, 0.0], -2.0 * ring / 5.5])
    v_max = np.array([0.5] + [2.0] * 6)
    rec = np.array([True] + [reciprocal] * 6)
    out, status = filter_velocities(pos, vel, vel, v_max, FilterParameters(separation=5.0, dt=0.5, tau=2.0),
                                    reciprocal=rec)
    assert status[0] == Status.INFEASIBLE_SAFEST
    assert np.all(np.isfinite(out)) and np.linalg.norm(out[0]) <= 0.5 * (1 + 1e-12)
    if not reciprocal:
        assert np.all(status[1:] == Status.PASSED)
        np.testing.assert_array_equal(out[1:], vel[1:])


# --- the entries agree ----------------------------------------------------------------------------


def test_given_neighbour_lists_match_the_brute_force_search():
    rng = np.random.default_rng(3)
    n = 60
    pos = rng.uniform(0, 80, (n, 2))
    vel = rng.uniform(-1, 1, (n, 2))
    want = rng.uniform(-1.5, 1.5, (n, 2))
    obstacles = np.array([[40.0, 40.0, 6.0]])
    params = FilterParameters(separation=3.0, dt=0.2, tau=4.0, neighbour_range=12.0, max_neighbours=8,
                              obstacle_margin=1.0)
    out, status = filter_velocities(pos, vel, want, 1.5, params, obstacles)
    lists = np.empty((n, 8), dtype=np.int64)
    counts = np.empty(n, dtype=np.int64)
    nearest_neighbours(pos, 12.0, lists, counts, np.empty((n, 8)))
    # The search against numpy: the nearest (at most 8) within range.
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    for i in range(n):
        near = [j for j in np.argsort(d[i], kind="stable") if j != i and d[i, j] < 12.0][:8]
        assert sorted(lists[i, : counts[i]]) == sorted(near)
    out2, status2 = filter_velocities(pos, vel, want, 1.5, params, obstacles, neighbours=lists, counts=counts)
    np.testing.assert_array_equal(out, out2)
    np.testing.assert_array_equal(status, status2)


def test_parameters_are_checked():
    with pytest.raises(ValueError, match="tau"):
        FilterParameters(separation=5.0, dt=0.5, tau=0.2)
    with pytest.raises(ValueError, match="separation"):
        FilterParameters(separation=0.0, dt=0.1)


# --- the guarantee on random fleets -------------------------------------------------------------

#: The stated tolerance [m]: floating-point rounding of positions of some 100 m.
TOL = 1e-10


def segment_min_distance(rel0: np.ndarray, rel_vel: np.ndarray, dt: float) -> np.ndarray:
    """min over t in [0, dt] of |rel0 + rel_vel t|, row by row (straight-line motion)."""
    vv = np.sum(rel_vel * rel_vel, -1)
    t = np.where(vv > 0, np.clip(-np.sum(rel0 * rel_vel, -1) / np.where(vv > 0, vv, 1.0), 0.0, dt), 0.0)
    return np.linalg.norm(rel0 + rel_vel * t[..., None], axis=-1)


def random_fleet(rng: np.random.Generator, n: int, m: int, sep: float, swap: bool):
    """Starts >= sep apart and outside the obstacles (r + margin), goals, obstacles, v_max."""
    margin = 0.5 * sep
    side = 12.0 * sep * math.sqrt(n) / 2
    obstacles = np.array([[rng.uniform(-0.4, 0.4) * side, rng.uniform(-0.4, 0.4) * side,
                           rng.uniform(0.5, 2.0) * sep] for _ in range(m)]).reshape(m, 3)

    def outside(p, others):
        if m and np.any(np.linalg.norm(obstacles[:, :2] - p, axis=1) < obstacles[:, 2] + margin):
            return False
        return all(np.linalg.norm(p - q) >= sep for q in others)

    if swap:
        # Antipodal swap on a circle: everyone crosses the centre (the obstacles then stand in the way).
        radius = max(sep * n / math.pi, 3 * sep) * 1.2
        phase = rng.uniform(0, 2 * np.pi)
        a = phase + 2 * np.pi * np.arange(n) / n
        starts = radius * np.stack([np.cos(a), np.sin(a)], 1)
        goals = -starts
        keep = [outside(p, []) for p in starts]
        starts, goals = starts[keep], goals[keep]
    else:
        starts_l: list[np.ndarray] = []
        while len(starts_l) < n:
            p = rng.uniform(-side / 2, side / 2, 2)
            if outside(p, starts_l):
                starts_l.append(p)
        starts = np.array(starts_l)
        goals = rng.uniform(-side / 2, side / 2, (n, 2))
    v_max = rng.uniform(0.5, 2.0, len(starts))
    return starts, goals, obstacles, v_max, margin


def run_fleet(seed: int, steps: int = 300) -> dict:
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(2, 13)), int(rng.integers(0, 4))
    sep = float(rng.uniform(2.0, 6.0))
    dt = float(rng.choice([0.1, 0.25, 0.5, 1.0]))
    tau = float(rng.choice([dt, 3.0, 10.0]))
    tau_o = float(rng.choice([dt, 5.0]))
    pos, goals, obstacles, v_max, margin = random_fleet(rng, n, m, sep, swap=bool(seed % 3 == 0))
    n = len(pos)
    params = FilterParameters(separation=sep, dt=dt, tau=tau, tau_obstacle=tau_o,
                              neighbour_range=sep + 2 * tau * float(v_max.max()), max_neighbours=16,
                              obstacle_margin=margin)
    vel = np.zeros((n, 2))
    # In a quarter of the runs vessel 0 is a ship that does not run the filter (avoided with share 1):
    # it holds one velocity all the run, the one the others see.
    ship = seed % 4 == 1
    reciprocal = np.ones(n, dtype=bool)
    if ship:
        reciprocal[0] = False
        heading = rng.uniform(0, 2 * np.pi)
        vel[0] = v_max[0] * np.array([math.cos(heading), math.sin(heading)])
    stats = {"pair_steps_checked": 0, "ship_pair_steps": 0, "infeasible": 0, "vessel_steps": 0,
             "min_ratio": math.inf, "min_pair_gap": math.inf, "min_obstacle_gap": math.inf, "n": n, "m": m}
    iu = np.triu_indices(n, 1)
    r_o = obstacles[:, 2] + margin
    for _ in range(steps):
        to_goal = goals - pos
        dist = np.linalg.norm(to_goal, axis=1)
        speed = np.minimum(v_max, dist / dt)
        desired = to_goal / np.maximum(dist, 1e-12)[:, None] * speed[:, None]
        if ship:
            desired[0] = vel[0]
        out, status = filter_velocities(pos, vel, desired, v_max, params, obstacles, reciprocal=reciprocal)
        assert np.all(np.isfinite(out))
        assert np.all(np.linalg.norm(out, axis=1) <= v_max * (1 + 1e-12) + 1e-12)
        # A ship (PASSED) sails the velocity the others avoided; two ships are not a pair to check.
        feasible = (status == Status.FEASIBLE) | (status == Status.PASSED)
        stats["infeasible"] += int(np.sum(status == Status.INFEASIBLE_SAFEST))
        stats["vessel_steps"] += n
        # Pairs: R apart at the start of the step and both FEASIBLE -> R apart all through it.
        rel0 = (pos[:, None] - pos[None])[iu]
        relv = (out[:, None] - out[None])[iu]
        start = np.linalg.norm(rel0, axis=1)
        # (A pair less than TOUCH R inside R is touching: it does not close in.)
        both = (feasible[iu[0]] & feasible[iu[1]] & (reciprocal[iu[0]] | reciprocal[iu[1]])
                & (start >= sep * (1 - TOUCH)))
        gap = segment_min_distance(rel0, relv, dt)
        if np.any(both):
            stats["pair_steps_checked"] += int(both.sum())
            stats["ship_pair_steps"] += int((both & ~(reciprocal[iu[0]] & reciprocal[iu[1]])).sum())
            deficit = gap - np.minimum(start, sep)
            assert deficit[both].min() >= -TOL, (seed, float(deficit[both].min()), sep)
            worst = float(gap[both].min())
            stats["min_ratio"] = min(stats["min_ratio"], worst / sep)
            stats["min_pair_gap"] = min(stats["min_pair_gap"], worst - sep)
        # Obstacles: a vessel outside at the start never enters, whatever its status (a ship may).
        if m:
            orel0 = (pos[:, None] - obstacles[None, :, :2]).reshape(-1, 2)
            ogap = segment_min_distance(orel0, np.repeat(out, m, axis=0), dt).reshape(n, m) - r_o
            outside = (np.linalg.norm(pos[:, None] - obstacles[None, :, :2], axis=2) >= r_o - TOL) \
                & reciprocal[:, None]
            if np.any(outside):
                worst_o = float(ogap[outside].min())
                assert worst_o >= -TOL, (seed, worst_o)
                stats["min_obstacle_gap"] = min(stats["min_obstacle_gap"], worst_o)
        pos = pos + out * dt
        vel = out
    return stats


def test_the_guarantee_holds_on_random_fleets():
    runs = [run_fleet(seed) for seed in range(36)]
    checked = sum(r["pair_steps_checked"] for r in runs)
    infeasible = sum(r["infeasible"] for r in runs)
    vessel_steps = sum(r["vessel_steps"] for r in runs)
    clean = sum(r["infeasible"] == 0 for r in runs)
    closest = min(r["min_ratio"] for r in runs)
    gap = min(r["min_obstacle_gap"] for r in runs)
    ships = sum(r["ship_pair_steps"] for r in runs)
    pair_gap = min(r["min_pair_gap"] for r in runs)
    print(f"\nsafety filter on {len(runs)} random fleets x 300 steps: {vessel_steps} vessel-steps, "
          f"{infeasible} INFEASIBLE ({100 * infeasible / vessel_steps:.2f} %), {clean} runs with none; "
          f"{checked} pair-steps checked ({ships} with a ship), closest pair R {pair_gap:+.3e} m, "
          f"closest to an obstacle {gap:.3e} m")
    # Not vacuous: pairs were pressed to their separation and most runs had no infeasible step.
    assert closest < 1.01
    assert clean >= len(runs) // 2
    assert checked > 10_000 and ships > 1000
