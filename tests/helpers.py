"""Small scenario builders for tests."""

from __future__ import annotations

import signal
import subprocess
from dataclasses import replace

from musv.scenario import GuidanceSpec, ObstacleSpec, Scenario, VesselSpec
from musv.tasks import TASK_TYPES


def make_scenario(positions, target=(100.0, 0.0), obstacles=(), method="ansb", v_max=1.5,
                  rule="logical", safe=5.0, projection="successive", bound=None,
                  r_c=40.0, r_f=10.0, size=10.0) -> Scenario:
    params = {
        "target_reaching": TASK_TYPES["target_reaching"].Params(regulation_radius_m=r_c),
        "formation": TASK_TYPES["formation"].Params(threshold_m=r_f),
        "collision_avoidance": TASK_TYPES["collision_avoidance"].Params(
            vessel_safe_distance_m=safe, inter_vessel_rule=rule),
    }
    vmax = v_max if isinstance(v_max, list | tuple) else [v_max] * len(positions)
    s = Scenario(
        name="test",
        vessels=tuple(VesselSpec(f"USV{i + 1}", tuple(map(float, p)), 0.0, float(vm))
                      for i, (p, vm) in enumerate(zip(positions, vmax, strict=True))),
        target=tuple(map(float, target)),
        obstacles=tuple(ObstacleSpec(tuple(map(float, c)), float(r), float(ri))
                        for c, r, ri in obstacles),
        guidance=GuidanceSpec(method=method, projection=projection, speed_bound=bound,
                              params=params),
    )
    return replace(s, formation=replace(s.formation, size=size))


def stop_process(proc: subprocess.Popen) -> None:
    """SIGTERM (a clean stop, as Ctrl-C), then SIGKILL if it has not ended within 10 s."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
