"""How musv compiles its maths: one decorator, :func:`kernel`, for every Numba function.

``kernel`` is :func:`numba.njit` with the options every compiled function of
the package shares:

* ``cache=True``: compiled code is kept on disk beside the sources, so only a
  first run (or a changed source) pays the compile time.
* ``error_model="numpy"``: a float division by zero gives ``inf`` or ``nan``
  as in NumPy instead of raising ``ZeroDivisionError``. Numba's default model
  checks every division and so cannot vectorise a loop that divides; the
  maths here guards its divisions itself (a rank tolerance, a distance floor),
  so no result changes, and the loops over vessels compile to SIMD code.

Use it bare (``@kernel``) or with more options (``@kernel(parallel=True)``,
``@kernel(inline="always")``).

``@kernel(_nrt=False)`` (Numba's flag for compiling without its runtime) marks
the planner's per-block functions, ``plan_range``, the behaviours' dispatch
(``level``, ``prepare``, ``reach``: ``jit_options`` of their overloads) and
the package's behaviours' own, and the preparation of a batch of small
fleets. They allocate nothing and return no array, and without the runtime
Numba emits no reference counting: it otherwise counts a reference up and
down for every array it takes out of a named group, a third of a small
fleet's step (one 5-vessel plan measured 4.2 µs with it, 2.6 µs without),
and two threads counting references to the same arrays slow each other (a
batch of 1000 five-vessel fleets planned on two threads in 605-620 µs with it
in the dispatch, 335-400 µs without: ``benchmarks/batch_phases.py``). The functions they call are compiled
without the runtime too, so none of them may allocate an array (that fails to
compile).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from numba import njit

#: The options of every compiled function (see the module docstring).
OPTIONS: dict[str, Any] = {"cache": True, "error_model": "numpy"}
#: ``jit_options`` of an ``overload`` compiled without Numba's runtime (the module
#: docstring); typed ``Any`` since Numba's stubs do not list this private flag.
NO_RUNTIME: Any = {"_nrt": False}


def kernel(function: Callable[..., Any] | None = None, **options: Any) -> Any:
    """:func:`numba.njit` with :data:`OPTIONS`; ``options`` add to them."""
    if function is not None:
        return njit(**OPTIONS)(function)
    return njit(**OPTIONS, **options)
