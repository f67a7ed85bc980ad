"""The paper's incremental PID (Con2); symbols mapped in `portsim.core.controllers`."""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from portsim.core.formation import TrackingError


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
