"""Bridges from the guidance to the world outside.

:mod:`musv.bridges.mavlink`: boats that speak MAVLink as ArduPilot Rover
does, and a simulated one. Nothing is imported here.
"""
