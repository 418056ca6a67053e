"""Threads for large batches: compiled shares that release the GIL, run side by side.

A large batch is planned in two phases, each one compiled function per thread
on its own share (:func:`musv.engine.plan.prepare_share`, then
:func:`~musv.engine.plan.plan_share`). :func:`in_threads` starts a thread for
each share and joins it, about 0.1 ms a thread on the project's machine: for
a call that runs for seconds (a batch of whole runs, :mod:`musv.sim.runs`)
that is nothing, but a step of 10 000 vessels takes about a millisecond.
:class:`ThreadTeam` keeps its threads between calls (a :class:`Workspace
<musv.engine.batch.Workspace>` owns one), handing each call over in about
0.02 ms a thread.
"""

from __future__ import annotations

import os
import threading
import weakref
from typing import Any

import numba
from numba.np.ufunc import parallel as numba_parallel


def thread_count() -> int:
    """Threads for a large batch.

    ``numba.set_num_threads``'s setting once Numba's threading layer is
    running (setting it starts the layer), else ``NUMBA_NUM_THREADS`` (every
    core by default), read without starting the layer (which
    ``numba.get_num_threads`` would: a process that never plans a large batch
    stays free to fork).
    """
    if getattr(numba_parallel, "_is_initialized", False):
        return max(1, numba.get_num_threads())
    return max(1, int(vars(numba.config)["NUMBA_NUM_THREADS"]))


def in_threads(threads: int, share: Any, *args: Any) -> None:
    """``share(t, threads, *args)`` for ``t`` in ``0 .. threads - 1``, each in its own thread.

    The compiled shares release the GIL; the calling thread runs the first.
    The first error raised in any thread is raised again here once all have
    finished.
    """
    if threads == 1:
        share(0, 1, *args)
        return
    errors: list[BaseException] = []

    def run(t: int) -> None:
        try:
            share(t, threads, *args)
        except BaseException as error:  # re-raised in the caller
            errors.append(error)

    others = [threading.Thread(target=run, args=(t,)) for t in range(1, threads)]
    for thread in others:
        thread.start()
    run(0)
    for thread in others:
        thread.join()
    if errors:
        raise errors[0]


class _Crew:
    """What a team's worker threads share (not the team itself, so that the team can be collected)."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.go = [threading.Semaphore(0) for _ in range(size)]  # go[0] unused: the caller is share 0
        self.done = threading.Semaphore(0)
        self.job: tuple | None = None
        self.errors: list[BaseException] = []

    def work(self, t: int) -> None:
        """Worker ``t``: run share ``t`` of every job handed over, until told to stop (no job)."""
        while True:
            self.go[t].acquire()
            job = self.job
            if job is None:
                return
            share, args = job
            try:
                share(t, self.size, *args)
            except BaseException as error:  # re-raised in the caller
                self.errors.append(error)
            finally:
                self.done.release()

    def stop(self) -> None:
        """Let every worker end (called when the team is collected)."""
        self.job = None
        for go in self.go[1:]:
            go.release()


class ThreadTeam:
    """``size - 1`` worker threads kept between calls, and the caller: :func:`in_threads`, started once.

    One team serves one caller at a time. Its threads are daemons, and end
    when the team is collected. A team made in one process is not used in a
    process forked from it (a fork does not copy threads): :meth:`run`
    falls back to :func:`in_threads` there.
    """

    def __init__(self, size: int) -> None:
        """Start ``size - 1`` workers."""
        self.size = size
        self._pid = os.getpid()
        self._crew = crew = _Crew(size)
        for t in range(1, size):
            threading.Thread(target=crew.work, args=(t,), daemon=True, name=f"musv-share-{t}").start()
        weakref.finalize(self, crew.stop)

    def run(self, share: Any, *args: Any) -> None:
        """``share(t, size, *args)`` for every ``t``, the caller running share 0; as :func:`in_threads`."""
        if os.getpid() != self._pid:
            in_threads(self.size, share, *args)
            return
        crew = self._crew
        crew.errors.clear()
        crew.job = (share, args)
        for go in crew.go[1:]:
            go.release()
        try:
            share(0, self.size, *args)
        except BaseException as error:
            crew.errors.append(error)
        finally:
            for _ in range(self.size - 1):
                crew.done.acquire()
            crew.job = None
        if crew.errors:
            raise crew.errors[0]
