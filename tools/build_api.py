"""Build musv's API reference (HTML, with pdoc) from the docstrings of its public modules.

    pip install -e '.[docs]'
    python tools/build_api.py              # into build/api/
    python tools/build_api.py OUT_DIR

Open ``OUT_DIR/index.html``. The public modules are those users import (the
README and docs/ name them) and what they are built from: the list mypy
checks in pyproject.toml, with the mission paths and batches of runs
(``musv.paths``, ``musv.sim.runs``). The command line, the studies, the
output writers and the MAVLink bridge are left out: they are used through
``musv ...``, not imported.

Every warning pdoc gives while reading a module (an ``__all__`` name that
does not resolve, an annotation it cannot read, a module that fails to
import) is printed and makes the build fail, so that CI
(``tests/test_api_reference.py``) keeps the reference whole. One is not the
docs' fault and is let through, counted: pdoc cannot read the string
annotations of a ``typing.NamedTuple``'s generated ``__init__``, whose
namespace is not the module's; the fields themselves are documented.
"""

from __future__ import annotations

import re
import sys
import warnings
from pathlib import Path

#: The modules the reference documents; a package brings its submodules.
PUBLIC_MODULES = (
    "musv.scenario",
    "musv.guidance",
    "musv.fleet",
    "musv.simulate",
    "musv.sim.runs",
    "musv.metrics",
    "musv.log",
    "musv.formations",
    "musv.paths",
    "musv.obstacles",
    "musv.disturbances",
    "musv.geometry",
    "musv.commands",
    "musv.exceptions",
    "musv.testing",
    "musv.tasks",
    "musv.nsb",
    "musv.engine",
    "musv.dynamics",
    "musv.control",
    "musv.safety",
)

# pdoc's message for a NamedTuple's generated __init__ (see the module docstring).
_NAMEDTUPLE_INIT = re.compile(r"Error parsing type annotation .* for [\w.]+\.__init__\. Import of \w+ failed")


def build(out: Path) -> tuple[list[str], int]:
    """Write the reference into ``out``.

    Returns:
        The warnings that fail the build, and how many NamedTuple ``__init__``
        warnings were let through.
    """
    import pdoc
    import pdoc.render

    pdoc.render.configure(docformat="google", footer_text="musv API reference")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pdoc.pdoc(*PUBLIC_MODULES, output_directory=out)
    messages = [str(w.message) for w in caught]
    allowed = [m for m in messages if _NAMEDTUPLE_INIT.match(m)]
    return [m for m in messages if m not in allowed], len(allowed)


def main(argv: list[str]) -> int:
    """Build into ``argv[0]`` (default ``build/api``); 1 if pdoc warned."""
    out = Path(argv[0]) if argv else Path("build/api")
    failures, allowed = build(out)
    for message in failures:
        print(f"build_api: warning: {message}", file=sys.stderr)
    if failures:
        print(f"build_api: {len(failures)} warning(s); the reference in {out} is incomplete",
              file=sys.stderr)
        return 1
    print(f"build_api: {out / 'index.html'} ({len(PUBLIC_MODULES)} modules and their submodules; "
          f"{allowed} NamedTuple __init__ annotations pdoc cannot read)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
