"""Tracking controllers behind one interface: the paper's SMC (Con1) and incremental PID (Con2).

Every controller maps the tracking error of N AGVs against their references to commanded
(speed, yaw rate); the actuator limits are applied afterwards by `portsim.kinematics`.
A controller never sees poses or SUMO, so the supervisor and the SUMO bridge do not care which
one runs.

Paper symbols (Zhang et al. 2025, Sec. 4), mapped once:

    x_e, y_e, theta_e    -> TrackingError.x_e, .y_e, .theta_e (body frame, Eq. 9)
    v_vf, omega_vf       -> speed_ref_mps, omega_ref_radps (the reference's rates)
    v_f, omega_f         -> the returned speed_cmd_mps, omega_cmd_radps
    s1, s2               -> sliding surfaces: s1 = theta_e + atan(v_vf y_e), s2 = x_e (Eq. 11)
    eps_i, xi_i, k_i     -> SmcGains.eps1/eps2, .xi1/.xi2, .k1/.k2 of the reaching law
                            s_i' = -eps_i s_i / (|s_i| + xi_i) - k_i s_i (Eq. 13)
    Kp, Ki, Kd (v, omega)-> PidGains.kp_long/ki_long/kd_long and kp_lat/ki_lat/kd_lat (Con2)
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Protocol

import numpy as np

from portsim.formation import TrackingError


class TrackingController(Protocol):
    name: str

    def reset(self, n_agents: int) -> None: ...

    def command(self, err: TrackingError, speed_ref_mps, omega_ref_radps, dt_s: float) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class SmcGains:
    eps1: float = 0.001
    eps2: float = 0.001
    xi1: float = 0.1
    xi2: float = 0.1
    k1: float = 15.0
    k2: float = 4.5

    def __post_init__(self):
        for f in fields(self):
            if not getattr(self, f.name) > 0:
                raise ValueError(f"SMC gain {f.name} must be > 0")


def sliding_surfaces(err: TrackingError, speed_ref_mps):
    """(s1, s2) of Eq. 11."""
    return err.theta_e + np.arctan(speed_ref_mps * err.y_e), err.x_e


def lyapunov(err: TrackingError, speed_ref_mps):
    """V = (s1^2 + s2^2) / 2 (Eq. 18)."""
    s1, s2 = sliding_surfaces(err, speed_ref_mps)
    return 0.5 * (s1 * s1 + s2 * s2)


class SlidingModeController:
    """The paper's SMC (Con1), spec section 4.

        a       = v_vf / (1 + (v_vf y_e)^2)
        omega_f = (omega_vf + a v_vf sin(theta_e) + eps1 s1/(|s1|+xi1) + k1 s1) / (1 + a x_e)
        v_f     = y_e omega_f + v_vf cos(theta_e) + eps2 s2/(|s2|+xi2) + k2 s2

    With these, s' equals the reaching law exactly while no limit is active (v_vf' neglected).
    The one addition: the denominator 1 + a x_e changes sign when the AGV is ahead of its
    reference by more than 1/a (x_e < -1/a), where the law would reverse its steering. It is
    floored at `denominator_floor` (0.1) so the yaw command keeps its sign; the paper does not
    say what it did there.
    """

    name = "smc"

    def __init__(self, gains: SmcGains | None = None, denominator_floor: float = 0.1):
        self.gains = gains or SmcGains()
        self.denominator_floor = denominator_floor

    def reset(self, n_agents: int) -> None:
        pass  # stateless

    def command(self, err: TrackingError, speed_ref_mps, omega_ref_radps, dt_s: float = 0.0):
        g = self.gains
        s1, s2 = sliding_surfaces(err, speed_ref_mps)
        a = speed_ref_mps / (1.0 + (speed_ref_mps * err.y_e) ** 2)
        denominator = np.maximum(1.0 + a * err.x_e, self.denominator_floor)
        omega_cmd = (omega_ref_radps + a * speed_ref_mps * np.sin(err.theta_e) + g.eps1 * s1 / (np.abs(s1) + g.xi1) + g.k1 * s1) / denominator
        speed_cmd = err.y_e * omega_cmd + speed_ref_mps * np.cos(err.theta_e) + g.eps2 * s2 / (np.abs(s2) + g.xi2) + g.k2 * s2
        return speed_cmd, omega_cmd


@dataclass(frozen=True)
class PidGains:
    kp_long: float = 1.26
    ki_long: float = 0.65
    kd_long: float = 0.02
    kp_lat: float = 0.95
    ki_lat: float = 0.13
    kd_lat: float = 0.01
    preview_m: float = 5.0  # [m] look-ahead of the lateral loop's error point (one wheelbase)

    def __post_init__(self):
        for f in fields(self):
            if getattr(self, f.name) < 0:
                raise ValueError(f"PID gain {f.name} must be >= 0")


class IncrementalPidController:
    """Con2: two decoupled incremental (velocity-form) PID loops, the paper's gains.

        u_k = u_{k-1} + Kp (e_k - e_{k-1}) + Ki T e_k + (Kd / T) (e_k - 2 e_{k-1} + e_{k-2})

    Longitudinal loop: e = x_e (the along-track gap to the reference), output added to the
    reference speed: v_f = v_vf + u_v.
    Lateral loop: e = y_e + d sin(theta_e), the lateral error of a point d = `preview_m` ahead of
    the control point; output added to the reference yaw rate: omega_f = omega_vf + u_omega.
    The paper names the loops (longitudinal / lateral) but not their errors; a lateral loop on y_e
    alone has no heading term and, at these gains, no damping (y_e'' = -v Kp y_e), so the usual
    guidance choice of a preview point is used. Kd and Ki are per second (T = control period).
    """

    name = "pid"

    def __init__(self, gains: PidGains | None = None):
        self.gains = gains or PidGains()
        self.reset(1)

    def reset(self, n_agents: int) -> None:
        z = np.zeros(n_agents)
        self._u_v, self._u_w = z.copy(), z.copy()
        self._e_v = [z.copy(), z.copy()]  # e_{k-1}, e_{k-2}
        self._e_w = [z.copy(), z.copy()]
        self._primed = False

    @staticmethod
    def _increment(e, hist, kp, ki, kd, dt_s):
        e1, e2 = hist
        return kp * (e - e1) + ki * dt_s * e + (kd / dt_s) * (e - 2.0 * e1 + e2)

    def command(self, err: TrackingError, speed_ref_mps, omega_ref_radps, dt_s: float):
        g = self.gains
        e_v = np.asarray(err.x_e, dtype=float)
        e_w = err.y_e + g.preview_m * np.sin(err.theta_e)
        if not self._primed:  # no derivative kick from the zero history at start
            self._e_v = [e_v.copy(), e_v.copy()]
            self._e_w = [e_w.copy(), e_w.copy()]
            self._u_v = (g.kp_long + g.ki_long * dt_s) * e_v
            self._u_w = (g.kp_lat + g.ki_lat * dt_s) * e_w
            self._primed = True
        else:
            self._u_v = self._u_v + self._increment(e_v, self._e_v, g.kp_long, g.ki_long, g.kd_long, dt_s)
            self._u_w = self._u_w + self._increment(e_w, self._e_w, g.kp_lat, g.ki_lat, g.kd_lat, dt_s)
            self._e_v = [e_v.copy(), self._e_v[0]]
            self._e_w = [e_w.copy(), self._e_w[0]]
        return speed_ref_mps + self._u_v, omega_ref_radps + self._u_w


def make_controller(name: str, gains: dict | None = None, limits=None) -> TrackingController:
    """Controller by scenario name. `limits` (ActuatorLimits) is used by controllers that plan
    with the actuator limits (the rate-aware "rac"); the paper's SMC and PID ignore it."""
    gains = gains or {}
    if name == "smc":
        return SlidingModeController(SmcGains(**gains))
    if name == "pid":
        return IncrementalPidController(PidGains(**gains))
    if name == "rac":
        from portsim.rate_aware import RacGains, RateAwareController
        return RateAwareController(RacGains(**gains), limits)
    raise ValueError(f"unknown controller {name!r} (known: {', '.join(CONTROLLER_NAMES)})")


CONTROLLER_NAMES = ("smc", "pid", "rac")
