"""The grid of musv.neighbours: every vessel listed once, in its own bucket, by number."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from musv.neighbours import FRAME_SIZE, GRID_ABOVE, NX, NY, X0, Y0, bucket, build_grid, cell_of, table_size


@settings(max_examples=60, deadline=None)
@given(n=st.integers(GRID_ABOVE + 1, 400), spread=st.sampled_from([1.0, 30.0, 1e3, 1e6]),
       seed=st.integers(0, 2**16))
def test_the_grid_lists_every_vessel_once_in_its_bucket_by_number(n, spread, seed):
    # spread 1e6 m: a bounding box of more cells than buckets, so the grid is hashed
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-spread, spread, (n, 2))
    cell = 10.0
    size = table_size(n)
    start = np.full(size + 1, 7, dtype=np.uint32)  # stale entries from a previous step
    order = np.zeros(n, dtype=np.uint32)
    frame = np.zeros(FRAME_SIZE)
    build_grid(pos, cell, start, order, frame)
    fx, fy = int(frame[NX]), int(frame[NY])
    used = fx * fy if fx > 0 else size
    assert start[0] == 0 and start[used] == n
    assert np.all(np.diff(start[:used + 1].astype(np.int64)) >= 0)
    assert sorted(order) == list(range(n))
    for h in range(used):
        members = order[start[h]:start[h + 1]]
        assert np.all(np.diff(members.astype(np.int64)) > 0)  # ascending number
        for i in members:
            gx, gy = cell_of(pos[i, 0] - frame[X0], cell), cell_of(pos[i, 1] - frame[Y0], cell)
            assert bucket(gx, gy, fx, fy, size - 1) == h
