"""The Dolphin-I response model of eq. 6.

Nonlinear first-order Nomoto steering and an algebraic voltage-to-speed map.

Eq. 6::

    x' = u cos(psi)      y' = u sin(psi)      psi' = r
    r' = (K delta - r - alpha r^3) / T
    u  = k1 n^2 + k2 n + k3            (n: propeller voltage [V])

Units. The paper's K, T, alpha reproduce its own figures (8 m minimum turning
radius, about 1 m/s top speed) only when r and delta are read in degrees (deg/s,
deg) with a 35 deg rudder stop: r + 0.009 r^3 = 0.287 * 35 gives r = 7.0 deg/s,
a radius of 8.7 m at full speed; read in rad/s the cubic term is negligible and
the radius 6.0 m (``python -m musv.dynamics.validation`` prints both). The code
works in radians throughout, so alpha is converted once
(:attr:`NomotoParams.alpha_rad`); K [1/s] and T [s] are the same in both
readings.

States ``("x", "y", "psi", "r")`` [m, m, rad, rad/s], commands
``("rudder", "voltage")`` [rad, V]. A positive rudder angle turns the vessel
toward positive heading (to starboard), since K > 0. ``psi`` in the state is
continuous (not wrapped) so that it integrates smoothly;
:meth:`NomotoModel.outputs` reports it wrapped.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from musv.compiled import kernel
from musv.dynamics.base import VesselOutputs, as_parameter, check_step, fleet_arrays
from musv.exceptions import ModelParameterError
from musv.geometry import FloatArray, wrap_angle

#: Degrees per radian: r_deg = r_rad * DEG_PER_RAD.
DEG_PER_RAD = 180.0 / math.pi

Param = float | FloatArray


@dataclass(frozen=True)
class NomotoParams:
    """Parameters of eq. 6 and the actuator limits; defaults are Dolphin-I.

    Each field is a float (one vessel, or the same for every vessel) or an
    (N,) array with one value per vessel (see :func:`stack_params`). Stacked
    parameters hold arrays: compare them with numpy, not ``==``.

    Raises:
        ModelParameterError: a value is NaN, out of its range, or the voltage
            range gives no usable speed map; the message names the field and
            the expected range.
    """

    #: Rudder gain [1/s] ((deg/s)/deg = (rad/s)/rad); eq. 6, Dolphin-I value of IV.D.
    K: Param = 0.287
    #: Yaw time constant [s]; eq. 6, IV.D.
    T: Param = 0.410
    #: Cubic yaw damping [s^2/deg^2], as identified in degrees; eq. 6, IV.D. See alpha_rad.
    alpha: Param = 0.009
    #: Speed-map coefficients of eq. 6: u = k1 n^2 + k2 n + k3; IV.D.
    k1: Param = -0.006  # [m/s/V^2]
    k2: Param = 0.159  # [m/s/V]
    k3: Param = 0.004  # [m/s], speed at 0 V
    #: Rudder stop [rad]. Not given by the paper: 35 deg is the usual rudder stop
    #: and, with the degree reading of K and alpha, gives its 8 m turning radius.
    rudder_limit: Param = math.radians(35.0)
    #: Rudder rate limit [rad/s]; eq. 6 has an ideal rudder, so none by default.
    rudder_rate_limit: Param = math.inf
    #: Voltage range [V]: the propeller does not reverse, and above the peak of
    #: the speed map, k2 / (2 |k1|) = 13.25 V, more voltage gives less speed.
    voltage_min: Param = 0.0
    voltage_max: Param = 13.25

    def __post_init__(self) -> None:
        """Store each field as a float or a read-only array, and check them in order."""
        for f in fields(self):
            object.__setattr__(self, f.name, as_parameter(getattr(self, f.name)))
        v = {f.name: np.asarray(getattr(self, f.name)) for f in fields(self)}
        for name, a in v.items():
            if a.ndim > 1:
                raise ModelParameterError(
                    f"{name}: expected a number or an (N,) array, got shape {a.shape}"
                )
            if np.any(np.isnan(a)):
                raise ModelParameterError(f"{name}: expected a number, got NaN ({_show(a)})")
        try:
            np.broadcast_shapes(*(a.shape for a in v.values()))
        except ValueError:
            shapes = {name: a.shape for name, a in v.items() if a.ndim}
            raise ModelParameterError(
                f"per-vessel parameters must share one length N, got {shapes}"
            ) from None

        def require(name: str, ok: ArrayLike, expected: str | Callable[[], str]) -> None:
            # ``expected`` may be a function, so that a message that formats arrays is
            # only written when it is raised (a batch of runs checks thousands of these).
            if not np.all(ok):
                text = expected() if callable(expected) else expected
                raise ModelParameterError(f"{name}: expected {text}, got {_show(v[name])}")

        # Checked in order, so each check may rely on the ones before it.
        finite = {name: np.isfinite(a) for name, a in v.items()}
        require("K", finite["K"] & (v["K"] > 0), "a finite value > 0 [1/s]")
        require("T", finite["T"] & (v["T"] > 0), "a finite value > 0 [s]")
        require("alpha", finite["alpha"] & (v["alpha"] >= 0), "a finite value >= 0 [s^2/deg^2]")
        require("k1", finite["k1"], "a finite value [m/s/V^2]")
        # k2 > 0: the speed rises with voltage from 0 V, which the inverse map
        # (the speed controller's feedforward) relies on.
        require("k2", finite["k2"] & (v["k2"] > 0), "a finite value > 0 [m/s/V]")
        require("k3", finite["k3"], "a finite value [m/s]")
        limit = v["rudder_limit"]
        require("rudder_limit", (limit > 0) & (limit <= math.pi / 2), "in (0, pi/2] [rad]")
        require("rudder_rate_limit", v["rudder_rate_limit"] > 0, "> 0 [rad/s] (inf: no limit)")
        n_min, n_max = v["voltage_min"], v["voltage_max"]
        require("voltage_min", finite["voltage_min"] & (n_min >= 0), "a finite value >= 0 [V]")
        require("voltage_max", finite["voltage_max"] & (n_max > n_min), "finite, > voltage_min [V]")
        # The map must rise over the whole range, so that it has one inverse and
        # the speed loop one sign; the relative tolerance admits the exact peak.
        k1, k2 = v["k1"], v["k2"]
        peak = np.divide(-k2, 2.0 * k1, out=np.full(k1.shape, np.inf), where=k1 < 0)
        require(
            "voltage_max",
            2.0 * k1 * n_max + k2 >= -1e-9 * k2,
            lambda: f"<= {_show(peak)} V, the peak k2 / (2 |k1|) of the speed map "
            "(beyond it more voltage gives less speed)",
        )
        top = speed_map(self, n_max)
        require(
            "voltage_max",
            top > 0,
            lambda: "a range [voltage_min, voltage_max] over which u = k1 n^2 + k2 n + k3 gives "
            f"forward speed (its maximum there is {_show(top)} m/s)",
        )

    @property
    def alpha_rad(self) -> Param:
        """Cubic yaw damping in radian units [s^2/rad^2].

        With r_deg = r_rad * 180/pi, dividing the degree form of eq. 6 by
        180/pi gives alpha_rad = alpha * (180/pi)^2 (= 29.5 for Dolphin-I).
        """
        return self.alpha * DEG_PER_RAD**2

    @property
    def max_speed(self) -> Param:
        """Highest speed of the map over the voltage range [m/s], reached at ``voltage_max``."""
        return speed_map(self, self.voltage_max)


def stack_params(params: Sequence[NomotoParams]) -> NomotoParams:
    """Parameters of a heterogeneous fleet: vessel ``i`` takes ``params[i]``.

    Returns:
        One :class:`NomotoParams` whose fields are (N,) arrays.
    """
    if not params:
        raise ModelParameterError("params: expected at least one vessel's parameters")
    return NomotoParams(
        **{
            f.name: np.array([getattr(p, f.name) for p in params], dtype=float)
            for f in fields(NomotoParams)
        }
    )


def speed_map(params: NomotoParams, voltage: ArrayLike) -> FloatArray:
    """Speed of eq. 6, ``u = k1 n^2 + k2 n + k3`` [m/s] (no clipping).

    Args:
        params: scalar or stacked parameters.
        voltage: propeller voltage [V], (N,) or broadcastable with the parameters.
    """
    n = np.asarray(voltage, dtype=float)
    return (params.k1 * n + params.k2) * n + params.k3


def voltage_for_speed(params: NomotoParams, speed: ArrayLike) -> FloatArray:
    """Inverse of the speed map on its rising branch [V].

    Speeds outside what the voltage range reaches are clipped to it, so the
    result always lies in ``[voltage_min, voltage_max]``.

    Args:
        params: scalar or stacked parameters.
        speed: desired speed [m/s], (N,) or broadcastable with the parameters.
    """
    u = np.clip(
        np.asarray(speed, dtype=float), speed_map(params, params.voltage_min), params.max_speed
    )
    c = u - params.k3
    # Root of k1 n^2 + k2 n - c = 0 written as 2c / (k2 + sqrt(k2^2 + 4 k1 c)):
    # no cancellation as k1 -> 0, and k2 > 0 keeps the denominator positive.
    disc = np.maximum(params.k2**2 + 4.0 * params.k1 * c, 0.0)
    n = 2.0 * c / (params.k2 + np.sqrt(disc))
    return np.clip(n, params.voltage_min, params.voltage_max)


def steady_yaw_rate(params: NomotoParams, rudder: ArrayLike) -> FloatArray:
    """Steady yaw rate at a constant rudder angle: the root of ``alpha r^3 + r = K delta`` [rad/s].

    The cubic (r' = 0 in eq. 6) has one real root because alpha >= 0. It is
    solved in closed form (hyperbolic Cardano), written so that alpha cancels
    and the result tends to ``K delta`` as alpha -> 0 without loss of accuracy.

    Args:
        params: scalar or stacked parameters.
        rudder: rudder angle [rad], (N,) or broadcastable with the parameters.
    """
    k_delta = params.K * np.asarray(rudder, dtype=float)
    s = np.sqrt(3.0 * np.asarray(params.alpha_rad, dtype=float))
    s_safe = np.where(s > 0, s, 1.0)
    cubic_root = 2.0 / s_safe * np.sinh(np.arcsinh(1.5 * k_delta * s_safe) / 3.0)
    return np.where(s > 0, cubic_root, k_delta)


def turning_radius(params: NomotoParams, rudder: ArrayLike, voltage: ArrayLike) -> FloatArray:
    """Radius of the steady turning circle [m]; ``inf`` for zero rudder.

    Args:
        params: scalar or stacked parameters.
        rudder: rudder angle [rad], clipped to the rudder limit.
        voltage: propeller voltage [V], clipped to the voltage range.
    """
    r = np.abs(steady_yaw_rate(params, np.clip(rudder, -params.rudder_limit, params.rudder_limit)))
    u = np.abs(speed_map(params, np.clip(voltage, params.voltage_min, params.voltage_max)))
    r, u = np.broadcast_arrays(r, u)
    return np.divide(u, r, out=np.full(r.shape, np.inf), where=r > 0)


@dataclass(frozen=True)
class NomotoModel:
    """Fleet model of eq. 6, vectorised over N vessels (a :class:`~musv.dynamics.base.VesselModel`).

    Attributes:
        params: scalar parameters (the same for every vessel) or stacked
            (N,) parameters from :func:`stack_params`.
    """

    params: NomotoParams = field(default_factory=NomotoParams)

    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "psi", "r")
    command_names: ClassVar[tuple[str, ...]] = ("rudder", "voltage")

    def initial_state(
        self, positions: ArrayLike, headings: ArrayLike, speeds: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """Straight course, zero yaw rate, rudder amidships, voltage for ``speeds``.

        Args:
            positions: (N, 2) [m].
            headings: (N,) [rad].
            speeds: (N,) [m/s]; clipped to the speed map's range over the
                voltage range (at 0 V Dolphin-I still makes k3 = 4 mm/s).

        Returns:
            ``(x0, u0)``: state (N, 4) and applied command (N, 2).
        """
        p, psi, u = fleet_arrays(positions, headings, speeds)
        zeros = np.zeros_like(psi)
        x0 = np.column_stack([p, psi, zeros])
        u0 = np.column_stack([zeros, voltage_for_speed(self.params, u) + zeros])
        return x0, u0

    def derivative(self, t: float, x: FloatArray, u: FloatArray) -> FloatArray:
        """Right-hand side of eq. 6 in radians.

        Args:
            t: time [s] (the model is time-invariant).
            x: state (N, 4) ``(x [m], y [m], psi [rad], r [rad/s])``.
            u: command (N, 2) ``(rudder [rad], voltage [V])``; amplitude-limited here.

        Returns:
            dx/dt (N, 4).
        """
        rudder, voltage = self._clip(u)
        p = self.params
        psi, r = x[:, 2], x[:, 3]
        speed = speed_map(p, voltage)
        r_dot = (p.K * rudder - r - p.alpha_rad * r**3) / p.T
        return np.column_stack([speed * np.cos(psi), speed * np.sin(psi), r, r_dot])

    def saturate(self, command: ArrayLike, previous: FloatArray, dt: float) -> FloatArray:
        """Rudder rate limit against ``previous``, then rudder stop and voltage range.

        Args:
            command: requested (N, 2) ``(rudder [rad], voltage [V])``.
            previous: command applied over the last step (N, 2).
            dt: control step [s].

        Returns:
            Applied command (N, 2).
        """
        check_step(dt)
        c = np.asarray(command, dtype=float)
        max_change = self.params.rudder_rate_limit * dt
        prev_rudder = previous[:, 0]
        rudder = np.clip(c[:, 0], prev_rudder - max_change, prev_rudder + max_change)
        return np.column_stack(self._clip(np.column_stack([rudder, c[:, 1]])))

    def outputs(self, x: FloatArray, u: FloatArray) -> VesselOutputs:
        """Position, wrapped heading, speed of the applied voltage, yaw rate.

        Args:
            x: state (N, 4).
            u: applied command (N, 2).
        """
        _, voltage = self._clip(u)
        return VesselOutputs(
            position=x[:, :2].copy(),
            heading=wrap_angle(x[:, 2]),
            speed=speed_map(self.params, voltage),
            yaw_rate=x[:, 3].copy(),
        )

    def _clip(self, u: ArrayLike) -> tuple[FloatArray, FloatArray]:
        c = np.asarray(u, dtype=float)
        p = self.params
        rudder = np.clip(c[:, 0], -p.rudder_limit, p.rudder_limit)
        return rudder, np.clip(c[:, 1], p.voltage_min, p.voltage_max)


# ---------------------------------------------------------------- compiled, one vessel
#
# The closed loop (:mod:`musv.sim.loop`) steps eq. 6 vessel by vessel in compiled
# code, from a table of each vessel's parameters, one row per vessel. The
# functions below are the NumPy ones above written for one vessel, with the same
# arithmetic in the same order (tests/test_sim_loop.py compares them).

#: Columns of :func:`params_table`, in order.
TABLE_COLUMNS = ("K", "T", "alpha_rad", "k1", "k2", "k3", "rudder_limit", "rudder_rate_limit",
                 "voltage_min", "voltage_max")
K_, T_, ALPHA, K1, K2, K3, RUDDER_LIMIT, RUDDER_RATE, V_MIN, V_MAX = range(len(TABLE_COLUMNS))


def params_table(params: NomotoParams, n_vessels: int) -> FloatArray:
    """(N, len(TABLE_COLUMNS)) each vessel's parameters, for the compiled loop."""
    return np.ascontiguousarray(np.column_stack(
        [np.broadcast_to(np.asarray(getattr(params, name), dtype=float), (n_vessels,))
         for name in TABLE_COLUMNS]))


@kernel(inline="always")
def speed_of_voltage(p: np.ndarray, voltage: float) -> float:
    """:func:`speed_map` of one vessel (``p``: its row of :func:`params_table`).

    The voltage is clipped to its range first, as :meth:`NomotoModel.outputs`
    and ``derivative`` do.
    """
    n = min(max(voltage, p[V_MIN]), p[V_MAX])
    return (p[K1] * n + p[K2]) * n + p[K3]


@kernel(inline="always")
def voltage_of_speed(p: np.ndarray, speed: float) -> float:
    """:func:`voltage_for_speed` of one vessel."""
    lo = (p[K1] * p[V_MIN] + p[K2]) * p[V_MIN] + p[K3]
    hi = (p[K1] * p[V_MAX] + p[K2]) * p[V_MAX] + p[K3]
    u = min(max(speed, lo), hi)
    c = u - p[K3]
    disc = max(p[K2] * p[K2] + 4.0 * p[K1] * c, 0.0)
    n = 2.0 * c / (p[K2] + math.sqrt(disc))
    return min(max(n, p[V_MIN]), p[V_MAX])


@kernel(inline="always")
def yaw_acceleration(p: np.ndarray, r: float, rudder: float) -> float:
    """``r'`` of eq. 6 [rad/s^2] at yaw rate ``r`` [rad/s], as :meth:`NomotoModel.derivative`.

    The rudder angle [rad] is clipped to the rudder stop first.
    """
    delta = min(max(rudder, -p[RUDDER_LIMIT]), p[RUDDER_LIMIT])
    return (p[K_] * delta - r - p[ALPHA] * math.pow(r, 3.0)) / p[T_]


@kernel(inline="always")
def saturate_one(p: np.ndarray, rudder: float, voltage: float, previous_rudder: float,
                 dt: float) -> tuple[float, float]:
    """:meth:`NomotoModel.saturate` of one vessel.

    The rudder rate limit against the rudder applied last, then the rudder
    stop and the voltage range.
    """
    change = p[RUDDER_RATE] * dt
    delta = min(max(rudder, previous_rudder - change), previous_rudder + change)
    delta = min(max(delta, -p[RUDDER_LIMIT]), p[RUDDER_LIMIT])
    return delta, min(max(voltage, p[V_MIN]), p[V_MAX])


def _show(value: ArrayLike) -> str:
    a = np.asarray(value, dtype=float)
    return f"{float(a):.6g}" if a.ndim == 0 else np.array2string(a, precision=6)
