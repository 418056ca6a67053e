"""Study: whether a boat can follow the commands, on the paper's missions and the gallery.

For every run of ``benchmarks/formation_readings.py`` (the paper's kinematic
conditions and nominal cases under both readings of the formation, and the
gallery), prints per vessel what ``musv.metrics`` counts of it: the avoidance
level's on/off switches, the heading-command jumps above 30 degrees between
samples, the rudder reversals beyond +-5 degrees per 100 s (Nomoto model
only), and the watchdog's holds (a vessel short of its goal that over a
minute moved less than 2 m and came no closer). These are the figures issue
16 (avoidance a boat can follow) starts from.

Run: ``python benchmarks/conduct.py``. Not a speed benchmark: every figure is
a property of the runs, the same on every machine.
"""

from __future__ import annotations

from formation_readings import runs

from musv.metrics import compute_metrics, hold_text
from musv.simulate import simulate


def main() -> None:
    """One line per run, then its holds."""
    print("run | reading | avoidance switches | heading jumps > 30 deg | rudder reversals / 100 s | held (s)")
    for label, scenario in runs():
        m = compute_metrics(simulate(scenario))
        rudder = " ".join(f"{r:.1f}" for r in m.rudder_reversals_per_100s) or "-"
        cells = (" ".join(map(str, m.avoidance_switches)), " ".join(map(str, m.heading_jumps)), rudder,
                 " ".join(f"{h:.0f}" for h in m.time_held_s))
        print(" | ".join([label, scenario.guidance.task_set, *cells]), flush=True)
        for hold in m.holds:
            print(f"    {hold_text(hold)}")


if __name__ == "__main__":
    main()
