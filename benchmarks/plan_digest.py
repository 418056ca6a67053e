"""A digest of the engine's plans, to check that a change leaves every result as it was.

Prints one SHA-256 per case, of the exact bytes of what the engine returns:

* one guidance step, then two more with the fleet moved, for random fleets of
  5 and 40 vessels (with the dense diagnostics) and 3000 vessels (on the
  grid), with target reaching, formation and collision avoidance;
* 50 randomised runs of paper condition 1 to arrival (``run_batch``):
  sailing times, closest approaches and formation errors.

Run it at two commits: equal digests mean bit-identical plans. Not a test
(a digest pins the floating-point results of one machine and library set).

Run: ``python benchmarks/plan_digest.py``.
"""

from __future__ import annotations

import hashlib

import numpy as np
from guidance_step import random_fleet, randomised_condition1

from musv.engine import Batch, Memory, plan
from musv.guidance import Guidance
from musv.sim.runs import run_batch


def digest(*arrays: np.ndarray) -> str:
    """SHA-256 of the arrays' bytes, in order."""
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def main() -> None:
    for n in (5, 40, 3000):
        scenario, pos, head, spd = random_fleet(n, seed=3)
        g = Guidance.from_scenario(scenario)
        batch = Batch.pack([g.tasks], g.v_max)
        memory = Memory.initial(batch, head[None])
        arrays = []
        for step in range(3):
            p, memory = plan(batch, pos[None] + step * 0.7, head[None], spd[None], 0.0, memory,
                             diagnostics=n < 100)
            arrays += [p.velocity, p.heading, p.unbounded_velocity]
            if n < 100:
                arrays += [p.scale, p.contribution]
        print(f"fleet of {n:5d}, 3 steps: {digest(*arrays)}")
    s = run_batch(randomised_condition1(50, seed=5))
    print(f"50 randomised runs of condition 1: "
          f"{digest(s.sailing_time_s, s.min_inter_vessel_distance_m, s.formation_rms_error_m)}")


if __name__ == "__main__":
    main()
