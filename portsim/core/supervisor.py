"""The upper controller's formation feedback mechanism (paper Sec. 3.2, spec section 5).

Every control period both AGVs report their state; the supervisor compares the follower's
tracking error with the thresholds and commands the virtual leader (the leader's reference):

- follower lags (x_e > upper): decelerate the leader uniformly until x_e is back inside;
- follower too close (x_e < lower): accelerate the leader uniformly until back inside;
- position inside but |theta_e| > heading threshold while the leader turns the same way the
  follower lags: scale the leader's yaw rate down (e.g. follower misaligned left while the leader
  turns right: reduce the leader's clockwise rate);
- a reported fault in either AGV: both stop, the leader decelerating smoothly along its path.

Otherwise the leader's speed returns to the plan at no more than `feedback_accel_mps2`.
Vectorised over pairs. The one function for both simulations: the pair simulation's virtual leader
follows a time plan, the network fleet's follows its path's speed profile under the traffic cap
(`portsim.core.control.fleet_substep`). Compiled twin: `portsim.core.kernel._supervise`.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np


class Mode(IntEnum):
    NOMINAL = 0
    SLOW_LEADER = 1  # follower lags
    SPEED_LEADER = 2  # follower too close
    POSTURE = 3  # leader yaw rate reduced for the follower's heading
    FAULT_STOP = 4  # both stopping after a reported fault


@dataclass(frozen=True)
class SupervisorConfig:
    feedback: bool = True
    x_e_upper_m: float = np.inf  # [m] follower lags beyond this -> slow the leader
    x_e_lower_m: float = -np.inf  # [m] follower closer than this -> speed the leader up
    lateral_threshold_m: float = np.inf  # [m] |y_e| inside this counts as "position fine"
    heading_threshold_rad: float = np.inf  # [rad] posture rule threshold
    feedback_accel_mps2: float = 0.7  # [m/s^2] uniform acceleration / deceleration commanded
    posture_omega_scale: float = 0.5  # leader yaw-rate factor under the posture rule
    stop_decel_mps2: float = 1.0  # [m/s^2] smooth stop after a reported fault
    speed_max_mps: float = np.inf  # [m/s] the leader's own speed limit

    def __post_init__(self):
        if not self.x_e_lower_m < self.x_e_upper_m:
            raise ValueError("x_e_lower_m must be < x_e_upper_m")
        if not self.feedback_accel_mps2 > 0 or not self.stop_decel_mps2 > 0:
            raise ValueError("feedback_accel_mps2 and stop_decel_mps2 must be > 0")
        if not 0 <= self.posture_omega_scale <= 1:
            raise ValueError("posture_omega_scale must be in [0, 1]")

    def as_array(self) -> np.ndarray:
        """The configuration as a flat float array (layout `SUP_*`), as the kernel takes it."""
        return np.array([float(self.feedback), self.x_e_upper_m, self.x_e_lower_m, self.lateral_threshold_m,
                         self.heading_threshold_rad, self.feedback_accel_mps2, self.posture_omega_scale,
                         self.stop_decel_mps2, self.speed_max_mps])


# layout of `SupervisorConfig.as_array()`
(SUP_FEEDBACK, SUP_UPPER, SUP_LOWER, SUP_LATERAL, SUP_HEADING, SUP_ACCEL, SUP_POSTURE, SUP_STOP_DECEL,
 SUP_SPEED_MAX) = range(9)


def supervise(cfg: SupervisorConfig, x_e, y_e, theta_e, vl_speed_mps, plan_speed_mps, plan_speed_next_mps,
              plan_omega_radps, fault_reported, latched_stop, dt_s):
    """One decision for M pairs.

    Arguments are (M,) arrays: the follower's errors, the virtual leader's speed, the plan's speed
    now and at the next step and its yaw rate now, whether a fault is reported now, whether a fault stop
    is already latched. Returns (accel_mps2, omega_radps, mode, latched_stop) for the virtual leader.
    """
    x_e = np.asarray(x_e, dtype=float)
    mode = np.full(x_e.shape, Mode.NOMINAL, dtype=np.int8)
    a_fb = cfg.feedback_accel_mps2
    # nominal: along (or back to) the plan, at no more than the feedback rate or the plan's own
    # acceleration, whichever is larger (on the plan the reference follows it exactly)
    a_track = np.maximum(a_fb, np.abs(plan_speed_next_mps - plan_speed_mps) / dt_s)
    accel = np.clip((plan_speed_next_mps - vl_speed_mps) / dt_s, -a_track, a_track)
    accel = np.where(np.abs(plan_speed_next_mps - vl_speed_mps) < 1e-12, 0.0, accel)
    if cfg.feedback:
        lag = x_e > cfg.x_e_upper_m
        close = x_e < cfg.x_e_lower_m
        accel = np.where(lag, -a_fb, accel)
        accel = np.where(close, a_fb, accel)
        mode[lag] = Mode.SLOW_LEADER
        mode[close] = Mode.SPEED_LEADER
    # keep the plan's curvature at the supervised speed, so slowing down never tightens a turn
    moving = np.abs(plan_speed_mps) > 1e-9
    ratio = np.where(moving, vl_speed_mps / np.where(moving, plan_speed_mps, 1.0), 1.0)
    omega = plan_omega_radps * ratio
    if cfg.feedback:
        position_ok = (x_e <= cfg.x_e_upper_m) & (x_e >= cfg.x_e_lower_m) & (np.abs(y_e) <= cfg.lateral_threshold_m)
        posture = position_ok & (np.abs(theta_e) > cfg.heading_threshold_rad) & (np.sign(theta_e) == np.sign(omega)) & (omega != 0)
        omega = np.where(posture, omega * cfg.posture_omega_scale, omega)
        mode[posture] = Mode.POSTURE
    latched = np.asarray(latched_stop, dtype=bool) | np.asarray(fault_reported, dtype=bool)
    accel = np.where(latched, -cfg.stop_decel_mps2, accel)
    mode[latched] = Mode.FAULT_STOP
    # never drive the reference backwards or past the leader's limit
    accel = np.where(vl_speed_mps + accel * dt_s < 0.0, -vl_speed_mps / dt_s, accel)
    accel = np.where(vl_speed_mps + accel * dt_s > cfg.speed_max_mps, (cfg.speed_max_mps - vl_speed_mps) / dt_s, accel)
    return accel, omega, mode, latched
