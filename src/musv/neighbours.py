"""Which vessels are near which: a uniform grid, rebuilt every step, for large fleets.

An avoidance instance between two vessels acts only while they are closer
than the inter-vessel safe distance ``d`` (eq. 14), so a vessel needs only the
others within ``d``. Binning the fleet into square cells of side ``2 d`` puts
every such neighbour in one of the (at most) 2 x 2 cells that the disc of
radius ``d`` around the vessel overlaps, and the cost per vessel stays flat
as the fleet grows (the dense all-pairs loop costs N per vessel).

The grid has ``T`` buckets, a power of two at least 8 N. A fleet whose
bounding box spans at most ``T`` cells gets one bucket per cell, in row-major
order; a wider one is hashed (cell ``(cx, cy)`` to ``hash(cx, cy) mod T``),
where two cells may share a bucket, which only adds candidates that the
distance test then drops. A counting sort lists each bucket's vessels
contiguously, and the planner visits the vessels in that order, place by
place, so that what one vessel reads its successor reads too. Everything is
O(N) per step.
"""

from __future__ import annotations

import math

import numpy as np

from musv.compiled import kernel

#: Below this many vessels the dense loop over every other vessel is cheaper than a grid.
GRID_ABOVE = 32


def table_size(n_vessels: int) -> int:
    """Buckets of the grid for ``n_vessels``: a power of two >= 8 N (1 for a small fleet).

    Room for a fleet spread over up to 8 N cells to get a bucket per cell.
    """
    if n_vessels <= GRID_ABOVE:
        return 1
    return 1 << int(math.ceil(math.log2(8 * n_vessels)))


@kernel(inline="always")
def cell_of(x: float, cell: float) -> int:
    """Integer cell coordinate of ``x`` [m] on a grid of side ``cell`` [m]."""
    return int(math.floor(x / cell))


@kernel(inline="always")
def bucket_of(cx: int, cy: int, mask: int) -> int:
    """Bucket of cell ``(cx, cy)`` in a table of ``mask + 1`` (a power of two) buckets."""
    return ((cx * 73856093) ^ (cy * 19349663)) & mask


#: Entries of a fleet's grid frame: origin, cells along x and y, whether it was built, cell side.
X0, Y0, NX, NY, BUILT, SIDE = 0, 1, 2, 3, 4, 5
FRAME_SIZE = 6


@kernel(inline="always")
def bucket(gx: int, gy: int, nx: int, ny: int, mask: int) -> int:
    """Bucket of cell ``(gx, gy)`` (counted from the frame's origin); -1 if it holds nobody.

    ``nx``, ``ny``: the frame's cells along x and y, 0 for a hashed grid. A
    fleet whose bounding box has no more cells than buckets gets one bucket
    per cell, in row-major order, so that vessels listed bucket by bucket are
    listed place by place; a wider one is hashed.
    """
    if nx > 0:
        if gx < 0 or gy < 0 or gx >= nx or gy >= ny:
            return -1
        return gy * nx + gx
    return bucket_of(gx, gy, mask)


#: :func:`near_cell_slots`: the cell's slots are to be read, it is to be skipped, or no cell is left.
READ, SKIP, DONE = 1, 0, -1


@kernel(inline="always")
def near_cell_slots(q: int, b: int, px: float, py: float, reach: float, n: int, start: np.ndarray,
                    frame: np.ndarray) -> tuple[int, int, int]:
    """The ``q``-th cell (0-3) that the disc of radius ``reach`` round ``(px, py)`` may touch.

    ``(first slot, end slot, READ)`` of fleet ``b``'s ``order`` to read,
    ``SKIP`` for a cell outside the frame or a bucket already read, ``DONE``
    when no cell is left. The grid's cells are at least ``2 reach`` wide, so
    the disc overlaps at most 2 x 2 of them: on a compact frame, two runs of
    consecutive buckets (a row each); hashed, cell by cell, each bucket once.
    Without a grid (a small fleet): every vessel, once.
    """
    if frame[b, BUILT] == 0.0:
        return (0, n, READ) if q == 0 else (0, 0, DONE)
    per_side = 1.0 / frame[b, SIDE]
    ox, oy = frame[b, X0], frame[b, Y0]
    gx0 = int(math.floor((px - reach - ox) * per_side))
    gy0 = int(math.floor((py - reach - oy) * per_side))
    fx, fy = int(frame[b, NX]), int(frame[b, NY])
    if fx > 0:
        if q >= 2:
            return 0, 0, DONE
        gy, xa, xb = gy0 + q, max(gx0, 0), min(gx0 + 1, fx - 1)
        if gy < 0 or gy >= fy or xa > xb:
            return 0, 0, SKIP
        return start[b, gy * fx + xa], start[b, gy * fx + xb + 1], READ
    mask = start.shape[1] - 2
    gx1 = int(math.floor((px + reach - ox) * per_side))
    gy1 = int(math.floor((py + reach - oy) * per_side))
    gx, gy = gx0 + q // 2, gy0 + q % 2
    if gx > gx1 or gy > gy1:
        return 0, 0, SKIP
    h = bucket(gx, gy, fx, fy, mask)
    for r in range(q):  # two cells may share a bucket
        rx, ry = gx0 + r // 2, gy0 + r % 2
        if rx <= gx1 and ry <= gy1 and bucket(rx, ry, fx, fy, mask) == h:
            return 0, 0, SKIP
    return start[b, h], start[b, h + 1], READ


@kernel
def build_grid(pos: np.ndarray, cell: float, start: np.ndarray, order: np.ndarray,
               frame: np.ndarray) -> None:
    """Bin ``pos`` (N, 2) into the table ``start`` (T + 1,), ``order`` (N,), ``frame`` (5,), in place.

    After the call, the vessels of bucket ``h`` are ``order[start[h]:start[h + 1]]``,
    in ascending number (a compact frame sets only its ``nx ny`` buckets),
    and cell ``(gx, gy)`` is the square
    ``[x0 + gx cell, x0 + (gx + 1) cell) x [y0 + gy cell, ...)`` of :func:`bucket`.
    """
    n = pos.shape[0]
    mask = start.shape[0] - 2
    x0, y0, x1, y1 = math.inf, math.inf, -math.inf, -math.inf
    for i in range(n):
        x0, x1 = min(x0, pos[i, 0]), max(x1, pos[i, 0])
        y0, y1 = min(y0, pos[i, 1]), max(y1, pos[i, 1])
    nx, ny = cell_of(x1 - x0, cell) + 1, cell_of(y1 - y0, cell) + 1
    if nx * ny <= mask + 1:
        frame[X0], frame[Y0], frame[NX], frame[NY] = x0, y0, nx, ny
    else:
        frame[X0], frame[Y0], frame[NX], frame[NY] = 0.0, 0.0, 0.0, 0.0
    frame[BUILT] = 1.0
    frame[SIDE] = cell
    ox, oy, fx, fy = frame[X0], frame[Y0], int(frame[NX]), int(frame[NY])
    # A compact frame uses only its nx ny first buckets (bucket() never
    # returns one beyond): the clearing and the running sums stop there.
    used = fx * fy if fx > 0 else mask + 1
    start[: used + 1] = 0
    buckets = np.empty(n, dtype=np.uint32)  # unsigned: no negative-index wraparound when used
    for i in range(n):
        h = bucket(cell_of(pos[i, 0] - ox, cell), cell_of(pos[i, 1] - oy, cell), fx, fy, mask)
        buckets[i] = h
        start[h + 1] += 1
    # start[h + 1] becomes where bucket h begins, the running sum kept in a
    # register (adding into the array would chain every sum through a store).
    total = 0
    for h in range(used):
        count = start[h + 1]
        start[h + 1] = total
        total += count
    for i in range(n):
        # start[h + 1] is the next free place of bucket h; it ends where h ends,
        # that is where h + 1 begins, and start[0] stays 0.
        h = buckets[i]
        place = start[h + 1]
        order[place] = i
        start[h + 1] = place + 1


@kernel
def obstacle_candidates(pos: np.ndarray, shapes: np.ndarray, circles: np.ndarray, poly: np.ndarray,
                        poly_index: np.ndarray, cell: float, margin: float, start: np.ndarray,
                        order: np.ndarray, frame: np.ndarray, cand: np.ndarray, n_cand: np.ndarray) -> None:
    """For each vessel, the obstacles it may be within the safe distance of, in scenario order.

    Each obstacle's zone of influence (its safe distance around a circle's
    centre, its influence radius around a polygon) is boxed, and the vessels
    in the grid cells under the box (``build_grid`` with side ``cell``) get
    it as a candidate; the distance test itself is the planner's. A vessel
    with more candidates than ``cand`` (N, C) holds, and every vessel when a
    box covers more cells than the fleet has vessels, gets ``n_cand = -1``:
    check every obstacle.

    Args:
        pos: (N, 2) [m] one fleet's positions.
        shapes: (M,) the obstacles' shape codes (:func:`musv.obstacles.pack_obstacles`).
        circles: (M, 4) ``(cx, cy, radius, safe distance)`` [m].
        poly: (V, 2) [m] every polygon's outline.
        poly_index: (M + 1,) obstacle ``k``'s outline is ``poly[poly_index[k]:poly_index[k + 1]]``.
        cell: the grid's cell side [m].
        margin: [m] each zone widened by this much (a behaviour that acts past the safe distance).
        start: (T + 1,) the grid's bucket starts (:func:`build_grid`).
        order: (N,) the grid's vessels, bucket by bucket.
        frame: (5,) the grid's frame.
        cand: (N, C) output: each vessel's candidate obstacles.
        n_cand: (N,) output: how many of ``cand`` each vessel has (-1: check every obstacle).
    """
    n, m, c_max = pos.shape[0], shapes.shape[0], cand.shape[1]
    mask = start.shape[0] - 2
    n_cand[:] = 0
    for k in range(m):
        safe = circles[k, 3] + margin
        if shapes[k] == 0:  # a circle: its safe distance from the centre
            x0, x1 = circles[k, 0] - safe, circles[k, 0] + safe
            y0, y1 = circles[k, 1] - safe, circles[k, 1] + safe
        else:  # a polygon: its outline's box, widened by the influence radius
            x0, x1, y0, y1 = math.inf, -math.inf, math.inf, -math.inf
            for v in range(poly_index[k], poly_index[k + 1]):
                x0, x1 = min(x0, poly[v, 0]), max(x1, poly[v, 0])
                y0, y1 = min(y0, poly[v, 1]), max(y1, poly[v, 1])
            x0, x1, y0, y1 = x0 - safe, x1 + safe, y0 - safe, y1 + safe
        cx0, cx1 = cell_of(x0 - frame[X0], cell), cell_of(x1 - frame[X0], cell)
        cy0, cy1 = cell_of(y0 - frame[Y0], cell), cell_of(y1 - frame[Y0], cell)
        if (cx1 - cx0 + 1) * (cy1 - cy0 + 1) > n:
            n_cand[:] = -1  # a zone larger than the fleet is cheaper checked by everyone
            return
        for cx in range(cx0, cx1 + 1):
            for cy in range(cy0, cy1 + 1):
                h = bucket(cx, cy, int(frame[NX]), int(frame[NY]), mask)
                if h < 0:
                    continue
                for slot in range(start[h], start[h + 1]):
                    j = order[slot]
                    if n_cand[j] < 0:
                        continue
                    if not (x0 <= pos[j, 0] <= x1 and y0 <= pos[j, 1] <= y1):
                        continue
                    if n_cand[j] > 0 and cand[j, n_cand[j] - 1] == k:
                        continue  # two cells of the box share a bucket: listed already
                    if n_cand[j] == c_max:
                        n_cand[j] = -1  # too many to list: this vessel checks every obstacle
                        continue
                    cand[j, n_cand[j]] = k
                    n_cand[j] += 1
