"""Rate-aware formation controller ("rac"): beyond the paper's SMC.

The paper's SMC (Eq. 11-17) commands a yaw rate from s1 = theta_e + atan(v_vf y_e) with a high
gain and lets the actuator clamp it. Under a real AGV's angular-acceleration (steering-rate)
limit alpha = 0.25 rad/s^2 that loop diverges (spec section 7), its longitudinal law x_e' = -k2 x_e
ignores the asymmetric -6 / +1 m/s^2 limits (overshoot and ringing in S2a), and atan(v_vf y_e)
multiplies a speed by a length, so it loses its lateral authority at low speed (E2). This
controller keeps the error structure of the paper and changes the three laws:

Paper symbols as in `portsim.core.controllers`: x_e, y_e, theta_e (Eq. 9), v_vf and omega_vf (reference
rates), v_f and omega_f (commands). Added here:

    beta        course offset of the reference point: direction of its velocity minus theta_vf.
                The rigid virtual follower P_vf (Eq. 7) moves sideways at L_lvf omega_l, so its
                velocity points at beta = atan2(-L_lvf omega_l, v_l) and has speed
                hypot(v_l, L_lvf omega_l): tracking that velocity (not theta_l) is what lets a
                non-holonomic follower hold P_vf exactly through a steady turn.
    theta_c     = wrap(theta_e + beta), course error
    (e_al, e_lat) the position error in the reference's course frame (along / left)

1. Lateral, scale-free in speed (a Stanley / look-ahead surface with lengths, not v_vf):

       psi = theta_c + atan(e_lat / L_d)                  (L_d = lookahead_m, [m])

   On psi = 0 the lateral error decays per distance travelled, e_lat ~ exp(-s / L_d), at any
   speed (0.2 m/s on the rig as at 7 m/s). psi itself is driven to 0 by

       omega_f = omega_vf + a (v_f sin theta_c - omega_vf e_al) + f_alpha(psi),
       a = (1/L_d) / (1 + (e_lat/L_d)^2)                  (feedforward of the surface's drift)
       f_alpha(psi) = sign(psi) (sqrt(2 alpha' |psi| + c^2) - c),  c = alpha' / k_h,  k_h = v_f / L_h

   f_alpha is the time-optimal switching curve of a double integrator with bounded acceleration
   alpha' = ang_accel_frac * alpha (psi'' = -omega_f'), with a linear core of slope k_h = v / L_h
   near 0 (so psi converges per distance L_h, and nothing chatters at 100 Hz). Along that curve
   the yaw rate never has to change faster than alpha', so the rate limit is never what closes
   the loop: the yaw rate arrives at zero relative rate exactly as psi arrives at zero, instead
   of overshooting as a high-gain law behind a rate limiter does. The remaining
   (1 - ang_accel_frac) alpha is left for the feedforward omega_vf (the leader's own rate changes).
   The steering bound |omega| <= |v| tan(delta_max) / L is applied to the command here too.

2. Longitudinal, near minimum time with the asymmetric limits (a braking curve):

       v_f = (v_ref + omega_ref e_lat + g(e_al)) / max(cos theta_c, 0.5)
       g(e) = sign(e) (sqrt(2 a_e |e| + c^2) - c),  c = a_e / k_x

   where a_e is the relative deceleration the follower can still produce: for e > 0 (lagging, the
   follower must brake back to the reference speed) brake_frac (|a_min| - max(-a_ref, 0)), for
   e < 0 (ahead, it must speed back up) accel_frac (a_max - max(a_ref, 0)); a_ref is the
   reference's acceleration (differenced from v_ref). Far from formation v_f saturates at v_max
   and the actuators accelerate at +1 m/s^2 (the bound's profile, spec section 8); the follower
   starts braking on the curve so that it reaches the reference speed as e_al reaches 0, without
   overshoot (x_e never goes negative in S2a), and then closes exponentially at rate k_x.

3. Delay and noise (when the scenario sets an actuator delay): the controller keeps the last
   commands still in the actuator's queue and predicts its error `delay_s` ahead with them
   (`predict_error`); measurement noise is averaged by a first-order filter on the
   errors with time constant `filter_s` (0 = off), run on the prediction residual so it adds no lag
   to the motion the controller itself commands.

Everything is vectorised over N AGVs. `limits` (an `ActuatorLimits`) is set at construction; the
simulation passes the AGV's own rates and the reference's course offset as keywords.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from portsim.core.formation import TrackingError
from portsim.core.geometry import wrap_angle
from portsim.core.kinematics import ActuatorLimits, limit_commands


@dataclass(frozen=True)
class RacGains:
    lookahead_m: float = 4.0  # [m] L_d: lateral error decays per L_d of distance travelled
    heading_m: float = 1.5  # [m] L_h: psi decays per L_h of distance (linear core slope v / L_h)
    long_gain: float = 4.0  # [1/s] k_x: linear core of the longitudinal braking curve
    brake_frac: float = 0.6  # share of the braking limit the braking curve plans with
    accel_frac: float = 0.6  # share of the acceleration limit (when ahead of the reference)
    ang_accel_frac: float = 0.5  # alpha' / alpha: share of the angular-acceleration limit for psi
    filter_s: float = 0.0  # [s] time constant of the error filter (noise); 0 = off
    delay_s: float = 0.0  # [s] actuator delay to predict over (set from the scenario's [actuators])

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("filter_s", "delay_s"):
                if not v >= 0:
                    raise ValueError(f"rac gain {f.name} must be >= 0")
            elif not v > 0:
                raise ValueError(f"rac gain {f.name} must be > 0")
        for f in ("brake_frac", "accel_frac", "ang_accel_frac"):
            if not getattr(self, f) <= 1:
                raise ValueError(f"rac gain {f} must be in (0, 1]")


def braking_curve(e, accel, k):
    """sign(e) (sqrt(2 a |e| + c^2) - c), c = a / k: slope k at 0, deceleration along it < a."""
    c = accel / k
    ae = np.abs(e)
    # rationalised form of sqrt(2 a e + c^2) - c: no cancellation for small e
    return np.sign(e) * (2.0 * accel * ae) / (np.sqrt(2.0 * accel * ae + c * c) + c)


class RateAwareController:
    """The rate-aware controller ("rac"); see the module docstring for the laws."""

    name = "rac"
    uses_context = True  # the simulation passes own rates and the reference's course offset

    def __init__(self, gains: RacGains | None = None, limits: ActuatorLimits | None = None):
        self.gains = gains or RacGains()
        self.limits = limits or ActuatorLimits()
        self.reset(1)

    def reset(self, n_agents: int) -> None:
        self._v_ref_prev = None
        self._w_ref_prev = None
        self._queue: list[tuple[np.ndarray, np.ndarray]] = []  # commands still in the actuator delay line
        self._filt = None

    # ---- helpers -------------------------------------------------------------------------
    def predict_error(self, err: TrackingError, speed_mps, omega_radps, speed_ref_mps, omega_ref_radps, dt_s, course_offset_rad=0.0):
        """Error after the commands in the delay line have acted (reference extrapolated at its rates;
        its velocity, of magnitude speed_ref_mps, points course_offset_rad off its heading)."""
        x, y, th = np.array(err.x_e, float), np.array(err.y_e, float), np.array(err.theta_e, float)
        v, w = speed_mps, omega_radps
        lim = self.limits
        for v_cmd, w_cmd in self._queue:
            v, w = limit_commands(v_cmd, w_cmd, v, w, lim, dt_s)
            # Eq. 10 integrated one step (Euler): the reference keeps its rates
            dx = y * w - v + speed_ref_mps * np.cos(th + course_offset_rad)
            dy = -x * w + speed_ref_mps * np.sin(th + course_offset_rad)
            dth = omega_ref_radps - w
            x, y, th = x + dx * dt_s, y + dy * dt_s, th + dth * dt_s
        return TrackingError(x, y, wrap_angle(th)), v, w

    # ---- the law -------------------------------------------------------------------------
    def command(self, err: TrackingError, speed_ref_mps, omega_ref_radps, dt_s: float, *, speed_mps=None,
                omega_radps=None, course_offset_rad=0.0, course_speed_mps=None):
        g, lim = self.gains, self.limits
        v_ref = np.broadcast_to(np.asarray(speed_ref_mps, float), np.shape(err.x_e))
        w_ref = np.broadcast_to(np.asarray(omega_ref_radps, float), np.shape(err.x_e))
        v_own = v_ref if speed_mps is None else np.asarray(speed_mps, float)
        w_own = w_ref if omega_radps is None else np.asarray(omega_radps, float)
        v_course = v_ref if course_speed_mps is None else np.asarray(course_speed_mps, float)

        a_ref = np.zeros_like(v_ref) if self._v_ref_prev is None else (v_ref - self._v_ref_prev) / dt_s
        wdot_ref = np.zeros_like(w_ref) if self._w_ref_prev is None else (w_ref - self._w_ref_prev) / dt_s
        self._v_ref_prev, self._w_ref_prev = v_ref.copy(), w_ref.copy()

        n_delay = int(round(g.delay_s / dt_s))
        if n_delay > 0:
            if len(self._queue) < n_delay:  # start: the line holds the current rates
                self._queue = [(v_own.copy(), w_own.copy())] * (n_delay - len(self._queue)) + self._queue
            err, v_own, w_own = self.predict_error(err, v_own, w_own, v_course, w_ref, dt_s, course_offset_rad)
        if g.filter_s > 0:
            raw = np.stack([err.x_e, err.y_e, err.theta_e])
            if self._filt is None:
                self._filt = raw.copy()
            else:
                # predict the filtered error with Eq. 10 at the current rates, then correct
                x, y, th = self._filt
                pred = np.stack([x + (y * w_own - v_own + v_course * np.cos(th + course_offset_rad)) * dt_s,
                                 y + (-x * w_own + v_course * np.sin(th + course_offset_rad)) * dt_s,
                                 th + (w_ref - w_own) * dt_s])
                gain = dt_s / (g.filter_s + dt_s)
                resid = raw - pred
                resid[2] = wrap_angle(resid[2])
                self._filt = pred + gain * resid
            err = TrackingError(*self._filt)

        th_c = wrap_angle(err.theta_e + course_offset_rad)
        c, s = np.cos(th_c), np.sin(th_c)
        e_al = c * err.x_e + s * err.y_e
        e_lat = -s * err.x_e + c * err.y_e

        # 1. lateral: psi = theta_c + atan(e_lat / L_d), driven to 0 on the rate-limited curve
        psi = th_c + np.arctan(e_lat / g.lookahead_m)
        a = (1.0 / g.lookahead_m) / (1.0 + (e_lat / g.lookahead_m) ** 2)
        drift = a * (v_own * np.sin(th_c) - w_ref * e_al)
        alpha = g.ang_accel_frac * lim.ang_accel_max_radps2
        k_h = np.maximum(np.abs(v_own), 1e-9) / g.heading_m
        if np.isfinite(alpha):
            f = braking_curve(psi, alpha, k_h)
        else:
            f = k_h * psi
        omega_cmd = w_ref + wdot_ref * g.delay_s + drift + f  # reference yaw rate of the moment the command acts
        bound = np.minimum(np.abs(v_own) * lim.curvature_max_per_m, lim.omega_max_radps)
        omega_cmd = np.clip(omega_cmd, -bound - 1e-12, bound + 1e-12)

        # 2. longitudinal: braking curve with the asymmetric limits, relative to the reference
        a_brake = g.brake_frac * np.maximum(-lim.accel_min_mps2 - np.maximum(-a_ref, 0.0), 0.05 * -lim.accel_min_mps2)
        a_up = g.accel_frac * np.maximum(lim.accel_max_mps2 - np.maximum(a_ref, 0.0), 0.05 * lim.accel_max_mps2)
        a_e = np.where(e_al >= 0, a_brake, a_up)
        closing = braking_curve(e_al, a_e, g.long_gain)
        # the command acts delay_s from now: feed the reference speed of that moment forward
        v_ff = v_course + a_ref * g.delay_s
        speed_cmd = (v_ff + w_ref * e_lat + closing) / np.maximum(c, 0.5)
        speed_cmd = np.clip(speed_cmd, lim.speed_min_mps, lim.speed_max_mps)

        if n_delay > 0:
            self._queue = self._queue[1:] + [(speed_cmd.copy(), omega_cmd.copy())]
        return speed_cmd, omega_cmd
