"""``musv.engine.threads.ThreadTeam``: every share runs once per call, errors come back, threads end."""

from __future__ import annotations

import gc
import threading
import time
import weakref

import pytest

from musv.engine.threads import ThreadTeam, in_threads


def collect(seen):
    def share(t, size, tag):
        seen.append((t, size, tag, threading.get_ident()))
    return share


@pytest.mark.parametrize("size", [1, 2, 3])
def test_every_share_runs_once_per_call_in_its_own_thread(size):
    team = ThreadTeam(size)
    for call in range(3):
        seen = []
        team.run(collect(seen), call)
        assert sorted(t for t, *_ in seen) == list(range(size))
        assert {(s, tag) for _, s, tag, _ in seen} == {(size, call)}
        assert len({ident for *_, ident in seen}) == size
        assert [ident for t, *_, ident in seen if t == 0] == [threading.get_ident()]


def test_an_error_in_a_share_is_raised_after_all_have_finished():
    team = ThreadTeam(2)
    done = []

    def share(t, size):
        if t == 1:
            raise ValueError("share 1 failed")
        time.sleep(0.01)
        done.append(t)

    with pytest.raises(ValueError, match="share 1 failed"):
        team.run(share)
    assert done == [0]
    seen = []
    team.run(collect(seen), "again")  # the team still works
    assert len(seen) == 2


def test_in_threads_does_what_a_team_does():
    seen = []
    in_threads(2, collect(seen), "x")
    assert sorted(t for t, *_ in seen) == [0, 1]


def test_a_collected_team_lets_its_threads_end():
    before = {t.ident for t in threading.enumerate()}
    team = ThreadTeam(3)
    mine = [t for t in threading.enumerate() if t.ident not in before]
    assert len(mine) == 2
    ref = weakref.ref(team)
    del team
    gc.collect()
    assert ref() is None
    for t in mine:
        t.join(timeout=10)
        assert not t.is_alive()
