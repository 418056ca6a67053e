"""``musv --help`` answers at once: building the parser imports nothing heavy.

Every subcommand is a module of :mod:`musv.cli` that imports its numerical
code only when it runs; these tests keep it so, and keep the few choices the
parser repeats (so as not to import the library) equal to the library's.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from musv.cli import COMMANDS, build_parser

ROOT = Path(__file__).resolve().parents[1]

#: Packages whose import takes a noticeable share of a second (or needs an optional extra).
HEAVY = ("numpy", "matplotlib", "numba", "scipy", "shapely", "dask", "distributed", "pymavlink",
         "PIL", "musv.simulate", "musv.guidance", "musv.engine", "musv.scenario")


@pytest.mark.parametrize("argv", [["--help"], ["--version"], *([name, "--help"] for name in COMMANDS)],
                         ids=lambda argv: " ".join(argv))
def test_help_imports_nothing_heavy(argv):
    code = ("import sys\nfrom musv.cli import main\n"
            f"try:\n    main({argv!r})\nexcept SystemExit as exc:\n    assert exc.code == 0, exc.code\n"
            f"heavy = sorted(m for m in sys.modules if m.startswith({HEAVY!r}))\n"
            "print(heavy)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=ROOT)
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout


def test_the_parser_repeats_the_library_choices():
    from musv.cli import reproduce, run
    from musv.scenario import METHODS
    from musv.studies.paper import GROUPS

    assert tuple(run.METHODS) == tuple(METHODS)
    from musv.scenario.schema import SAFETY_FILTERS

    assert tuple(run.SAFETY_FILTERS) == tuple(SAFETY_FILTERS)
    assert tuple(reproduce.GROUPS) == tuple(GROUPS)


def _subparser(name: str):
    parser = build_parser()
    action = next(a for a in parser._actions if a.dest == "command")
    return action.choices[name]


@pytest.mark.parametrize("name", ["run", "validate", "reproduce", "sensitivity"])
def test_the_main_commands_describe_themselves(name):
    assert len(_subparser(name).description or "") > 80


def test_sensitivity_help_shows_its_default_folder():
    assert "default results/sensitivity/" in _subparser("sensitivity").format_help()
