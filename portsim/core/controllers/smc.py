"""The paper's sliding-mode controller (Con1), spec section 4; symbols mapped in `portsim.core.controllers`.

    a       = v_vf / (1 + (v_vf y_e)^2)
    omega_f = (omega_vf + a v_vf sin(theta_e) + eps1 s1/(|s1|+xi1) + k1 s1) / (1 + a x_e)
    v_f     = y_e omega_f + v_vf cos(theta_e) + eps2 s2/(|s2|+xi2) + k2 s2

With these, s' equals the reaching law exactly while no limit is active (v_vf' neglected).
The one addition: the denominator 1 + a x_e changes sign when the AGV is ahead of its
reference by more than 1/a (x_e < -1/a), where the law would reverse its steering. It is
floored at `denominator_floor` (0.1) so the yaw command keeps its sign; the paper does not
say what it did there.

Stateless: `command` is a pure function of the errors and the reference rates. The compiled
twin is `portsim.core.kernel._smc`; tests hold the two together.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from portsim.core.formation import TrackingError

DENOMINATOR_FLOOR = 0.1  # floor of 1 + a x_e (see the module docstring)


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


# parameter vector layout (shared with the kernel)
P_EPS1, P_EPS2, P_XI1, P_XI2, P_K1, P_K2, P_FLOOR = range(7)


def params(gains: SmcGains, limits_arr, dt_s: float) -> np.ndarray:
    g = gains
    return np.array([g.eps1, g.eps2, g.xi1, g.xi2, g.k1, g.k2, DENOMINATOR_FLOOR])


def state_size(p) -> int:
    return 1  # unused column (stateless)


def command(p, state, x_e, y_e, theta_e, speed_ref_mps, omega_ref_radps, speed_mps, omega_radps,
            course_offset_rad, course_speed_mps, dt_s):
    """(speed_cmd, omega_cmd, state) for N AGVs; the context arguments are unused."""
    s1 = theta_e + np.arctan(speed_ref_mps * y_e)
    s2 = x_e
    a = speed_ref_mps / (1.0 + (speed_ref_mps * y_e) ** 2)
    denominator = np.maximum(1.0 + a * x_e, p[P_FLOOR])
    omega_cmd = (omega_ref_radps + a * speed_ref_mps * np.sin(theta_e) + p[P_EPS1] * s1 / (np.abs(s1) + p[P_XI1])
                 + p[P_K1] * s1) / denominator
    speed_cmd = y_e * omega_cmd + speed_ref_mps * np.cos(theta_e) + p[P_EPS2] * s2 / (np.abs(s2) + p[P_XI2]) + p[P_K2] * s2
    return speed_cmd, omega_cmd, state
