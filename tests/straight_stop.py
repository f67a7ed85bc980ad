"""A lone AGV under a controller, driven along y = 0 from speed to a stop with a held side force:
the loop two docking tests share (tests/test_drift_observer.py, tests/test_lone_docking.py)."""
from __future__ import annotations

import numpy as np

from portsim.core.control import control_step
from portsim.core.formation import tracking_error


def brake_to_stop(ctrl, state, limits, dt_s: float, speed_mps: float, brake_at_s: float, drift_rad: float,
                  decel_mps2: float = 0.5, duration_s: float = 30.0):
    """The reference cruises at `speed_mps` along the x axis, brakes at `decel_mps2` from
    `brake_at_s` to rest; the AGV starts on it at that speed, a side force drifts it at
    `drift_rad` throughout. Returns (x, y, heading, speed, the reference's stop s) at the end."""
    x, y, th, v, w = (np.zeros(1) for _ in range(5))
    v[:] = speed_mps
    s_ref, v_ref = 0.0, speed_mps
    for k in range(int(round(duration_s / dt_s))):
        a_ref = 0.0 if k * dt_s < brake_at_s else -decel_mps2
        v_next = max(v_ref + a_ref * dt_s, 0.0)
        v_mid = 0.5 * (v_ref + v_next)
        e = tracking_error(np.array([s_ref]), np.zeros(1), np.zeros(1), x, y, th)
        x, y, th, v, w, state, _ = control_step(ctrl, state, limits.as_array(), x, y, th, v, w, e.x_e, e.y_e,
                                                e.theta_e, np.array([v_mid]), np.zeros(1), np.zeros(1),
                                                np.array([v_mid]), dt_s, gust_rad=np.array([drift_rad]))
        s_ref += v_mid * dt_s
        v_ref = v_next
    return float(x[0]), float(y[0]), float(th[0]), float(v[0]), s_ref
