"""Imports go one way: from a stage of the data flow to the same stage or a lower one.

Every module under ``src/musv`` is parsed with ``ast`` (nothing is imported)
and given a stage from :data:`STAGES`; every import it makes, at the top, in a
function or under ``TYPE_CHECKING``, and every string that names a musv
module (the lazy-import tables, e.g. ``musv.cli.COMMANDS``), must go to a
module of the same or a lower stage. The few imports that break the rule
today would be listed, one per line, in :data:`ALLOWED_UPWARD` (none are).

A new module gets the stage of the longest entry of :data:`STAGES` its name
starts with; a new top-level module must be given one.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

#: The stages of the data flow, lowest first: module (or package) -> stage. A
#: package's entry covers its modules unless one has its own entry.
STAGES: dict[str, int] = {
    # 0 base: what everything shares. ``musv`` itself only for ``__version__``.
    "musv": 0,
    "musv.exceptions": 0,
    "musv.compiled": 0,
    "musv.geometry": 0,
    # 1 the world a scenario describes: formation shapes, obstacles, currents and
    #   wind, the fleet's state, the vessel models and their autopilot, and the
    #   scenario's types (which hold vessel parameters and disturbances).
    "musv.formations": 1,
    "musv.obstacles": 1,
    "musv.disturbances": 1,
    "musv.fleet": 1,
    "musv.neighbours": 1,
    "musv.paths": 1,
    "musv.traffic": 1,
    "musv.dynamics": 1,
    "musv.control": 1,
    "musv.scenario.schema": 1,
    # 2 behaviours: the tasks (eqs. 8-17) and their fusion (eq. 4, the speed bound).
    "musv.nsb": 2,
    "musv.tasks": 2,
    #   and the safety filter after the fusion (ORCA half-planes, issue 17), which the engine calls.
    "musv.safety": 2,
    # 3 scenario files read and checked (each behaviour's parameters come from its task).
    "musv.scenario": 3,
    # 4 the compiled guidance engine.
    "musv.engine": 4,
    # 5 one fleet's guidance step and its heading / speed commands (eq. 7).
    "musv.guidance": 5,
    "musv.commands": 5,
    #   and the check of a behaviour against that step (``check_task``), which needs no more.
    "musv.testing": 5,
    # 6 the closed loop, its log and its metrics.
    "musv.simulate": 6,
    "musv.sim": 6,
    "musv.log": 6,
    "musv.metrics": 6,
    "musv.encounters": 6,
    # 7 what a run leaves behind: figures, animation, report, the run folder.
    "musv.output": 7,
    # 8 studies of many runs: the paper, sensitivity, sweeps, priority orders.
    "musv.studies": 8,
    # 9 bridges to the world outside (MAVLink boats).
    "musv.bridges": 9,
    # 10 the command line.
    "musv.cli": 10,
    "musv.__main__": 10,
}

#: Imports that go up a stage today, (importer, imported), one per line, each
#: pending the issue-14 rework of the module that makes it: delete a line once
#: its import is gone (``test_the_allowlist_has_no_stale_entries`` says when).
ALLOWED_UPWARD: set[tuple[str, str]] = set()  # none today


def modules() -> dict[str, Path]:
    """Every module under ``src/musv``: dotted name -> file (a package is its ``__init__``)."""
    out = {}
    for path in sorted((SRC / "musv").rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


MODULES = modules()


def stage_of(name: str) -> int | None:
    """The stage of module ``name``: its longest entry in :data:`STAGES` (``musv`` only for itself)."""
    best = None
    for key in STAGES:
        covers = name == key or (key != "musv" and name.startswith(key + "."))
        if covers and (best is None or len(key) > len(best)):
            best = key
    return None if best is None else STAGES[best]


def imports_of(name: str, source: str, known: set[str] | frozenset[str] = frozenset(MODULES)) -> list[
        tuple[str, int]]:
    """Every musv module that ``source`` (the text of module ``name``) imports: ``(module, line)``.

    ``from a import b`` is an import of ``a.b`` when that is a module, else of
    ``a``; relative imports are resolved; a string constant that is exactly the
    name of a musv module counts as an import of it (lazy-import tables).
    """
    is_package = MODULES.get(name, Path()).name == "__init__.py"
    package = name if is_package else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(a.name, node.lineno) for a in node.names if a.name.split(".")[0] == "musv"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            if module.split(".")[0] != "musv":
                continue
            for alias in node.names:
                sub = f"{module}.{alias.name}"
                found.append((sub if sub in known else module, node.lineno))
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in known:
            found.append((node.value, node.lineno))
    return [(module, line) for module, line in found if module != name]


def upward_imports(name: str, source: str) -> list[str]:
    """The imports of ``source`` (module ``name``) that go to a higher stage, as readable lines."""
    here = stage_of(name)
    out = []
    for module, line in imports_of(name, source):
        there = stage_of(module)
        if there is not None and here is not None and there > here:
            out.append(f"{name} (stage {here}), line {line}: imports {module} (stage {there})")
    return out


def test_every_module_has_a_stage():
    missing = [name for name in MODULES if stage_of(name) is None]
    assert not missing, f"give these modules a stage in STAGES: {missing}"


def test_imports_go_to_the_same_or_a_lower_stage():
    problems = []
    for name, path in MODULES.items():
        for line in upward_imports(name, path.read_text(encoding="utf-8")):
            module = line.rsplit("imports ", 1)[1].split(" ")[0]
            if (name, module) not in ALLOWED_UPWARD:
                problems.append(line)
    assert not problems, ("imports against the data flow (a lower stage must not import a higher "
                          "one; see STAGES):\n  " + "\n  ".join(problems))


def test_the_allowlist_has_no_stale_entries():
    made = {(name, module) for name, path in MODULES.items()
            for module, _ in imports_of(name, path.read_text(encoding="utf-8"))}
    stale = sorted(pair for pair in ALLOWED_UPWARD if pair not in made)
    assert not stale, f"these imports are gone: delete their lines from ALLOWED_UPWARD: {stale}"


@pytest.mark.parametrize("name, source, upward", [
    ("musv.geometry", "from musv.cli import main\n", True),
    ("musv.tasks.target", "def f():\n    import musv.simulate\n", True),  # in a function
    ("musv.output.figures", "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
     "    from musv.studies.paper import GROUPS\n", True),
    ("musv.scenario.load", "from ..output import plots\n", True),  # relative
    ("musv.engine.plan", "LAZY = {'x': 'musv.bridges.mavlink.live'}\n", True),  # a lazy table
    ("musv.cli.run", "from musv.output.run_folder import write_run_folder\n", False),
    ("musv.output.report", "from musv import __version__\nfrom musv.log import SimLog\n", False),
])
def test_the_check_catches_an_upward_import(name, source, upward):
    assert bool(upward_imports(name, source)) is upward
