"""The barycentre and formation-shape tasks at the level of the whole fleet, in plain NumPy.

Written from the classic NSB formation (Arrichiello, Chiaverini and Fossen,
2006) as ``docs/theory.md`` states it, with the fleet's stacked positions
``p`` (2N): the barycentre ``sigma_b = c = J_b p`` with ``J_b = (1/N) 1^T (x)
I_2`` (2 x 2N), desired value the target; the shape ``sigma_f = J_f p`` with
``J_f = (I_N - 11^T / N) (x) I_2`` (2N x 2N), desired value the slot offsets.
Eq. 8 of each, ``v = J^+ Lambda (sigma_d - sigma)``, with ``J^+`` from the
SVD of the full matrices (:func:`reference.linalg.pinv`), and the successive
NSB of the two, shape first: ``v = v_f + N_f s v_b``, ``N_f = I - J_f^+ J_f``.

The gains: NSB constants; ANSB eq. 10 on ``|p_t - c|`` with the fleet's
slowest ``v_max`` (the barycentre) and eq. 16 on each vessel's slot error
(``Lambda`` holds each vessel's gain twice on its diagonal). The bound's
budget, shape first: ``s`` is the largest value in ``[0, 1]`` for which every
vessel's ``|v_f,i + s v_b| <= v_max,i``, found here by bisection on that
condition (not by the root of a quadratic, as the engine finds it).

Nothing here imports the engine, the tasks or the fusion.
"""

from __future__ import annotations

import numpy as np

from reference.linalg import pinv


def jacobians(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(J_b, J_f)`` of a fleet of ``n``: (2, 2n) and (2n, 2n)."""
    j_b = np.kron(np.ones((1, n)) / n, np.eye(2))
    j_f = np.kron(np.eye(n) - np.ones((n, n)) / n, np.eye(2))
    return j_b, j_f


def soft_saturation(v_max: np.ndarray | float, e: np.ndarray | float, r: float) -> np.ndarray:
    """Eqs. 10 and 16: ``v_max / sqrt(e^2 + r^2)``."""
    return np.asarray(v_max / np.sqrt(np.square(e) + r * r), dtype=float)


def gains(method: str, target_params: dict, shape_params: dict, distance: float,
          slot_errors: np.ndarray, v_max: np.ndarray) -> tuple[float, np.ndarray]:
    """``(lambda_b, lambda_i)``: the barycentre's gain and each vessel's shape gain (N,)."""
    if method == "nsb":
        return float(target_params["gain_per_s"]), np.full(len(v_max), float(shape_params["gain_per_s"]))
    lam_b = float(soft_saturation(np.min(v_max), distance, target_params["regulation_radius_m"]))
    lam_f = soft_saturation(v_max, np.linalg.norm(slot_errors, axis=1), shape_params["threshold_m"])
    return lam_b, lam_f


def fleet_factor(v_f: np.ndarray, v_b: np.ndarray, v_max: np.ndarray, steps: int = 200) -> float:
    """The largest ``s`` in [0, 1] with ``|v_f,i + s v_b| <= v_max,i`` for every vessel (bisection).

    0 if some vessel's shape velocity alone takes its whole ``v_max``.
    """
    def fits(s: float) -> bool:
        return bool(np.all(np.linalg.norm(v_f + s * v_b, axis=1) <= v_max))

    if np.any(np.linalg.norm(v_f, axis=1) >= v_max):
        return 0.0
    if fits(1.0):
        return 1.0
    lo, hi = 0.0, 1.0
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    return lo


def plan(method: str, bounded: bool, positions: np.ndarray, offsets: np.ndarray, target: np.ndarray,
         v_max: np.ndarray, target_params: dict, shape_params: dict) -> dict[str, np.ndarray | float]:
    """The two tasks' velocities and their fusion for a fleet with no other task acting.

    Returns:
        ``shape`` (N, 2) ``v_f``; ``centre`` (N, 2) ``v_b`` (before the
        bound's factor); ``factor`` ``s``; ``velocity`` (N, 2) the plan.
    """
    n = len(positions)
    j_b, j_f = jacobians(n)
    p = positions.reshape(-1)
    sigma_b, sigma_f = j_b @ p, j_f @ p
    e_b = np.asarray(target, dtype=float) - sigma_b
    e_f = np.asarray(offsets, dtype=float).reshape(-1) - sigma_f
    lam_b, lam_f = gains(method, target_params, shape_params, float(np.linalg.norm(e_b)),
                         e_f.reshape(n, 2), v_max)
    v_b = pinv(j_b) @ (lam_b * e_b)
    v_f = pinv(j_f) @ (np.repeat(lam_f, 2) * e_f)
    v_f2, v_b2 = v_f.reshape(n, 2), v_b.reshape(n, 2)
    s = fleet_factor(v_f2, v_b2, v_max) if bounded else 1.0
    null_f = np.eye(2 * n) - pinv(j_f) @ j_f
    v = (v_f + null_f @ (s * v_b)).reshape(n, 2)
    if bounded:
        # A vessel whose shape velocity alone is beyond its v_max (s is 0 then):
        # the shape, first in its budget, scaled to v_max.
        speed = np.linalg.norm(v_f2, axis=1)
        over = speed >= v_max
        v[over] = v_f2[over] * (v_max[over] / speed[over])[:, None]
    return {"shape": v_f2, "centre": v_b2, "factor": s, "velocity": v}
