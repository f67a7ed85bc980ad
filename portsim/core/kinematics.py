"""Ackermann AGV kinematics at the rear axle, vectorised over N AGVs.

    x_R' = v cos(theta),  y_R' = v sin(theta),  theta' = omega,  omega = v tan(delta) / L
    front axle: x_F = x_R + L cos(theta),  y_F = y_R + L sin(theta)

A vehicle is moved by the speed and yaw rate it is commanded, after the actuator limits
(`ActuatorLimits`). The pose update integrates constant (v, omega) over the step exactly
(an arc), so straight lines and circles are reproduced to rounding error.

The same update applies to any reference point on the body axis that is driven as a unicycle:
the paper drives the leader's front-axle control point that way (spec section 1).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np


@dataclass(frozen=True)
class ActuatorLimits:
    """Physical bounds of one AGV type (scalars; broadcast over the fleet)."""

    wheelbase_m: float = 5.0  # [m] L
    speed_min_mps: float = 0.0  # [m/s] v_min (Eq. 16); 0 = no reversing
    speed_max_mps: float = 10.0  # [m/s] v_max
    steer_max_rad: float = np.radians(35.0)  # [rad] front-wheel steering limit -> |omega| <= |v| tan(delta_max) / L
    omega_max_radps: float = np.inf  # [rad/s] optional absolute yaw-rate cap (Eq. 17)
    accel_min_mps2: float = -6.0  # [m/s^2] strongest braking
    accel_max_mps2: float = 1.0  # [m/s^2]
    ang_accel_max_radps2: float = 0.25  # [rad/s^2] |omega'| bound (a steering-rate limit)

    def __post_init__(self):
        if not self.wheelbase_m > 0:
            raise ValueError("wheelbase_m must be > 0")
        if not self.speed_min_mps <= self.speed_max_mps:
            raise ValueError("speed_min_mps must be <= speed_max_mps")
        if not self.accel_min_mps2 < 0 < self.accel_max_mps2:
            raise ValueError("need accel_min_mps2 < 0 < accel_max_mps2")
        if not self.ang_accel_max_radps2 > 0:
            raise ValueError("ang_accel_max_radps2 must be > 0")
        if not 0 < self.steer_max_rad < np.pi / 2:
            raise ValueError("steer_max_rad must be in (0, pi/2)")

    @property
    def curvature_max_per_m(self) -> float:
        """Largest path curvature tan(delta_max) / L [1/m]."""
        return float(np.tan(self.steer_max_rad) / self.wheelbase_m)

    @property
    def min_turn_radius_m(self) -> float:
        return 1.0 / self.curvature_max_per_m

    def with_(self, **changes) -> "ActuatorLimits":
        return replace(self, **changes)

    def as_array(self) -> np.ndarray:
        """The limits as a flat float array (layout `LIM_*`): how the control step and the kernel take them."""
        return np.array([self.wheelbase_m, self.speed_min_mps, self.speed_max_mps, self.curvature_max_per_m,
                         self.omega_max_radps, self.accel_min_mps2, self.accel_max_mps2, self.ang_accel_max_radps2])


# layout of `ActuatorLimits.as_array()`
LIM_WHEELBASE, LIM_V_MIN, LIM_V_MAX, LIM_CURVATURE, LIM_OMEGA_MAX, LIM_A_MIN, LIM_A_MAX, LIM_ALPHA = range(8)
N_LIMITS = 8


def limits_array(limits) -> np.ndarray:
    """`ActuatorLimits` or an array already in the `LIM_*` layout -> the array."""
    return limits if isinstance(limits, np.ndarray) else limits.as_array()


@dataclass
class AgvState:
    """Poses and rates of N AGVs at their reference points (arrays of shape (N,))."""

    x_m: np.ndarray
    y_m: np.ndarray
    theta_rad: np.ndarray
    speed_mps: np.ndarray = field(default=None)
    omega_radps: np.ndarray = field(default=None)

    def __post_init__(self):
        self.x_m = np.atleast_1d(np.asarray(self.x_m, dtype=float)).copy()
        self.y_m = np.atleast_1d(np.asarray(self.y_m, dtype=float)).copy()
        self.theta_rad = np.atleast_1d(np.asarray(self.theta_rad, dtype=float)).copy()
        n = self.x_m.shape
        self.speed_mps = np.zeros(n) if self.speed_mps is None else np.broadcast_to(np.asarray(self.speed_mps, float), n).copy()
        self.omega_radps = np.zeros(n) if self.omega_radps is None else np.broadcast_to(np.asarray(self.omega_radps, float), n).copy()

    @classmethod
    def raw(cls, x_m, y_m, theta_rad, speed_mps, omega_radps) -> "AgvState":
        """Wrap arrays of matching shape without copying or checks (hot loops)."""
        obj = cls.__new__(cls)
        obj.x_m, obj.y_m, obj.theta_rad, obj.speed_mps, obj.omega_radps = x_m, y_m, theta_rad, speed_mps, omega_radps
        return obj

    @property
    def n(self) -> int:
        return self.x_m.shape[0]

    def copy(self) -> "AgvState":
        return AgvState(self.x_m, self.y_m, self.theta_rad, self.speed_mps, self.omega_radps)


SINC_SERIES_MAX_H2 = 0.0025  # h^2 below which sin(h)/h is taken from its series (|h| < 0.05)


def integrate_pose(x_m, y_m, theta_rad, speed_mps, omega_radps, dt_s):
    """Exact pose after dt at constant speed and yaw rate (arc; straight line when omega = 0)."""
    half_turn = 0.5 * omega_radps * dt_s
    # chord length of the arc = v dt sin(h) / h, h = omega dt / 2; for |h| < 0.05 (every control
    # step in practice) its series to h^4 is exact to 3e-12 relative and cheaper than sin(h) / h.
    # Chosen per AGV, as the kernel (`portsim.core.kernel._integrate`) does.
    h2 = np.asarray(half_turn * half_turn)
    sinc = 1.0 - h2 * (1.0 / 6.0 - h2 * (1.0 / 120.0))
    if h2.size and np.max(h2) >= SINC_SERIES_MAX_H2:
        wide = h2 >= SINC_SERIES_MAX_H2
        h = np.where(wide, half_turn, 1.0)
        sinc = np.where(wide, np.sin(h) / h, sinc)
    chord = speed_mps * dt_s * sinc
    mid_heading = theta_rad + half_turn
    return (
        x_m + chord * np.cos(mid_heading),
        y_m + chord * np.sin(mid_heading),
        theta_rad + 2.0 * half_turn,
    )


def integrate_plant(x_m, y_m, theta_rad, speed_mps, omega_radps, dt_s, speed_factor=1.0, yaw_factor=1.0, gust_rad=0.0):
    """The true pose after dt from the actuators' speed and yaw rate, disturbed (`portsim.core.noise`):
    the arc of (speed_factor v, yaw_factor w), then the gust's sideways drift: a side force makes
    the tyres run at a drift angle `gust_rad`, a lateral velocity of speed x angle, so the step moves
    speed_factor v gust dt perpendicular to the arc's mid heading (nothing at rest: the tyres hold).
    Undisturbed (1, 1, 0) it is `integrate_pose` to the bit.
    Compiled twin: `portsim.core.kernel._plant`."""
    v, w = speed_factor * speed_mps, yaw_factor * omega_radps
    x, y, th = integrate_pose(x_m, y_m, theta_rad, v, w, dt_s)
    mid = theta_rad + 0.5 * w * dt_s
    side = v * gust_rad * dt_s
    return x - side * np.sin(mid), y + side * np.cos(mid), th


def limit_commands(speed_cmd_mps, omega_cmd_radps, speed_prev_mps, omega_prev_radps, limits, dt_s):
    """Speed and yaw rate an AGV actually reaches in one step from the commanded ones.

    Order: speed clamp (Eq. 16), linear-acceleration limit, then yaw rate: clamp to the
    steering bound at the new speed and the absolute cap (Eq. 17), angular-acceleration limit,
    and finally the steering bound again, since a wheel cannot steer past its stop: when hard
    braking shrinks the bound faster than the angular-acceleration limit allows, the steering
    bound wins (|omega| only ever shrinks in that case). `limits`: `ActuatorLimits` or its array.
    Compiled twin: `portsim.core.kernel._limit`.
    """
    # np.minimum/np.maximum rather than np.clip: same result, a fraction of the call overhead
    mn, mx = np.minimum, np.maximum
    lim = limits_array(limits)
    speed_target = mn(mx(speed_cmd_mps, lim[LIM_V_MIN]), lim[LIM_V_MAX])
    speed = speed_prev_mps + mn(mx(speed_target - speed_prev_mps, lim[LIM_A_MIN] * dt_s), lim[LIM_A_MAX] * dt_s)
    omega_bound = mn(np.abs(speed) * lim[LIM_CURVATURE], lim[LIM_OMEGA_MAX])
    omega_target = mn(mx(omega_cmd_radps, -omega_bound), omega_bound)
    step = lim[LIM_ALPHA] * dt_s
    omega = omega_prev_radps + mn(mx(omega_target - omega_prev_radps, -step), step)
    omega = mn(mx(omega, -omega_bound), omega_bound)
    return speed, omega


def step(state: AgvState, speed_cmd_mps, omega_cmd_radps, limits: ActuatorLimits, dt_s: float, frozen=None) -> AgvState:
    """Advance all AGVs one step. `frozen` (bool array) marks AGVs whose actuators ignore commands."""
    speed, omega = limit_commands(speed_cmd_mps, omega_cmd_radps, state.speed_mps, state.omega_radps, limits, dt_s)
    if frozen is not None:
        speed = np.where(frozen, state.speed_mps, speed)
        omega = np.where(frozen, state.omega_radps, omega)
    x, y, th = integrate_pose(state.x_m, state.y_m, state.theta_rad, speed, omega, dt_s)
    return AgvState.raw(x, y, th, speed, omega)


def front_axle(x_rear_m, y_rear_m, theta_rad, wheelbase_m):
    """Front-axle centre from the rear-axle centre."""
    return x_rear_m + wheelbase_m * np.cos(theta_rad), y_rear_m + wheelbase_m * np.sin(theta_rad)


def rear_axle(x_front_m, y_front_m, theta_rad, wheelbase_m):
    """Rear-axle centre from the front-axle centre."""
    return x_front_m - wheelbase_m * np.cos(theta_rad), y_front_m - wheelbase_m * np.sin(theta_rad)


def steering_angle(speed_mps, omega_radps, wheelbase_m):
    """delta = atan(omega L / v); 0 at standstill."""
    speed = np.asarray(speed_mps, dtype=float)
    safe = np.where(np.abs(speed) > 1e-9, speed, 1.0)
    return np.where(np.abs(speed) > 1e-9, np.arctan(omega_radps * wheelbase_m / safe), 0.0)
