"""An independent NumPy reference of one guidance step (eqs. 4, 7-17), for checking the engine.

Usage::

    from reference import initial_memory, reference_step

    memory = initial_memory(headings)
    plan, memory = reference_step(scenario, positions, headings, speeds, memory, time=t)

It is written from the paper and ``docs/theory.md`` with matrices and LAPACK
pseudo-inverses, sharing no code with ``musv.engine``, ``musv.tasks``,
``musv.nsb`` or ``musv.geometry``; ``musv.scenario`` supplies its inputs.
"""

from reference.step import ReferenceMemory, ReferencePlan, initial_memory, reference_step

__all__ = ["ReferenceMemory", "ReferencePlan", "initial_memory", "reference_step"]
