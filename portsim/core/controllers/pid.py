"""The paper's incremental PID (Con2); symbols mapped in `portsim.core.controllers`.

Two decoupled incremental (velocity-form) PID loops, the paper's gains:

    u_k = u_{k-1} + Kp (e_k - e_{k-1}) + Ki T e_k + (Kd / T) (e_k - 2 e_{k-1} + e_{k-2})

Longitudinal loop: e = x_e (the along-track gap to the reference), output added to the
reference speed: v_f = v_vf + u_v.
Lateral loop: e = y_e + d sin(theta_e), the lateral error of a point d = `preview_m` ahead of
the control point; output added to the reference yaw rate: omega_f = omega_vf + u_omega.
The paper names the loops (longitudinal / lateral) but not their errors; a lateral loop on y_e
alone has no heading term and, at these gains, no damping (y_e'' = -v Kp y_e), so the usual
guidance choice of a preview point is used. Kd and Ki are per second (T = control period).
The first call of each AGV (its state row not yet primed) is a positional PID's first step:
no derivative kick from the zero history.

The loop memory is an explicit state array (N, 7): primed, u_v, u_w, e_v[k-1], e_v[k-2],
e_w[k-1], e_w[k-2]. Compiled twin: `portsim.core.kernel._pid`.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np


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


P_KP_V, P_KI_V, P_KD_V, P_KP_W, P_KI_W, P_KD_W, P_PREVIEW = range(7)
S_PRIMED, S_UV, S_UW, S_EV1, S_EV2, S_EW1, S_EW2 = range(7)


def params(gains: PidGains, limits_arr, dt_s: float) -> np.ndarray:
    g = gains
    return np.array([g.kp_long, g.ki_long, g.kd_long, g.kp_lat, g.ki_lat, g.kd_lat, g.preview_m])


def state_size(p) -> int:
    return 7


def _increment(e, e1, e2, kp, ki, kd, dt_s):
    return kp * (e - e1) + ki * dt_s * e + (kd / dt_s) * (e - 2.0 * e1 + e2)


def command(p, state, x_e, y_e, theta_e, speed_ref_mps, omega_ref_radps, speed_mps, omega_radps,
            course_offset_rad, course_speed_mps, dt_s):
    """(speed_cmd, omega_cmd, new state) for N AGVs; the context arguments are unused."""
    e_v = np.asarray(x_e, dtype=float)
    e_w = y_e + p[P_PREVIEW] * np.sin(theta_e)
    primed = state[:, S_PRIMED] > 0.5
    u_v = np.where(primed, state[:, S_UV] + _increment(e_v, state[:, S_EV1], state[:, S_EV2], p[P_KP_V], p[P_KI_V], p[P_KD_V], dt_s),
                   (p[P_KP_V] + p[P_KI_V] * dt_s) * e_v)
    u_w = np.where(primed, state[:, S_UW] + _increment(e_w, state[:, S_EW1], state[:, S_EW2], p[P_KP_W], p[P_KI_W], p[P_KD_W], dt_s),
                   (p[P_KP_W] + p[P_KI_W] * dt_s) * e_w)
    new = np.empty_like(state)
    new[:, S_PRIMED] = 1.0
    new[:, S_UV], new[:, S_UW] = u_v, u_w
    new[:, S_EV1], new[:, S_EV2] = e_v, np.where(primed, state[:, S_EV1], e_v)
    new[:, S_EW1], new[:, S_EW2] = e_w, np.where(primed, state[:, S_EW1], e_w)
    return speed_ref_mps + u_v, omega_ref_radps + u_w, new
