"""The closed loop, compiled: guidance, autopilot and vessel model, step by step.

One loop (:mod:`musv.sim.loop`), set up from scenarios by
:mod:`musv.sim.setup`, for a single run (:func:`musv.simulate.simulate`) and
for batches of thousands (:mod:`musv.sim.runs`).
"""
