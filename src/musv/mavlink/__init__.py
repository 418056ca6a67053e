"""Former home of the MAVLink bridge, now :mod:`musv.bridges.mavlink`.

Only :mod:`musv.mavlink.address` is left here, for the scenario loader, which
still imports it from this path; remove this package once nothing does.
"""
