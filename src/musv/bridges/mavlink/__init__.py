"""MAVLink side of musv: vessels that speak the protocol of ArduPilot Rover.

* :mod:`musv.bridges.mavlink.geo`: the local tangent plane shared by every vessel,
  project frame ``(x, y)`` <-> latitude / longitude.
* :mod:`musv.bridges.mavlink.rover`: ArduPilot Rover's mode numbers and the MAVLink
  constants the vessels use (no pymavlink needed).
* :mod:`musv.bridges.mavlink.faults`: packet loss, latency, a dead link, position noise.
* :mod:`musv.bridges.mavlink.vessel_sim`: one Dolphin-I vessel as ArduPilot Rover in
  GUIDED mode (:class:`~musv.bridges.mavlink.vessel_sim.VesselSim`, pure) and the
  network loop that puts it behind a MAVLink endpoint (``musv vessel-sim``,
  :mod:`musv.cli.vessel_sim`).
* :mod:`musv.bridges.mavlink.live`: the core of ``musv live`` (telemetry table,
  staleness, the guidance on the fleet it sees, clamped commands, the session
  log), socket-free; :mod:`musv.bridges.mavlink.session`, its network loop
  (the command line is :mod:`musv.cli.live`);
  :mod:`musv.bridges.mavlink.address`, MAVLink addresses checked early.

pymavlink is an optional dependency (``pip install musv[live]``); only
:mod:`musv.bridges.mavlink.vessel_sim` imports it at the top, the network loop
and the command lines inside their functions. See ``docs/live.md``.
"""
