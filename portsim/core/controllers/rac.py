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

4. Defaults: a scenario that names only the rac gets a docking controller. The gains above are
   set for the full-size AGV and also dock the 1/15 rig (E2 with an empty [controllers.rac]:
   0.99 mm / 0.29 mrad); the delay predicted over is the scenario's [noise] delay_s; the follower
   runs on the leader's path (`Law.formation_mode` = "path"); in the paper simulation, where the
   scenario has localisation noise, the error filter is on at filter_s = NOISE_FILTER_S (0.2 s; without it S3-noisy docks 2%
   of its 50 seeds within 20 mm / 0.035 rad, with it 98%); and every plan the leader drives is
   shaped first, whoever wrote it (a paper scenario, a user's file, the network's paths):

       the shaping rule:  a_r = plans.REFERENCE_YAW_ACCEL_SHARE * alpha = alpha / 2
                          (alpha = the smaller of the two AGVs' angular-acceleration limits)

   The plan's yaw rate changes at no more than a_r: each step becomes a ramp centred on it (of
   slope a_r for the plan's largest yaw-rate range, `plans.shape_yaw_rate`), the heading turned
   unchanged (`plans.default_reference_yaw_accel`; 0.125 rad/s^2 under the printed 0.25;
   alpha = inf: no shaping). Why half: psi is driven on a
   curve planned with ang_accel_frac alpha = alpha / 2, so the feedforward of a shaped reference
   plus the feedback never ask for more than alpha, and the leader drives its reference instead of
   overshooting the turn exit (an unshaped 90 deg turn at 3 m/s on R = 15 m: the leader 66 mrad past
   its heading, the follower docked 23.9 mm / 31 mrad off, issue 19; shaped: 0.13 mm). On the network
   the same rule bounds the planned paths' v^2 |dkappa/ds| ([driving] yaw_accel_radps2, its default
   where the controller is the rac). A scenario says
   otherwise with [controllers.rac] reference_yaw_accel_radps2 = a value, or "none" (the plan's steps
   as written; the paper's laws are run that way in the shipped paper scenarios).

5. Side wind and slip: a drift observer (where the scenario's [noise] has gusts). A side force makes
   the tyres run at a drift angle eta, so the AGV moves sideways at v eta (`kinematics.integrate_plant`)
   and, in the course frame,

       e_lat' = v sin(theta_c) - omega_ref e_al - v cos(theta_c) eta

   Without an estimate the laws above settle at e_lat = -L_d eta under a held drift (20 mm at
   5 mrad). The observer (`observe_drift`) is a Kalman filter of that equation with eta as an
   augmented state: the disturbance-accommodating estimator of C. D. Johnson ("Accommodation of
   external disturbances in linear regulator and servomechanism problems", IEEE Trans. Autom.
   Control 16(6), 1971), an extended-state observer in the sense of J. Han ("From PID to active
   disturbance rejection control", IEEE Trans. Ind. Electron. 56(3), 2009) whose gains are
   Kalman's (R. E. Kalman, J. Basic Eng. 82, 1960) instead of a hand-set bandwidth:

       state (e_lat, eta);  e_lat(k+1) = e_lat + dt (v sin theta_c - omega_ref e_al) + phi eta,  phi = -v cos(theta_c) dt
       eta(k+1) = a eta + w,  a = exp(-dt / tau),  var w = sigma^2 (1 - a^2)      (the gust's OU law, `core.noise`)
       measured e_lat, variance position_std^2;  process noise on e_lat (v dt heading_std)^2

   Every number is the scenario's own [noise] (sigma = gust_drift_std, tau = gust_tau_s, the
   localisation stds; `make_controller` sets them; a scenario's [controllers.rac] may set
   `drift_std_rad`, `drift_tau_s`, `position_std_m`, `heading_std_rad` itself): nothing is tuned,
   and a scenario without gusts has no observer (the laws above to the bit). The gain varies with
   the regressor v dt: at speed the drift shows within about a second (the steady filter's
   settling, tests/test_drift_observer.py), at rest it does not show at all and the estimate relaxes
   to the prior's 0. An innovation beyond OBS_GATE_SIGMAS of its std (a role change, a new
   reference) restarts the error estimate and keeps the drift's. The laws then steer the course
   over the ground, theta_c - eta_hat, in place of theta_c (in psi and its feedforward): on the lane
   the AGV crabs at eta and e_lat' = 0. Measured and what it does not cure: docs/noise.md
   ("The drift observer").

6. The load, not the control point, is what docks (a lone AGV whose load sits a lever d behind its
   control point: the small AGV's container 2.5 m behind its front axle; `lever_column`). Steering the
   control point onto the lane leaves the body at the crab angle of section 5 (or any heading error),
   and the container stops d sin(theta_c) aside: 13 mm at one std of the windy-wet gust. Its lateral
   error e_c = e_lat - d sin(theta_c) moves as

       e_c' = v sin(theta_c) - omega_ref e_al - v cos(theta_c) eta - d cos(theta_c) (omega_ref - omega)

   so the yaw rate acts on it directly (turning right swings the load left), and in the final metres
   the law sets it for e_c' = -v e_c / L_c (L_c = load_lookahead_m, per distance as section 1):

       omega_c = omega_ref - (v e_c / L_c + v sin(theta_c) - omega_ref e_al - v cos(theta_c) eta_hat)
                 / (d max(cos theta_c, 0.5))

   (e_c > 0: the reference's load lies to the left, so the unit turns right and swings its load left).

   A point behind a unicycle's has unstable zero dynamics going forwards (the heading drifts away per
   d of distance), so this law runs only over the final approach, where the drift has no room: it
   blends in as the unit's distance to go, r = v_ref^2 / (2 (-a_ref)) + e_al (the reference's stopping
   distance, 0 at rest, plus the unit's lag behind it), falls from d to d / 2 (weight
   clip(2 - 2 r / d, 0, 1)). Why d: with r = d to go on a straight the
   load comes to rest where the control point is now whatever the heading, so from there on only the
   yaw rate can still move it; before that the control point's own law holds it on the lane. The
   heading error this costs stays inside the heading tolerance (measured: docs/noise.md, "Lone AGVs").
   Pairs (the container between the two control points) and the 15 m AGV (its container on its
   control point) have d = 0: the law above to the bit.

Everything is vectorised over N AGVs. A pure function of an explicit state array (N, k): the
reference rates of the previous call (for a_ref), the error filter, the commands still in the
actuator's delay line, oldest first (layout `S_*`), and last the unit's load lever d (`lever_column`:
set by whoever assigns the roles, `cosim.fleet`; 0 from `init_state`). The limits travel inside the parameter vector
(`params(gains, limits, dt)`); the AGV's own rates and the reference's course offset and speed are
the context every controller receives. Compiled twin: `portsim.core.kernel._rac`.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from portsim.core.geometry import wrap_angle
from portsim.core.kinematics import (LIM_A_MAX, LIM_A_MIN, LIM_ALPHA, LIM_CURVATURE, LIM_OMEGA_MAX, LIM_V_MAX,
                                     LIM_V_MIN, N_LIMITS, limit_commands)


# [s] the error filter a scenario with localisation noise gets unless it sets filter_s (`make_controller`):
# S3-noisy without it 2% within 20 mm / 0.035 rad, with it 98%
NOISE_FILTER_S = 0.2


@dataclass(frozen=True)
class RacGains:
    lookahead_m: float = 4.0  # [m] L_d: lateral error decays per L_d of distance travelled
    heading_m: float = 1.5  # [m] L_h: psi decays per L_h of distance (linear core slope v / L_h)
    long_gain: float = 4.0  # [1/s] k_x: linear core of the longitudinal braking curve
    brake_frac: float = 0.6  # share of the braking limit the braking curve plans with
    accel_frac: float = 0.6  # share of the acceleration limit (when ahead of the reference)
    ang_accel_frac: float = 0.5  # alpha' / alpha: share of the angular-acceleration limit for psi
    filter_s: float = 0.0  # [s] time constant of the error filter (noise); 0 = off (NOISE_FILTER_S where the scenario has localisation noise)
    delay_s: float = 0.0  # [s] actuator delay to predict over (set from the scenario's [actuators])
    # the drift observer's model (section 5; set from the scenario's [noise] by `make_controller`): the
    # side-slip drift angle is an Ornstein-Uhlenbeck process of this std and correlation time, the
    # measured position and heading carry white noise of these stds. drift_std_rad = 0: no observer
    drift_std_rad: float = 0.0  # [rad]
    drift_tau_s: float = 2.0  # [s]
    position_std_m: float = 0.0  # [m]
    heading_std_rad: float = 0.0  # [rad]
    load_lookahead_m: float = 0.5  # [m] L_c: a lone unit's load error decays per L_c in the final approach (section 6)

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("filter_s", "delay_s", "drift_std_rad", "position_std_m", "heading_std_rad"):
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


# parameter vector: the gains, the delay in control periods, the drift observer's constants (on, the
# drift's correlation over a period a, its innovation variance q, its stationary variance, the position
# and heading noise variances), L_c of section 6, then the limits (`LIM_*` layout)
(P_LD, P_LH, P_KX, P_BRAKE, P_ACCEL, P_ANG, P_FILTER, P_DELAY, P_NDELAY, P_OBS_ON, P_OBS_A, P_OBS_Q, P_OBS_VAR0,
 P_OBS_R, P_OBS_HEAD_VAR, P_LC, P_LIM) = range(17)
# state row: previous reference rates, the error filter, the drift observer (primed, lateral error and drift
# estimates, their covariance, the course error and along error of the previous period), the delay line
# (oldest first)
(S_HAVE_PREV, S_V_PREV, S_W_PREV, S_HAVE_FILT, S_FX, S_FY, S_FTH, S_Q_PRIMED, S_OBS, S_OBS_E, S_OBS_ETA, S_OBS_PEE,
 S_OBS_PEN, S_OBS_PNN, S_OBS_THC, S_OBS_EAL, S_QUEUE) = range(17)
# [m] floor of the position noise the observer assumes (its gain stays finite without localisation noise)
OBS_POSITION_FLOOR_M = 1e-4
OBS_GATE_SIGMAS = 5.0  # an innovation beyond this many of its stds is a jump of the reference, not a drift
OBS_GATE_FLOOR_M = 1e-3  # [m] plus the Euler step's own error


def params(gains: RacGains, limits_arr, dt_s: float) -> np.ndarray:
    g = gains
    n_delay = int(round(g.delay_s / dt_s))
    a = float(np.exp(-dt_s / g.drift_tau_s))
    var0 = g.drift_std_rad ** 2
    obs = [float(g.drift_std_rad > 0), a, var0 * (1.0 - a * a), var0,
           max(g.position_std_m, OBS_POSITION_FLOOR_M) ** 2, g.heading_std_rad ** 2]
    return np.concatenate([[g.lookahead_m, g.heading_m, g.long_gain, g.brake_frac, g.accel_frac, g.ang_accel_frac,
                            g.filter_s, g.delay_s, float(n_delay)], obs, [g.load_lookahead_m],
                           np.asarray(limits_arr, float)[:N_LIMITS]])


def lever_column(p) -> int:
    """The state column holding each unit's load lever d [m] (section 6): after the delay line."""
    return S_QUEUE + 2 * int(p[P_NDELAY])


def state_size(p) -> int:
    return lever_column(p) + 1


def predict_error(p, queue_v, queue_w, x_e, y_e, theta_e, speed_mps, omega_radps, speed_ref_mps, omega_ref_radps,
                  dt_s, course_offset_rad=0.0, accel_ref_mps2=0.0, yaw_accel_ref_radps2=0.0):
    """Error after the commands in the delay line (lists, oldest first) have acted (reference
    extrapolated at its rates and their rates of change; its velocity, of magnitude speed_ref_mps,
    points course_offset_rad off its heading). Returns (x_e, y_e, theta_e, speed, omega)."""
    x, y, th = np.array(x_e, float), np.array(y_e, float), np.array(theta_e, float)
    v, w = speed_mps, omega_radps
    lim = p[P_LIM:P_LIM + N_LIMITS]
    for i, (v_cmd, w_cmd) in enumerate(zip(queue_v, queue_w)):
        v, w = limit_commands(v_cmd, w_cmd, v, w, lim, dt_s)
        # Eq. 10 integrated one step (Euler), the reference's rates extrapolated linearly
        v_r = speed_ref_mps + accel_ref_mps2 * (i * dt_s)
        dx = y * w - v + v_r * np.cos(th + course_offset_rad)
        dy = -x * w + v_r * np.sin(th + course_offset_rad)
        dth = omega_ref_radps + yaw_accel_ref_radps2 * (i * dt_s) - w
        x, y, th = x + dx * dt_s, y + dy * dt_s, th + dth * dt_s
    return x, y, wrap_angle(th), v, w


def observe_drift(p, state, new, x_e, y_e, theta_e, speed_mps, course_offset_rad, dt_s):
    """The drift observer (section 5) for N AGVs: writes its state into `new` and returns the drift-angle
    estimate [rad]. Runs on the errors as measured (before the delay prediction) and the AGV's speed
    over the period just ended; the reference's yaw rate of that period is state[:, S_W_PREV]."""
    th_c = wrap_angle(theta_e + course_offset_rad)
    c, s = np.cos(th_c), np.sin(th_c)
    e_al = c * x_e + s * y_e
    e_lat = -s * x_e + c * y_e
    primed = state[:, S_OBS] > 0.5
    thp, ealp = state[:, S_OBS_THC], state[:, S_OBS_EAL]
    e, eta = state[:, S_OBS_E], state[:, S_OBS_ETA]
    pee, pen, pnn = state[:, S_OBS_PEE], state[:, S_OBS_PEN], state[:, S_OBS_PNN]
    a, r = p[P_OBS_A], p[P_OBS_R]
    # predict over the period: e_lat' = v sin(theta_c) - omega_ref e_al - v cos(theta_c) eta
    phi = -speed_mps * np.cos(thp) * dt_s
    e_pr = e + dt_s * (speed_mps * np.sin(thp) - state[:, S_W_PREV] * ealp) + phi * eta
    eta_pr = a * eta
    q_e = (dt_s * speed_mps) ** 2 * p[P_OBS_HEAD_VAR]  # the heading noise in the predicted drift
    pee_pr = pee + 2.0 * phi * pen + phi * phi * pnn + q_e
    pen_pr = a * (pen + phi * pnn)
    pnn_pr = a * a * pnn + p[P_OBS_Q]
    s_in = pee_pr + r
    innov = e_lat - e_pr
    gate = OBS_GATE_SIGMAS * np.sqrt(s_in) + OBS_GATE_FLOOR_M
    ok = primed & (np.abs(innov) <= gate)
    k_e, k_n = pee_pr / s_in, pen_pr / s_in
    jump = primed & ~ok  # a jump of the reference: restart the error, keep the drift estimate
    new[:, S_OBS_E] = np.where(ok, e_pr + k_e * innov, e_lat)
    new[:, S_OBS_ETA] = np.where(ok, eta_pr + k_n * innov, np.where(jump, eta_pr, 0.0))
    new[:, S_OBS_PEE] = np.where(ok, (1.0 - k_e) * pee_pr, r)
    new[:, S_OBS_PEN] = np.where(ok, (1.0 - k_e) * pen_pr, 0.0)
    new[:, S_OBS_PNN] = np.where(ok, pnn_pr - k_n * pen_pr, np.where(jump, pnn_pr, p[P_OBS_VAR0]))
    new[:, S_OBS], new[:, S_OBS_THC], new[:, S_OBS_EAL] = 1.0, th_c, e_al
    return new[:, S_OBS_ETA]


def steer_load(p, lever_m, omega_cmd, e_lat, e_al, th_c, cos_th_c, eta_hat, v_ref, a_ref, w_ref, w_ahead, v_own):
    """Section 6: the yaw rate blended towards the load's law over the final approach of units with a
    lever (lever_m > 0; the others keep omega_cmd). `w_ahead`: the reference's yaw-rate change over the delay."""
    has = lever_m > 0
    d = np.where(has, lever_m, 1.0)
    # the unit's distance to go: the reference's stopping distance (braking v^2 / (2 (-a)), at rest 0,
    # else none) plus the unit's lag behind it
    r = np.where(a_ref < 0, v_ref * v_ref / (2.0 * np.maximum(-a_ref, 1e-12)), np.where(v_ref > 0, np.inf, 0.0)) + e_al
    wgt = np.clip(2.0 - 2.0 * r / d, 0.0, 1.0)
    e_c = e_lat - d * np.sin(th_c)
    omega_c = w_ref + w_ahead - (v_own * e_c / p[P_LC] + v_own * np.sin(th_c) - w_ref * e_al
                                 - v_own * cos_th_c * eta_hat) / (d * np.maximum(cos_th_c, 0.5))
    return np.where(has, omega_cmd + wgt * (omega_c - omega_cmd), omega_cmd)


def command(p, state, x_e, y_e, theta_e, speed_ref_mps, omega_ref_radps, speed_mps, omega_radps,
            course_offset_rad, course_speed_mps, dt_s):
    """(speed_cmd, omega_cmd, new state) for N AGVs; see the module docstring for the laws."""
    shape = np.shape(x_e)
    v_ref = np.broadcast_to(np.asarray(speed_ref_mps, float), shape)
    w_ref = np.broadcast_to(np.asarray(omega_ref_radps, float), shape)
    v_own = np.broadcast_to(np.asarray(speed_mps, float), shape)
    w_own = np.broadcast_to(np.asarray(omega_radps, float), shape)
    v_course = np.broadcast_to(np.asarray(course_speed_mps, float), shape)
    course_offset_rad = np.broadcast_to(np.asarray(course_offset_rad, float), shape)
    lim = p[P_LIM:P_LIM + N_LIMITS]
    new = state.copy()
    x_e, y_e, theta_e = np.asarray(x_e, float), np.asarray(y_e, float), np.asarray(theta_e, float)
    eta_hat = observe_drift(p, state, new, x_e, y_e, theta_e, v_own, course_offset_rad, dt_s) if p[P_OBS_ON] > 0.5 \
        else np.zeros(shape)

    have_prev = state[:, S_HAVE_PREV] > 0.5
    a_ref = np.where(have_prev, (v_ref - state[:, S_V_PREV]) / dt_s, 0.0)
    wdot_ref = np.where(have_prev, (w_ref - state[:, S_W_PREV]) / dt_s, 0.0)
    new[:, S_HAVE_PREV], new[:, S_V_PREV], new[:, S_W_PREV] = 1.0, v_ref, w_ref

    n_delay = int(p[P_NDELAY])
    delay_s = p[P_DELAY]
    if n_delay > 0:
        primed = state[:, S_Q_PRIMED] > 0.5  # at the start the line holds the current rates
        qv = [np.where(primed, state[:, S_QUEUE + i], v_own) for i in range(n_delay)]
        qw = [np.where(primed, state[:, S_QUEUE + n_delay + i], w_own) for i in range(n_delay)]
        x_e, y_e, theta_e, v_own, w_own = predict_error(p, qv, qw, x_e, y_e, theta_e, v_own, w_own, v_course, w_ref,
                                                        dt_s, course_offset_rad, a_ref, wdot_ref)
    if p[P_FILTER] > 0:
        raw = np.stack([x_e, y_e, theta_e])
        have_filt = state[:, S_HAVE_FILT] > 0.5
        # predict the filtered error with Eq. 10, then correct; the error filtered is the one delay_s
        # ahead, so the reference's rates are those of that moment (with the rates of now a reference
        # that decelerates at a leaves a lag of a delay_s filter_s)
        x, y, th = state[:, S_FX], state[:, S_FY], state[:, S_FTH]
        v_d = v_course + a_ref * delay_s
        pred = np.stack([x + (y * w_own - v_own + v_d * np.cos(th + course_offset_rad)) * dt_s,
                         y + (-x * w_own + v_d * np.sin(th + course_offset_rad)) * dt_s,
                         th + (w_ref + wdot_ref * delay_s - w_own) * dt_s])
        gain = dt_s / (p[P_FILTER] + dt_s)
        resid = raw - pred
        resid[2] = wrap_angle(resid[2])
        filt = np.where(have_filt, pred + gain * resid, raw)
        new[:, S_HAVE_FILT], new[:, S_FX], new[:, S_FY], new[:, S_FTH] = 1.0, filt[0], filt[1], filt[2]
        x_e, y_e, theta_e = filt[0], filt[1], filt[2]

    th_c = wrap_angle(theta_e + course_offset_rad)
    c, s = np.cos(th_c), np.sin(th_c)
    e_al = c * x_e + s * y_e
    e_lat = -s * x_e + c * y_e

    # 1. lateral: psi = theta_c + atan(e_lat / L_d), driven to 0 on the rate-limited curve
    ld = p[P_LD]
    th_d = th_c - eta_hat  # the course over the ground: e_lat' = v sin(theta_c - eta) - omega_ref e_al
    psi = th_d + np.arctan(e_lat / ld)
    a = (1.0 / ld) / (1.0 + (e_lat / ld) ** 2)
    surface_drift = a * (v_own * np.sin(th_d) - w_ref * e_al)
    alpha = p[P_ANG] * lim[LIM_ALPHA]
    k_h = np.maximum(np.abs(v_own), 1e-9) / p[P_LH]
    if np.isfinite(alpha):
        f = braking_curve(psi, alpha, k_h)
    else:
        f = k_h * psi
    omega_cmd = w_ref + wdot_ref * delay_s + surface_drift + f  # reference yaw rate of the moment the command acts
    lever = state[:, lever_column(p)]
    if np.any(lever > 0):
        omega_cmd = steer_load(p, lever, omega_cmd, e_lat, e_al, th_c, c, eta_hat, v_ref, a_ref, w_ref,
                               wdot_ref * delay_s, v_own)
    bound = np.minimum(np.abs(v_own) * lim[LIM_CURVATURE], lim[LIM_OMEGA_MAX])
    omega_cmd = np.clip(omega_cmd, -bound - 1e-12, bound + 1e-12)

    # 2. longitudinal: braking curve with the asymmetric limits, relative to the reference
    a_brake = p[P_BRAKE] * np.maximum(-lim[LIM_A_MIN] - np.maximum(-a_ref, 0.0), 0.05 * -lim[LIM_A_MIN])
    a_up = p[P_ACCEL] * np.maximum(lim[LIM_A_MAX] - np.maximum(a_ref, 0.0), 0.05 * lim[LIM_A_MAX])
    a_e = np.where(e_al >= 0, a_brake, a_up)
    closing = braking_curve(e_al, a_e, p[P_KX])
    # the command acts delay_s from now: feed the reference speed of that moment forward
    v_ff = v_course + a_ref * delay_s
    speed_cmd = (v_ff + w_ref * e_lat + closing) / np.maximum(c, 0.5)
    speed_cmd = np.clip(speed_cmd, lim[LIM_V_MIN], lim[LIM_V_MAX])

    if n_delay > 0:
        new[:, S_Q_PRIMED] = 1.0
        for i in range(n_delay - 1):
            new[:, S_QUEUE + i], new[:, S_QUEUE + n_delay + i] = qv[i + 1], qw[i + 1]
        new[:, S_QUEUE + n_delay - 1], new[:, S_QUEUE + 2 * n_delay - 1] = speed_cmd, omega_cmd
    return speed_cmd, omega_cmd, new


def docking_feasibility(*, speed_mps, decel_mps2, radius_m, turn_rad, final_straight_m, spacing_m, limits,
                        tol_pos_m, tol_heading_rad, reference_yaw_accel_radps2: float = np.inf,
                        arcs: tuple[tuple[float, float], ...] | None = None) -> str:
    """Can the rac dock a pair within (tol_pos_m, tol_heading_rad) on this approach under `limits`
    (the follower's `ActuatorLimits`)? "" if so, else the reason (first the name, then ': ' and figures).
    The approach's arcs are `arcs` ((turn_rad, radius_m) in driving order, the last one before the
    final straight), else the one arc (turn_rad, radius_m).

    Necessary conditions, from the limits (no fitted margins):
    - no arc's radius is below the steering bound L / tan(delta_max);
    - the plan's speed and deceleration are inside the speed and braking limits;
    - the turn exit: the plan's yaw rate is shaped at a_r = min(reference_yaw_accel_radps2, alpha)
      into ramps of T = (range of the plan's yaw rate) / a_r centred on its steps (`plans.shape_yaw_rate`;
      one arc: range v / R, an S-bend: v / R1 + v / R2), so half of the last ramp lies on the final
      straight and covers v T / 2 of it (one arc: v^2 / (2 R a_r)); a final straight shorter than
      that ends with the leader still turning, so the pair stops before either AGV is on the straight
      its docking pose lies on. (Whether the follower can reach a docking pose off the leader's path
      is the docking path's own check: `PairSimulation.docking_demand`.)"""
    if arcs is None:
        arcs = ((turn_rad, radius_m),) if np.isfinite(radius_m) and turn_rad != 0 else ()
    arcs = tuple((t, r) for t, r in arcs if t != 0 and np.isfinite(r))
    for _, r in arcs:
        if r < limits.min_turn_radius_m:
            return f"radius below steering bound: R = {r:.1f} m < {limits.min_turn_radius_m:.2f} m"
    if speed_mps > limits.speed_max_mps:
        return f"speed above limit: {speed_mps:.2f} > {limits.speed_max_mps:.2f} m/s"
    if decel_mps2 > -limits.accel_min_mps2:
        return f"deceleration above braking limit: {decel_mps2:.2f} > {-limits.accel_min_mps2:.2f} m/s^2"
    if arcs:
        a_r = min(reference_yaw_accel_radps2, limits.ang_accel_max_radps2)
        rates = [0.0] + [np.sign(t) * speed_mps / r for t, r in arcs]
        unwind_m = speed_mps * (max(rates) - min(rates)) / (2.0 * a_r)  # [m] v T / 2
        if final_straight_m < unwind_m:
            what = "v^2 / (2 R a_r)" if len(arcs) == 1 else "v (yaw-rate range) / (2 a_r)"
            return (f"final straight shorter than the turn exit: {final_straight_m:.1f} m < "
                    f"{what} = {unwind_m:.1f} m")
    return ""
