"""Benchmark: ``musv validate`` on a generated fleet of N vessels.

Writes a scenario of ``--vessels`` vessels on a square grid ``--spacing``
metres apart (names V0, V1, ...), a target 50 km ahead and the formation
``--shape`` (a polygon of one ``--spacing`` per vessel round its perimeter,
or a line abreast or column ``--spacing`` apart), then runs
``python -m musv validate`` on it in a child process and prints the child's
wall time and peak resident memory (its ``ru_maxrss``). The child reads the
file, checks every field and assigns the slots: the exact assignment up to
``musv.formations.EXACT_ASSIGNMENT_MAX`` vessels, the grouped one beyond
(docs/scenario-format.md, Slot assignment).

    python benchmarks/large_fleet.py --vessels 10000
    python benchmarks/large_fleet.py --vessels 100000 --shape line_abreast
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def scenario_text(n: int, shape: str, spacing: float) -> str:
    side = math.ceil(math.sqrt(n))
    size = ("spacing_m = " + repr(spacing) if shape in ("line_abreast", "column")
            else f"size_m = {max(20.0, spacing * n / (2 * math.pi)):.1f}")
    lines = ["[scenario]", f'name = "fleet-{n}"', "[mission]", "target_m = [50000.0, 0.0]",
             "[formation]", f'shape = "{shape}"', size]
    for k in range(n):
        lines += ["[[vessel]]", f'name = "V{k}"',
                  f"position_m = [{spacing * (k // side):.1f}, {spacing * (k % side):.1f}]"]
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--vessels", type=int, default=10_000)
    parser.add_argument("--shape", choices=["polygon", "line_abreast", "column"], default="polygon")
    parser.add_argument("--spacing", type=float, default=10.0, help="grid and slot spacing [m]")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"fleet-{args.vessels}.toml"
        path.write_text(scenario_text(args.vessels, args.shape, args.spacing), encoding="utf-8")
        start = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "musv", "validate", str(path)],
                              capture_output=True, text=True, env=os.environ.copy(), check=False)
        wall = time.perf_counter() - start
    peak_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # KiB on Linux
    print((done.stdout or done.stderr).strip().replace(str(path), path.name))
    print(f"{args.vessels} vessels, {args.shape}: musv validate took {wall:.1f} s, "
          f"peak memory {peak_kib / 1024:.0f} MiB, exit {done.returncode}")
    return done.returncode


if __name__ == "__main__":
    sys.exit(main())
