"""Arrays passed by address (musv.engine.addresses): the table reads back as the arrays,
and anything the compiled side would misread is refused."""

from __future__ import annotations

import copy
import inspect
import re
from dataclasses import replace

import numpy as np
import pytest
from helpers import make_scenario

from musv.compiled import kernel
from musv.engine.addresses import SLOT, address_table, view1, view2, view3, view4
from musv.engine.batch import N_VARYING, Batch, Memory, Workspace, plan
from musv.engine.plan import BY_ADDRESS, plan_batch_by_address, plan_batch_serial
from musv.guidance import Guidance

LAYOUT = (("a", np.float64, 1), ("b", np.int64, 2), ("c", np.uint32, 3), ("d", np.bool_, 4))


@kernel
def _read_and_bump(table):
    """Sums of the four arrays of LAYOUT read by address; adds one to the first's entries."""
    a, b = view1(table, 0, np.float64), view2(table, 1, np.int64)
    c, d = view3(table, 2, np.uint32), view4(table, 3, np.bool_)
    a += 1.0
    return a.sum(), b.sum(), c.sum(), d.sum(), b.shape[1], d.shape[3]


def test_a_table_reads_back_as_its_arrays_and_writes_through():
    rng = np.random.default_rng(0)
    arrays = [rng.normal(size=7), rng.integers(-9, 9, (3, 4)),
              rng.integers(0, 9, (2, 3, 4)).astype(np.uint32), rng.random((2, 1, 3, 5)) < 0.5]
    table = address_table(arrays, LAYOUT)
    assert table.shape == (SLOT * 4,)
    before = arrays[0].copy()
    got = _read_and_bump(table)
    assert got[0] == pytest.approx(before.sum() + 7.0)
    assert got[1:4] == (arrays[1].sum(), arrays[2].sum(), arrays[3].sum())
    assert got[4:] == (4, 5)
    assert np.array_equal(arrays[0], before + 1.0)  # the view is the array, not a copy


def test_a_table_refuses_what_the_compiled_side_would_misread():
    good = [np.zeros(3), np.zeros((2, 2), dtype=np.int64), np.zeros((1, 1, 1), dtype=np.uint32),
            np.zeros((1, 1, 1, 1), dtype=np.bool_)]
    with pytest.raises(TypeError, match=r"array 1 \(b\): expected int64 with 2 dimensions"):
        address_table([good[0], good[1].astype(np.int32), *good[2:]], LAYOUT)
    with pytest.raises(TypeError, match=r"array 0 \(a\): expected float64 with 1 dimensions"):
        address_table([np.zeros((3, 1)), *good[1:]], LAYOUT)
    with pytest.raises(TypeError, match="3 arrays for a layout of 4"):
        address_table(good[:3], LAYOUT)
    # Readable by Python but not as a C array: no table (the caller goes the slow way).
    assert address_table([np.zeros(6)[::2], *good[1:]], LAYOUT) is None
    frozen = np.zeros(3)
    frozen.setflags(write=False)
    assert address_table([frozen, *good[1:]], LAYOUT) is None


def test_the_planners_layout_names_its_arguments_in_order():
    params = list(inspect.signature(plan_batch_serial.py_func).parameters)
    expected = params[params.index("v_max"):params.index("d_scale") + 1]
    expected.remove("hold_speed")
    assert [name for name, _, _ in BY_ADDRESS] == expected
    # and the by-address entry passes the state, the obstacles and hold_speed as themselves
    own = list(inspect.signature(plan_batch_by_address.py_func).parameters)
    assert own == [*params[:N_VARYING], "hold_speed", "max_levels", "table"]


def test_the_by_address_entry_reads_array_k_as_the_layout_says():
    # The entry's view calls are written out by hand: they must read table
    # entries 0, 1, 2, ... in the order of the call, each with its layout's
    # dimensions and dtype (a swap of two arrays of one type would compile).
    source = inspect.getsource(plan_batch_by_address.py_func)
    calls = re.findall(r"view(\d)\(table, (\d+), (\w+)\)", source)
    short = {"f8": np.float64, "i8": np.int64, "u4": np.uint32, "i4": np.int32, "b1": np.bool_}
    assert [int(k) for _, k, _ in calls] == list(range(len(BY_ADDRESS)))
    assert [(short[d], int(nd)) for nd, _, d in calls] == [(d, nd) for _, d, nd in BY_ADDRESS]


def test_plans_by_address_equal_plans_through_the_dispatcher():
    # 2 fleets of 60 vessels, dense enough to meet and large enough for the
    # grid (its tables are read by address too), small enough for one thread.
    rng = np.random.default_rng(3)
    fleets = [make_scenario(rng.uniform(0.0, 80.0, (60, 2)), target=(300.0, 40.0),
                            obstacles=(((40.0, 40.0), 4.0, 1.0),)) for _ in range(2)]
    guidances = [Guidance.from_scenario(s) for s in fleets]
    batch = Batch.pack([g.tasks for g in guidances], np.stack([g.v_max for g in guidances]))
    ws = Workspace(batch)
    assert ws.order.size and ws.cand.size  # the grid is in use
    kept = ws.kept(batch, ws.memories[0])
    assert kept is not None and len(kept.arrays) - N_VARYING - 3 == len(BY_ADDRESS)
    fast = fresh = Memory.initial(batch, np.zeros((2, 60)))
    pos = np.stack([s.initial_positions() for s in fleets])
    for _ in range(6):
        head, spd = rng.uniform(-3, 3, (2, 60)), rng.uniform(0, 1.5, (2, 60))
        a, fast = plan(batch, pos, head, spd, 0.0, fast, workspace=ws)
        b, fresh = plan(batch, pos, head, spd, 0.0, fresh)
        for field in ("velocity", "heading", "speed", "unbounded_velocity", "left_out"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), field
        assert np.array_equal(fast.tidy().instance, fresh.tidy().instance)
        pos = pos + a.velocity
    assert all(k is not None and k.entry is not None for k in ws._kept)  # both memories went by address


def test_a_batch_that_cannot_go_by_address_plans_the_slow_way_alike():
    s = make_scenario([(0.0, 0.0), (3.0, 1.0), (6.0, -1.0)], obstacles=(((20.0, 0.0), 3.0, 1.0),))
    g = Guidance.from_scenario(s)
    batch = Batch.pack([g.tasks], g.v_max)
    frozen = replace(batch, goals=batch.goals.copy())
    frozen.goals.setflags(write=False)
    ws = Workspace(frozen)
    assert ws.kept(frozen, ws.memories[0]) is None and ws._not_by_address is frozen
    pos = s.initial_positions()[None]
    head, spd = np.zeros((1, 3)), np.full((1, 3), 0.5)
    a, _ = plan(frozen, pos, head, spd, 0.0, ws.memories[0], workspace=ws)
    b, _ = plan(batch, pos, head, spd, 0.0, Memory.initial(batch, head))
    assert np.array_equal(a.velocity, b.velocity) and np.array_equal(a.heading, b.heading)


def test_a_batch_with_other_dtypes_plans_the_slow_way_alike():
    s = make_scenario([(0.0, 0.0), (3.0, 1.0), (6.0, -1.0)])
    g = Guidance.from_scenario(s)
    batch = Batch.pack([g.tasks], g.v_max)
    other = replace(batch, goals=batch.goals.astype(np.float32))
    ws = Workspace(other)
    assert ws.kept(other, ws.memories[0]) is None
    pos, head, spd = s.initial_positions()[None], np.zeros((1, 3)), np.full((1, 3), 0.5)
    a, _ = plan(other, pos, head, spd, 0.0, ws.memories[0], workspace=ws)
    b, _ = plan(batch, pos, head, spd, 0.0, Memory.initial(batch, head))
    assert np.allclose(a.velocity, b.velocity, rtol=0, atol=1e-5)


def test_a_copied_workspace_plans_into_its_own_arrays():
    # The calls' records hold raw addresses: a deep copy (a checkpoint) must not
    # keep them, or its plans would land in the original's buffers.
    s = make_scenario([(0.0, 0.0), (3.0, 1.0), (6.0, -1.0)])
    g = Guidance.from_scenario(s)
    batch = Batch.pack([g.tasks], g.v_max)
    ws = Workspace(batch)
    pos, head, spd = s.initial_positions()[None], np.zeros((1, 3)), np.full((1, 3), 0.5)
    memory = ws.memories[0]
    for _ in range(3):
        first, memory = plan(batch, pos, head, spd, 0.0, memory, workspace=ws)
    expected = first.velocity.copy()
    batch2, ws2, memory2 = copy.deepcopy((batch, ws, memory))
    ws.velocity[:] = 0.0
    got, _ = plan(batch2, pos, head, spd, 0.0, memory2, workspace=ws2)
    assert got.velocity is ws2.velocity and np.array_equal(got.velocity, expected)
    assert not ws.velocity.any()  # the original's buffers untouched
