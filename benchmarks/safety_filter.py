"""Benchmark: the safety filter (musv.safety), ns per vessel-step, standalone.

A random fleet at a realistic density: N vessels on a square grid 10 m apart,
each moved up to 2.5 m at random (so at least 5 m apart, the separation),
heading anywhere at 1-1.5 m/s and wanting to sail in another random
direction at 1.5 m/s; four fixed circular obstacles (radius 10 m, margin
2.5 m) in the field. Separation 5 m, dt 0.1 s, tau = tau_obstacle = 5 s,
neighbour range 15 m, neighbour cap 16. Three figures per N:

1. **brute force**: ``musv.safety.orca.filter_fleet``, the whole batched entry
   with its ``O(N^2)`` neighbour search (what ``filter_velocities`` calls).
2. **grid + filter**: the neighbour lists from a uniform grid of 15 m cells
   (compiled here, the nearest 16 within range), then the filter given them.
3. **filter only**: ``musv.safety.orca.filter_listed`` given precomputed lists:
   the per-vessel half-planes and 2-D programs, what the engine would add to
   its step (it has its own neighbour grid).

The fleet is first sailed ``--sail`` steps (default 50: ``p += v dt`` with the
filtered velocity held, the desired ones kept), so that the timed step is one
of a run rather than of random, mutually inconsistent velocities. Each is
the best of ``--rounds`` calls, in ns per vessel-step (wall time over N).
Issue 17's target, "at most 30 ns per vessel-step at N = 10 000", is for the
filter inside the engine; figure 3 is the comparable one. Also printed: the
mean neighbours per vessel and the share of vessels whose program was
infeasible, after the sail and on the random start.

Run: ``python benchmarks/safety_filter.py [--sizes 100,1000,10000] [--rounds 7] [--sail 50]``.
Not a test: the numbers depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import math
import time
from functools import partial

import numpy as np
from numba import njit
from user_paths import machine_lines

from musv.safety.orca import FEASIBLE, filter_fleet, filter_listed

SEPARATION, DT, TAU, TAU_OBSTACLE, RANGE, CAP, MARGIN = 5.0, 0.1, 5.0, 5.0, 15.0, 16, 2.5


def fleet(n: int, seed: int = 0) -> tuple[np.ndarray, ...]:
    """Positions, velocities, desired velocities, v_max, obstacles (the module docstring)."""
    rng = np.random.default_rng(seed)
    side = int(math.ceil(math.sqrt(n)))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="ij"), -1).reshape(-1, 2)[:n]
    pos = 10.0 * grid + rng.uniform(-1.25, 1.25, (n, 2))  # each moved <= 2.5 m along the diagonal
    heading = rng.uniform(0, 2 * np.pi, n)
    speed = rng.uniform(1.0, 1.5, n)
    vel = np.stack([speed * np.cos(heading), speed * np.sin(heading)], 1)
    course = rng.uniform(0, 2 * np.pi, n)
    desired = 1.5 * np.stack([np.cos(course), np.sin(course)], 1)
    v_max = np.full(n, 1.5)
    extent = 10.0 * side
    obstacles = np.array([[0.25 * extent, 0.25 * extent, 10.0], [0.75 * extent, 0.25 * extent, 10.0],
                          [0.25 * extent, 0.75 * extent, 10.0], [0.75 * extent, 0.75 * extent, 10.0]])
    # Vessels inside an obstacle (with its margin) are moved out to its edge.
    for cx, cy, r in obstacles:
        rel = pos - [cx, cy]
        d = np.linalg.norm(rel, axis=1)
        inside = d < r + MARGIN + SEPARATION
        pos[inside] = np.array([cx, cy]) + rel[inside] / np.maximum(d[inside], 1e-9)[:, None] * (
            r + MARGIN + SEPARATION)
    # The kernels' rows are (cx, cy, r, vx, vy): these circles are fixed.
    return pos, vel, desired, v_max, np.hstack([obstacles, np.zeros((len(obstacles), 2))])


@njit(cache=True)
def grid_neighbours(pos, cell, radius, neighbours, counts, dist_sq):  # pragma: no cover - compiled
    """The nearest ``K`` others within ``radius`` of every vessel, from a uniform grid of side ``cell``."""
    n, cap = neighbours.shape[0], neighbours.shape[1]
    x0, y0 = pos[:, 0].min(), pos[:, 1].min()
    nx = int((pos[:, 0].max() - x0) / cell) + 1
    ny = int((pos[:, 1].max() - y0) / cell) + 1
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    cells = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = int((pos[i, 0] - x0) / cell) * ny + int((pos[i, 1] - y0) / cell)
        cells[i] = c
        start[c + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[fill[cells[i]]] = i
        fill[cells[i]] += 1
    r_sq = radius * radius
    for i in range(n):
        gx, gy = int((pos[i, 0] - x0) / cell), int((pos[i, 1] - y0) / cell)
        count = 0
        limit = r_sq
        for ax in range(max(gx - 1, 0), min(gx + 2, nx)):
            for ay in range(max(gy - 1, 0), min(gy + 2, ny)):
                c = ax * ny + ay
                for s in range(start[c], start[c + 1]):
                    j = order[s]
                    if j == i:
                        continue
                    rx, ry = pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1]
                    d = rx * rx + ry * ry
                    if d >= limit:
                        continue
                    if count < cap:
                        count += 1
                    k = count - 1
                    while k > 0 and d < dist_sq[i, k - 1]:
                        dist_sq[i, k], neighbours[i, k] = dist_sq[i, k - 1], neighbours[i, k - 1]
                        k -= 1
                    dist_sq[i, k], neighbours[i, k] = d, j
                    if count == cap:
                        limit = dist_sq[i, cap - 1]
        counts[i] = count


def best_ns(call, n: int, rounds: int) -> float:
    """The best of ``rounds`` calls, ns per vessel."""
    call()
    best = math.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        call()
        best = min(best, time.perf_counter() - t0)
    return 1e9 * best / n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="100,1000,10000")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--sail", type=int, default=50, help="steps sailed before timing")
    args = parser.parse_args()
    for line in machine_lines():
        print(line)
    print(f"separation {SEPARATION} m, dt {DT} s, tau {TAU} s, tau_obstacle {TAU_OBSTACLE} s, "
          f"range {RANGE} m, cap {CAP}, 4 obstacles; best of {args.rounds}")
    for n in (int(s) for s in args.sizes.split(",")):
        pos, vel, desired, v_max, obstacles = fleet(n)
        reciprocal = np.ones(n, dtype=np.bool_)
        out = np.empty((n, 2))
        status = np.empty(n, dtype=np.int64)
        lists = np.empty((n, CAP), dtype=np.int64)
        counts = np.empty(n, dtype=np.int64)
        dist_sq = np.empty((n, CAP))
        lines = np.empty((obstacles.shape[0] + CAP, 4))
        proj = np.empty_like(lines)

        brute = partial(filter_fleet, pos, vel, desired, v_max, reciprocal, obstacles, SEPARATION, TAU,
                        TAU_OBSTACLE, TAU_OBSTACLE, DT, MARGIN, False, RANGE, CAP, out, status)
        lists_only = partial(grid_neighbours, pos, RANGE, RANGE, lists, counts, dist_sq)
        listed = partial(filter_listed, pos, vel, desired, v_max, reciprocal, lists, counts, obstacles,
                         SEPARATION, TAU, TAU_OBSTACLE, TAU_OBSTACLE, DT, MARGIN, False, lines, proj, out,
                         status)

        def grid_and_filter(lists_only=lists_only, listed=listed) -> None:
            lists_only()
            listed()

        # Random velocities are not what a filtered fleet sails: sail it --sail steps first
        # (p += v dt, the filtered velocity held), so that the timed step is one of a run.
        grid_and_filter()
        start_infeasible = 100.0 * np.mean(status != FEASIBLE)
        for _ in range(args.sail):
            grid_and_filter()
            pos += out * DT
            vel[:] = out
        brute_ns = best_ns(brute, n, max(1, args.rounds if n <= 1000 else 2))
        brute_status = status.copy()
        grid_ns = best_ns(grid_and_filter, n, args.rounds)
        filter_ns = best_ns(listed, n, args.rounds)
        same = np.array_equal(brute_status, status)
        infeasible = 100.0 * np.mean(status != FEASIBLE)
        print(f"N = {n:>6}: brute force {brute_ns:9.1f} ns/vessel-step, grid + filter {grid_ns:7.1f}, "
              f"filter only {filter_ns:7.1f} (target 30 at N = 10 000 in the engine); "
              f"{counts.mean():.1f} neighbours per vessel, {infeasible:.1f} % infeasible "
              f"({start_infeasible:.1f} % on the random start)"
              f"{'' if same else ' (grid and brute-force statuses differ!)'}")


if __name__ == "__main__":
    main()
