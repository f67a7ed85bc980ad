"""A vehicle's final approach to its stop, simulated with the localisation noise: the baseline's docking.

SUMO drives the single 15 m AGVs and places their stops to the millimetre by construction, which
is not a measurement of docking. So their last `approach_m` is simulated here the way the small
AGVs dock: the AGV's control point (its centre, where the container's centre sits) tracks a
virtual leader that brakes along the lane at `decel_mps2` to rest at the stop, with the scenario's
controller and actuator limits through the same control step (`control.control_step`), seeing its
pose through the same localisation noise and actuator delay, moved by the same plant (speed bias,
wet-road yaw factor, lateral gust) as `portsim.core.noise` defines them. It starts on the lane at
SUMO's placement error and is docked when the reference has stopped and its speed is below
`settle_speed_mps` (or at `settle_timeout_s`), the small AGVs' rule. The result is the TRUE pose
against the stop.

Vectorised over M approaches; approach m draws from its own generators (seed, stream, m), so
simulating the approaches one by one or together gives the same numbers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from portsim.core.control import control_step
from portsim.core.controllers import Controller
from portsim.core.formation import tracking_error
from portsim.core.noise import STREAM_BASELINE, NoiseConfig, NoiseSource


@dataclass(frozen=True)
class ApproachSettings:
    approach_m: float = 5.0  # [m] the last metres before the stop the vehicle docks under its own control
    decel_mps2: float = 0.5  # [m/s^2] the reference's braking to rest at the stop (the driving profile's)
    settle_speed_mps: float = 0.005  # [m/s] docked below this speed, once the reference is at rest
    settle_timeout_s: float = 20.0  # [s] docked anyway this long after the reference stopped
    dt_s: float = 0.01  # [s] control period

    @property
    def start_speed_mps(self) -> float:
        """The speed from which braking at decel_mps2 stops in approach_m."""
        return math.sqrt(2.0 * self.decel_mps2 * self.approach_m)

    @property
    def braking_s(self) -> float:
        return self.start_speed_mps / self.decel_mps2


def reference_at(t_s, a: ApproachSettings):
    """(arc position [m], speed [m/s]) of the braking reference at times t: position -approach_m at
    t = 0, 0 (the stop) from t = braking_s on."""
    v0, tb = a.start_speed_mps, a.braking_s
    t = np.minimum(np.asarray(t_s, float), tb)
    return -a.approach_m + v0 * t - 0.5 * a.decel_mps2 * t * t, v0 - a.decel_mps2 * t


def final_approach(ctrl: Controller, limits_arr: np.ndarray, noise: NoiseConfig, seed: int, indices, start_err,
                   a: ApproachSettings = ApproachSettings()) -> dict[str, np.ndarray]:
    """Simulate M final approaches. `indices` (M,) int: each approach's own noise stream; `start_err`
    (M, 3): (along, lateral [m], heading [rad]) of the control point against its stop when the
    approach begins, as SUMO placed it (it starts approach_m before, at that offset, at the
    reference's speed). Returns the stop frame's true final x_m (along, + = past the stop), y_m,
    theta_rad, and docked_s (time from the approach's start)."""
    idx = np.asarray(indices, dtype=np.int64)
    m, dt = idx.size, a.dt_s
    err0 = np.asarray(start_err, float).reshape(m, 3)
    n_brake = int(math.ceil(a.braking_s / dt))
    n_steps = n_brake + int(math.ceil(a.settle_timeout_s / dt))
    pose_noise = np.zeros((n_steps, m, 3))
    gust = np.zeros((n_steps, m))
    for j, i in enumerate(idx):
        src = NoiseSource(noise, 1, (seed, STREAM_BASELINE, int(i)), dt)
        if noise.sensing:
            pose_noise[:, j] = src.pose(n_steps)[:, 0]
        if noise.gust_drift_std_rad > 0:
            gust[:, j] = src.gust(n_steps)[:, 0]
    x, y, th = err0[:, 0] - a.approach_m, err0[:, 1].copy(), err0[:, 2].copy()
    v, w = np.full(m, a.start_speed_mps), np.zeros(m)
    cst = ctrl.init_state(m)
    d = noise.delay_steps(dt)
    fifo = np.concatenate([np.full((m, d), a.start_speed_mps), np.zeros((m, d))], axis=1)  # moving at the start
    done = np.zeros(m, dtype=bool)
    docked_s = np.full(m, np.nan)
    zeros = np.zeros(m)
    for k in range(n_steps):
        s_ref, v_now = reference_at(k * dt, a)
        _, v_next = reference_at((k + 1) * dt, a)
        v_ref = np.full(m, 0.5 * (v_now + v_next))  # midpoint: exact for constant braking
        e = tracking_error(s_ref, 0.0, 0.0, x + pose_noise[k, :, 0], y + pose_noise[k, :, 1], th + pose_noise[k, :, 2])
        xn, yn, thn, vn, wn, cst_n, fifo_n = control_step(
            ctrl, cst, limits_arr, x, y, th, v, w, e.x_e, e.y_e, e.theta_e, v_ref, zeros, zeros, v_ref, dt,
            actuator_fifo=fifo, plant=noise.plant, gust_rad=gust[k])
        live = ~done
        x, y, th = np.where(live, xn, x), np.where(live, yn, y), np.where(live, thn, th)
        v, w = np.where(live, vn, v), np.where(live, wn, w)
        cst = np.where(live[:, None], cst_n, cst)
        fifo = np.where(live[:, None], fifo_n, fifo)
        if k + 1 >= n_brake:  # the reference is at rest
            settled = live & ((np.abs(v) < a.settle_speed_mps) | (k + 1 == n_steps))
            docked_s[settled] = (k + 1) * dt
            done |= settled
            if done.all():
                break
    return {"x_m": x, "y_m": y, "theta_rad": th, "docked_s": docked_s}
