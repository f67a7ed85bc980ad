"""The control step compiled (numba): the twin of `portsim.core.control`, per AGV.

`fleet_advance` runs every AGV of the network fleet through n control periods in one call (10 per
SUMO step): virtual leaders on the path bank, looked up from a cached segment index (each unit's
virtual leader moves a few samples per period, so the search walks from where it was), followers
on the rigid virtual follower (Eq. 7) or the leader's path, the supervisor's rules, the traffic
cap, the controller (SMC, PID or rac by `Law.code`), the actuator limits and the exact arc
integration. `control_step` is one control period of N AGVs with given references, as the pair
simulation uses it. The traffic layer's twins: `body_samples` (body centre-line samples),
`gap_ahead` and `fleet_gap_ahead` (owners, samples and the gap of the whole fleet in one call),
`body_overlaps` (outline overlaps) and `reserve_junctions` (the junction reservations of every
unit in one call, state in arrays).

Every function here mirrors one numpy function of `portsim.core` operation for operation (same
expressions, same order), so the two agree to rounding (tests: random states, every controller and
mode, 1e-12). Arrays are updated in place. Compiled on first use and cached on disk (`cache=True`).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import math

import numpy as np
from numba import njit
from numba.core import event as _numba_event

from portsim.core.control import (F_BODY_REACH, F_CAP_BRAKE, F_CAP_EXCESS, F_CAP_SOFT, F_DT, F_LAG_CREEP, F_LOOKAHEAD,
                                  F_MIN_GAP, F_PATH_MODE, F_SPACING, F_SPEED_FACTOR, F_YAW_FACTOR)
from portsim.core.controllers import CODE_PID, CODE_SMC

# the layouts of the parameter arrays (numba reads module globals as compile-time constants; the
# on-disk cache is keyed on this file, so clear __pycache__ after changing a layout elsewhere)
from portsim.core.controllers import rac as _rac_layout
from portsim.core.kinematics import SINC_SERIES_MAX_H2
from portsim.core.supervisor import (SUP_ACCEL, SUP_FEEDBACK, SUP_HEADING, SUP_LATERAL, SUP_LOWER, SUP_POSTURE,
                                     SUP_SPEED_MAX, SUP_STOP_DECEL, SUP_UPPER)
from portsim.util import signals


class _SignalsHeldWhileCompiling(_numba_event.Listener):
    """Ctrl-C / SIGTERM wait while numba compiles or loads a kernel (`portsim.util.signals`)."""

    def on_start(self, event):
        signals.hold()

    def on_end(self, event):
        signals.release()


for _kind in ("numba:compiler_lock", "numba:llvm_lock"):
    _numba_event.register(_kind, _SignalsHeldWhileCompiling())


PI = math.pi
TWO_PI = 2.0 * math.pi
R_LIM = _rac_layout.P_LIM
R_Q = _rac_layout.S_QUEUE
R_LC = _rac_layout.P_LC
R = _rac_layout  # the other indices of the rac's parameter and state rows (compile-time constants)
R_OBS_ON, R_OBS_A, R_OBS_Q, R_OBS_VAR0, R_OBS_R, R_OBS_HEAD = (R.P_OBS_ON, R.P_OBS_A, R.P_OBS_Q, R.P_OBS_VAR0,
                                                              R.P_OBS_R, R.P_OBS_HEAD_VAR)
S_OBS, S_E, S_ETA, S_PEE, S_PEN, S_PNN, S_THC, S_EAL = (R.S_OBS, R.S_OBS_E, R.S_OBS_ETA, R.S_OBS_PEE, R.S_OBS_PEN,
                                                        R.S_OBS_PNN, R.S_OBS_THC, R.S_OBS_EAL)
OBS_GATE_SIGMAS, OBS_GATE_FLOOR_M = R.OBS_GATE_SIGMAS, R.OBS_GATE_FLOOR_M


@njit(cache=True, error_model="numpy")
def _max(a, b):
    """np.maximum of two numbers (on a tie the second, as numpy: it sets the sign of a zero)."""
    return a if a > b else b


@njit(cache=True, error_model="numpy")
def _min(a, b):
    """np.minimum of two numbers (on a tie the second, as numpy)."""
    return a if a < b else b


@njit(cache=True, error_model="numpy")
def _clip(x, lo, hi):
    """np.clip of an array element (np.minimum(np.maximum(x, lo), hi): on a tie the bound)."""
    return _min(_max(x, lo), hi)


@njit(cache=True, error_model="numpy")
def _wrap(a):
    x = a + PI
    if 0.0 <= x < TWO_PI:  # fmod is exact: x % TWO_PI is x here, bit for bit (no libm call)
        return x - PI
    return x % TWO_PI - PI


@njit(cache=True, error_model="numpy")
def _sign(a):
    return np.sign(a)


@njit(cache=True, error_model="numpy", inline="always")
def _limit(vc, wc, vp, wp, lim, dt):
    """`kinematics.limit_commands` for one AGV."""
    vt = _min(_max(vc, lim[1]), lim[2])
    v = vp + _min(_max(vt - vp, lim[5] * dt), lim[6] * dt)
    ob = _min(abs(v) * lim[3], lim[4])
    wt = _min(_max(wc, -ob), ob)
    step = lim[7] * dt
    w = wp + _min(_max(wt - wp, -step), step)
    w = _min(_max(w, -ob), ob)
    return v, w


@njit(cache=True, error_model="numpy")
def _integrate(x, y, th, v, w, dt):
    """`kinematics.integrate_pose` for one AGV."""
    h = 0.5 * w * dt
    h2 = h * h
    if h2 < SINC_SERIES_MAX_H2:
        sinc = 1.0 - h2 * (1.0 / 6.0 - h2 * (1.0 / 120.0))
    else:
        sinc = math.sin(h) / h
    chord = v * dt * sinc
    mid = th + h
    return x + chord * math.cos(mid), y + chord * math.sin(mid), th + 2.0 * h


@njit(cache=True, error_model="numpy")
def _plant(x, y, th, v, w, dt, speed_factor, yaw_factor, gust):
    """`kinematics.integrate_plant` for one AGV."""
    vp = speed_factor * v
    wp = yaw_factor * w
    xn, yn, thn = _integrate(x, y, th, vp, wp, dt)
    mid = th + 0.5 * wp * dt
    side = vp * gust * dt
    return xn - side * math.sin(mid), yn + side * math.cos(mid), thn


@njit(cache=True, error_model="numpy")
def _tracking_error(xr, yr, thr, x, y, th):
    dx = xr - x
    dy = yr - y
    c, s = math.cos(th), math.sin(th)
    return c * dx + s * dy, -s * dx + c * dy, _wrap(thr - th)


# ---------------------------------------------------------------------------- controllers
@njit(cache=True, error_model="numpy")
def _smc(p, x_e, y_e, th_e, vr, wr):
    s1 = th_e + math.atan(vr * y_e)
    s2 = x_e
    a = vr / (1.0 + (vr * y_e) ** 2)
    den = _max(1.0 + a * x_e, p[6])
    w = (wr + a * vr * math.sin(th_e) + p[0] * s1 / (abs(s1) + p[2]) + p[4] * s1) / den
    v = y_e * w + vr * math.cos(th_e) + p[1] * s2 / (abs(s2) + p[3]) + p[5] * s2
    return v, w


@njit(cache=True, error_model="numpy")
def _pid(p, st, x_e, y_e, th_e, vr, wr, dt):
    e_v = x_e
    e_w = y_e + p[6] * math.sin(th_e)
    if st[0] > 0.5:
        u_v = st[1] + (p[0] * (e_v - st[3]) + p[1] * dt * e_v + (p[2] / dt) * (e_v - 2.0 * st[3] + st[4]))
        u_w = st[2] + (p[3] * (e_w - st[5]) + p[4] * dt * e_w + (p[5] / dt) * (e_w - 2.0 * st[5] + st[6]))
        st[4] = st[3]
        st[6] = st[5]
    else:
        u_v = (p[0] + p[1] * dt) * e_v
        u_w = (p[3] + p[4] * dt) * e_w
        st[4] = e_v
        st[6] = e_w
    st[0] = 1.0
    st[1] = u_v
    st[2] = u_w
    st[3] = e_v
    st[5] = e_w
    return vr + u_v, wr + u_w


@njit(cache=True, error_model="numpy")
def _braking_curve(e, accel, k):
    c = accel / k
    ae = abs(e)
    return _sign(e) * (2.0 * accel * ae) / (math.sqrt(2.0 * accel * ae + c * c) + c)


@njit(cache=True, error_model="numpy", inline="always")
def _observe_drift(p, st, x_e, y_e, th_e, v_own, off, dt):
    """`rac.observe_drift` for one AGV (before st[2] is overwritten): the drift-angle estimate."""
    th_c = _wrap(th_e + off)
    c, s = math.cos(th_c), math.sin(th_c)
    e_al = c * x_e + s * y_e
    e_lat = -s * x_e + c * y_e
    a, r = p[R_OBS_A], p[R_OBS_R]
    if st[S_OBS] > 0.5:
        thp, ealp = st[S_THC], st[S_EAL]
        pee, pen, pnn = st[S_PEE], st[S_PEN], st[S_PNN]
        phi = -v_own * math.cos(thp) * dt
        e_pr = st[S_E] + dt * (v_own * math.sin(thp) - st[2] * ealp) + phi * st[S_ETA]
        eta_pr = a * st[S_ETA]
        q_e = (dt * v_own) ** 2 * p[R_OBS_HEAD]
        pee_pr = pee + 2.0 * phi * pen + phi * phi * pnn + q_e
        pen_pr = a * (pen + phi * pnn)
        pnn_pr = a * a * pnn + p[R_OBS_Q]
        s_in = pee_pr + r
        innov = e_lat - e_pr
        if abs(innov) <= OBS_GATE_SIGMAS * math.sqrt(s_in) + OBS_GATE_FLOOR_M:
            k_e, k_n = pee_pr / s_in, pen_pr / s_in
            st[S_E] = e_pr + k_e * innov
            st[S_ETA] = eta_pr + k_n * innov
            st[S_PEE] = (1.0 - k_e) * pee_pr
            st[S_PEN] = (1.0 - k_e) * pen_pr
            st[S_PNN] = pnn_pr - k_n * pen_pr
        else:  # a jump of the reference: restart the error, keep the drift estimate
            st[S_E] = e_lat
            st[S_ETA] = eta_pr
            st[S_PEE] = r
            st[S_PEN] = 0.0
            st[S_PNN] = pnn_pr
    else:
        st[S_E] = e_lat
        st[S_ETA] = 0.0
        st[S_PEE] = r
        st[S_PEN] = 0.0
        st[S_PNN] = p[R_OBS_VAR0]
    st[S_OBS] = 1.0
    st[S_THC] = th_c
    st[S_EAL] = e_al
    return st[S_ETA]


@njit(cache=True, error_model="numpy", inline="always")
def _steer_load(p, d, w_cmd, e_lat, e_al, th_c, c, eta_hat, vr, a_ref, wr, w_ahead, v_own):
    """`rac.steer_load` for one unit with a lever d > 0."""
    if a_ref < 0:
        r = vr * vr / (2.0 * _max(-a_ref, 1e-12))
    elif vr > 0:
        r = math.inf
    else:
        r = 0.0
    r = r + e_al
    wgt = _clip(2.0 - 2.0 * r / d, 0.0, 1.0)
    e_c = e_lat - d * math.sin(th_c)
    w_c = wr + w_ahead - (v_own * e_c / p[R_LC] + v_own * math.sin(th_c) - wr * e_al
                          - v_own * c * eta_hat) / (d * _max(c, 0.5))
    return w_cmd + wgt * (w_c - w_cmd)


@njit(cache=True, error_model="numpy", inline="always")
def _rac(p, st, x_e, y_e, th_e, vr, wr, v_own, w_own, off, v_course, dt):
    lim = (p[R_LIM], p[R_LIM + 1], p[R_LIM + 2], p[R_LIM + 3], p[R_LIM + 4], p[R_LIM + 5], p[R_LIM + 6],
           p[R_LIM + 7])  # numbers, not a view: p may be a tuple (no reference counts in the fleet's loop)
    eta_hat = _observe_drift(p, st, x_e, y_e, th_e, v_own, off, dt) if p[R_OBS_ON] > 0.5 else 0.0
    if st[0] > 0.5:
        a_ref = (vr - st[1]) / dt
        wdot_ref = (wr - st[2]) / dt
    else:
        a_ref = 0.0
        wdot_ref = 0.0
    st[0] = 1.0
    st[1] = vr
    st[2] = wr
    n_delay = int(p[8])
    delay_s = p[7]
    if n_delay > 0:
        if st[7] < 0.5:  # at the start the line holds the current rates
            for i in range(n_delay):
                st[R_Q + i] = v_own
                st[R_Q + n_delay + i] = w_own
        x, y, th = x_e, y_e, th_e
        v, w = v_own, w_own
        for i in range(n_delay):
            v, w = _limit(st[R_Q + i], st[R_Q + n_delay + i], v, w, lim, dt)
            v_r = v_course + a_ref * (i * dt)
            dx = y * w - v + v_r * math.cos(th + off)
            dy = -x * w + v_r * math.sin(th + off)
            dth = wr + wdot_ref * (i * dt) - w
            x, y, th = x + dx * dt, y + dy * dt, th + dth * dt
        x_e, y_e, th_e = x, y, _wrap(th)
        v_own, w_own = v, w
    if p[6] > 0:
        if st[3] > 0.5:
            x, y, th = st[4], st[5], st[6]
            v_d = v_course + a_ref * delay_s  # the reference's rates when the error acts (delay_s ahead)
            px = x + (y * w_own - v_own + v_d * math.cos(th + off)) * dt
            py = y + (-x * w_own + v_d * math.sin(th + off)) * dt
            pth = th + (wr + wdot_ref * delay_s - w_own) * dt
            gain = dt / (p[6] + dt)
            x_e = px + gain * (x_e - px)
            y_e = py + gain * (y_e - py)
            th_e = pth + gain * _wrap(th_e - pth)
        st[3] = 1.0
        st[4] = x_e
        st[5] = y_e
        st[6] = th_e
    th_c = _wrap(th_e + off)
    c, s = math.cos(th_c), math.sin(th_c)
    e_al = c * x_e + s * y_e
    e_lat = -s * x_e + c * y_e
    ld = p[0]
    th_d = th_c - eta_hat
    psi = th_d + math.atan(e_lat / ld)
    a = (1.0 / ld) / (1.0 + (e_lat / ld) ** 2)
    drift = a * (v_own * math.sin(th_d) - wr * e_al)
    alpha = p[5] * lim[7]
    k_h = _max(abs(v_own), 1e-9) / p[1]
    if math.isfinite(alpha):
        f = _braking_curve(psi, alpha, k_h)
    else:
        f = k_h * psi
    w_cmd = wr + wdot_ref * delay_s + drift + f
    lever = st[R_Q + 2 * n_delay]
    if lever > 0:
        w_cmd = _steer_load(p, lever, w_cmd, e_lat, e_al, th_c, c, eta_hat, vr, a_ref, wr, wdot_ref * delay_s, v_own)
    bound = _min(abs(v_own) * lim[3], lim[4])
    w_cmd = _clip(w_cmd, -bound - 1e-12, bound + 1e-12)
    a_brake = p[3] * _max(-lim[5] - _max(-a_ref, 0.0), 0.05 * -lim[5])
    a_up = p[4] * _max(lim[6] - _max(a_ref, 0.0), 0.05 * lim[6])
    a_e = a_brake if e_al >= 0 else a_up
    closing = _braking_curve(e_al, a_e, p[2])
    v_ff = v_course + a_ref * delay_s
    v_cmd = (v_ff + wr * e_lat + closing) / _max(c, 0.5)
    v_cmd = _clip(v_cmd, lim[1], lim[2])
    if n_delay > 0:
        st[7] = 1.0
        for i in range(n_delay - 1):
            st[R_Q + i] = st[R_Q + i + 1]
            st[R_Q + n_delay + i] = st[R_Q + n_delay + i + 1]
        st[R_Q + n_delay - 1] = v_cmd
        st[R_Q + 2 * n_delay - 1] = w_cmd
    return v_cmd, w_cmd


@njit(cache=True, error_model="numpy", inline="always")
def _command(code, p, st, x_e, y_e, th_e, vr, wr, v_own, w_own, off, v_course, dt):
    if code == CODE_SMC:
        return _smc(p, x_e, y_e, th_e, vr, wr)
    elif code == CODE_PID:
        return _pid(p, st, x_e, y_e, th_e, vr, wr, dt)
    return _rac(p, st, x_e, y_e, th_e, vr, wr, v_own, w_own, off, v_course, dt)


@njit(cache=True, error_model="numpy")
def command_arrays(code, p, state, x_e, y_e, th_e, vr, wr, v_own, w_own, off, v_course, dt):
    """The controller over N AGVs (state updated in place): (speed_cmd, omega_cmd)."""
    n = x_e.shape[0]
    v, w = np.empty(n), np.empty(n)
    for i in range(n):
        v[i], w[i] = _command(code, p, state[i], x_e[i], y_e[i], th_e[i], vr[i], wr[i], v_own[i], w_own[i], off[i],
                              v_course[i], dt)
    return v, w


# ---------------------------------------------------------------------------- supervisor
@njit(cache=True, error_model="numpy", inline="always")
def _supervise(sup, x_e, y_e, th_e, vl, plan, plan_next, plan_omega, fault, latched, dt):
    """`supervisor.supervise` for one pair: (accel, omega, mode, latched)."""
    a_fb = sup[SUP_ACCEL]
    a_track = _max(a_fb, abs(plan_next - plan) / dt)
    accel = _clip((plan_next - vl) / dt, -a_track, a_track)
    if abs(plan_next - vl) < 1e-12:
        accel = 0.0
    mode = 0
    feedback = sup[SUP_FEEDBACK] > 0.5
    if feedback:
        if x_e > sup[SUP_UPPER]:
            accel = -a_fb
            mode = 1
        if x_e < sup[SUP_LOWER]:
            accel = a_fb
            mode = 2
    ratio = vl / plan if abs(plan) > 1e-9 else 1.0
    omega = plan_omega * ratio
    if feedback:
        position_ok = x_e <= sup[SUP_UPPER] and x_e >= sup[SUP_LOWER] and abs(y_e) <= sup[SUP_LATERAL]
        if (position_ok and abs(th_e) > sup[SUP_HEADING] and _sign(th_e) == _sign(omega) and omega != 0):
            omega = omega * sup[SUP_POSTURE]
            mode = 3
    latched = latched or fault
    if latched:
        accel = -sup[SUP_STOP_DECEL]
        mode = 4
    if vl + accel * dt < 0.0:
        accel = -vl / dt
    if vl + accel * dt > sup[SUP_SPEED_MAX]:
        accel = (sup[SUP_SPEED_MAX] - vl) / dt
    return accel, omega, mode, latched


@njit(cache=True, error_model="numpy")
def supervise_arrays(sup, x_e, y_e, th_e, vl, plan, plan_next, plan_omega, fault, latched, dt):
    """`supervisor.supervise` over arrays (for the cross-check tests)."""
    n = x_e.shape[0]
    accel, omega = np.empty(n), np.empty(n)
    mode, out = np.empty(n, np.int8), np.empty(n, np.bool_)
    for i in range(n):
        accel[i], omega[i], m, out[i] = _supervise(sup, x_e[i], y_e[i], th_e[i], vl[i], plan[i], plan_next[i],
                                                  plan_omega[i], fault[i], latched[i], dt)
        mode[i] = m
    return accel, omega, mode, out


# ---------------------------------------------------------------------------- control step
@njit(cache=True, error_model="numpy", inline="always")
def _agv_step(code, p, ctrl_state, lim, x, y, th, v, w, i, x_e, y_e, th_e, vr, wr, off, v_course, dt, cmd_cap,
              fifo, d, frozen, stop, stop_decel, speed_factor, yaw_factor, gust):
    """One control period of AGV i at pose (x, y, th) and rates (v, w): controller, command cap,
    delay line, limits, the frozen / stop overrides, the plant's arc. The one per-AGV step of
    `control_step` and `fleet_advance`. ctrl_state and fifo are updated in place (row i); returns
    the new (x, y, th, v, w), which the caller stores (the pose and rates pass as numbers, not
    arrays: each array argument costs the compiled loop two atomic reference counts per call)."""
    vc, wc = _command(code, p, ctrl_state[i], x_e, y_e, th_e, vr, wr, v, w, off, v_course, dt)
    vc = _min(vc, cmd_cap)
    if d > 0:  # the delay line of d periods (row i: speeds, then yaw rates, oldest first), as `control.control_step`:
        # the new commands in, the oldest out (spelled out here: fifo handed to a helper cost two atomic reference counts)
        v_out, w_out = fifo[i, 0], fifo[i, d]
        for k in range(d - 1):
            fifo[i, k] = fifo[i, k + 1]
            fifo[i, d + k] = fifo[i, d + k + 1]
        fifo[i, d - 1] = vc
        fifo[i, 2 * d - 1] = wc
        vc, wc = v_out, w_out
    vn, wn = _limit(vc, wc, v, w, lim, dt)
    if frozen:
        vn, wn = v, w
    if stop:
        braked = _max(v - stop_decel * dt, 0.0)
        curvature = w / v if v > 1e-12 else 0.0
        vn, wn = braked, braked * curvature
    xn, yn, thn = _plant(x, y, th, vn, wn, dt, speed_factor, yaw_factor, gust)
    return xn, yn, thn, vn, wn


@njit(cache=True, error_model="numpy")
def control_step(code, p, ctrl_state, lim, x, y, th, v, w, x_e, y_e, th_e, vr, wr, off, v_course, dt,
                 cmd_cap, fifo, frozen, stop, stop_decel, plant, gust):
    """`control.control_step` for N AGVs, in place (x, y, th, v, w, ctrl_state, fifo). `plant`:
    (speed factor, yaw-rate factor); `gust` (N,) the gust's drift angle [rad]."""
    n = x.shape[0]
    d = fifo.shape[1] // 2
    for i in range(n):
        x[i], y[i], th[i], v[i], w[i] = _agv_step(code, p, ctrl_state, lim, x[i], y[i], th[i], v[i], w[i], i, x_e[i],
                                                  y_e[i], th_e[i], vr[i], wr[i], off[i], v_course[i], dt, cmd_cap[i],
                                                  fifo, d, frozen[i], stop[i], stop_decel, plant[0], plant[1], gust[i])


# ---------------------------------------------------------------------------- the path bank
@njit(cache=True, error_model="numpy", inline="always")
def _seek(bank_s, g, i):
    """Largest index j with bank_s[j] <= g, clipped to [0, K-2] (np.searchsorted's answer), walking from i."""
    k = bank_s.shape[0]
    if i > k - 1:
        i = k - 1
    if i < 0:
        i = 0
    while i < k - 1 and bank_s[i + 1] <= g:
        i += 1
    while i > 0 and bank_s[i] > g:
        i -= 1
    return _min(i, k - 2)


@njit(cache=True, error_model="numpy", inline="always")
def _weight(bank_s, g, i):
    s0 = bank_s[i]
    return _min(_max((g - s0) / (bank_s[i + 1] - s0), 0.0), 1.0)


@njit(cache=True, error_model="numpy", inline="always")
def _row(bank_table, r, i, w):
    return bank_table[r, i] + w * (bank_table[r, i + 1] - bank_table[r, i])


@njit(cache=True, error_model="numpy", inline="always")
def _row_at(bank_s, bank_table, r, g, i):
    """Row r of the bank at arc length g, seeking from segment i."""
    j = _seek(bank_s, g, i)
    return _row(bank_table, r, j, _weight(bank_s, g, j))


@njit(cache=True, error_model="numpy", inline="always")
def _profile(bank_s, bank_table, g, i):
    return _row_at(bank_s, bank_table, 4, g, i)


@njit(cache=True, error_model="numpy")
def bank_lookup(bank_s, bank_table, bank_offset, s_m, hint):
    """Rows of every unit at its (N, W) arc lengths: (5, N, W); `hint` (N,) start indices."""
    n, m = s_m.shape
    out = np.empty((5, n, m))
    for u in range(n):
        j = hint[u]
        for k in range(m):
            g = bank_offset[u] + s_m[u, k]
            j = _seek(bank_s, g, j)
            wt = _weight(bank_s, g, j)
            for r in range(5):
                out[r, u, k] = _row(bank_table, r, j, wt)
    return out


# ---------------------------------------------------------------------------- the fleet
@njit(cache=True, error_model="numpy")
def fleet_advance(n_sub, code, p, lim, sup, fc, bank_s, bank_table, bank_offset, x, y, th, v, w, leader_of,
                  follower, s_vl, v_vl, s_stop, active, has_path, cap, hold_x, hold_y, hold_th, x_e_out, y_e_out,
                  th_e_out, dist, hard_brake, ctrl_state, seg_index, fifo, pose_noise, gust):
    """`control.fleet_substep` n_sub times for all N AGVs, in place. `pose_noise` (n_sub, N, 3) and
    `gust` (n_sub, N): each period's draws (`portsim.core.noise`), or (0, N, ...) for none. The
    read-only numbers p, lim, sup, fc may be arrays or tuples (`AgvFleet` passes tuples: no
    reference counts in the loop)."""
    n = x.shape[0]
    d = fifo.shape[1] // 2
    noisy = pose_noise.shape[0] > 0
    gusty = gust.shape[0] > 0
    speed_factor, yaw_factor = fc[F_SPEED_FACTOR], fc[F_YAW_FACTOR]
    mx, my, mth = x.copy(), y.copy(), th.copy()
    dt = fc[F_DT]
    spacing = fc[F_SPACING]
    path_mode = fc[F_PATH_MODE] > 0.5
    feedback = sup[SUP_FEEDBACK] > 0.5
    ref_x, ref_y, ref_h, k_vl = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    ex, ey, eth = np.empty(n), np.empty(n), np.empty(n)
    ref_v, ref_w, off, csp, ccap = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    v_mid, v_bound, bound_fol, k_fol = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for sub in range(n_sub):
        # the poses the controllers see
        for i in range(n):
            if noisy:
                mx[i] = x[i] + pose_noise[sub, i, 0]
                my[i] = y[i] + pose_noise[sub, i, 1]
                mth[i] = th[i] + pose_noise[sub, i, 2]
            else:
                mx[i], my[i], mth[i] = x[i], y[i], th[i]
        # references: drivers their virtual leader (or the hold pose), followers from their leader
        for i in range(n):
            g = bank_offset[i] + s_vl[i]
            j = _seek(bank_s, g, seg_index[i, 0])
            seg_index[i, 0] = j
            wt = _weight(bank_s, g, j)
            k_vl[i] = _row(bank_table, 3, j, wt)
            v_bound[i] = _max(_row(bank_table, 5, j, wt), _row_at(bank_s, bank_table, 5, g + fc[F_LOOKAHEAD], j)) if has_path[i] else np.inf
            if has_path[i]:
                ref_x[i] = _row(bank_table, 0, j, wt)
                ref_y[i] = _row(bank_table, 1, j, wt)
                ref_h[i] = _row(bank_table, 2, j, wt)
            else:
                ref_x[i], ref_y[i], ref_h[i] = hold_x[i], hold_y[i], hold_th[i]
        for i in range(n):
            led = leader_of[i]
            if led < 0:
                continue
            ref_x[i] = mx[led] - spacing * math.cos(mth[led])
            ref_y[i] = my[led] - spacing * math.sin(mth[led])
            ref_h[i] = mth[led]
            k_f = np.nan
            bound_fol[i] = np.inf
            s_q = s_vl[led] - spacing
            g = bank_offset[led] + s_q
            j = _seek(bank_s, g, seg_index[led, 1])
            seg_index[led, 1] = j
            if has_path[led] and s_q >= 0.0:
                wt = _weight(bank_s, g, j)
                bound_fol[i] = _max(_row(bank_table, 5, j, wt), _row_at(bank_s, bank_table, 5, g + fc[F_LOOKAHEAD], j))
                if path_mode:
                    ref_x[i] = _row(bank_table, 0, j, wt)
                    ref_y[i] = _row(bank_table, 1, j, wt)
                    ref_h[i] = _row(bank_table, 2, j, wt)
                    k_f = _row(bank_table, 3, j, wt)
            # reference rates: on the leader's path its virtual leader's (set below, once v_mid is
            # known), else the leader's of the previous period
            k_fol[i] = k_f
            v_l, w_l = v[led], w[led]
            ref_v[i] = v_l
            ref_w[i] = w_l
            if path_mode:
                off[i] = 0.0
                csp[i] = v_l
            else:
                lat = -spacing * w_l
                sp = math.hypot(v_l, lat)
                off[i] = math.atan2(lat, v_l) if sp > 1e-9 else 0.0
                csp[i] = sp
        for i in range(n):
            ex[i], ey[i], eth[i] = _tracking_error(ref_x[i], ref_y[i], ref_h[i], mx[i], my[i], mth[i])
        # virtual leaders: the supervisor on the profile under the traffic cap
        for i in range(n):
            f = follower[i]
            if f >= 0:
                xe, ye, the = ex[f], ey[f], eth[f]
            else:
                xe, ye, the = 0.0, 0.0, 0.0
            x_e_out[i], y_e_out[i], th_e_out[i] = xe, ye, the
            j = seg_index[i, 0]
            if active[i]:
                s0 = s_vl[i]
                g = bank_offset[i] + s0
                pr = _max(_profile(bank_s, bank_table, g, j), _profile(bank_s, bank_table, bank_offset[i] + (s0 + fc[F_LOOKAHEAD]), j))
                plan_now = _min(pr, cap[i])
                s1 = s0 - v_vl[i] * dt
                pr = _max(_profile(bank_s, bank_table, bank_offset[i] + s1, j),
                          _profile(bank_s, bank_table, bank_offset[i] + (s1 + fc[F_LOOKAHEAD]), j))
                plan_prev = _min(pr, cap[i])
            else:
                plan_now = 0.0
                plan_prev = 0.0
            vl = v_vl[i]
            accel, _w, _m, _l = _supervise(sup, xe, ye, the, vl, plan_prev, plan_now, 0.0, False, False, dt)
            over_cap = (cap[i] - vl) / dt
            hard = vl - cap[i] > fc[F_CAP_EXCESS]
            if hard:
                hard_brake[i] = True
            brake = fc[F_CAP_BRAKE] if hard else fc[F_CAP_SOFT]
            if vl + accel * dt > cap[i]:
                accel = _max(over_cap, -brake)
            v_new = _max(vl + accel * dt, 0.0)
            if feedback and xe > sup[SUP_UPPER]:
                v_new = _max(v_new, _min(fc[F_LAG_CREEP], plan_now))
            vm = 0.5 * (vl + v_new)
            remaining = _max(s_stop[i] - s_vl[i], 0.0)
            if active[i]:
                vm = _min(vm, remaining / dt)
            else:
                vm = 0.0
            v_mid[i] = vm
            v_vl[i] = v_new if (active[i] and remaining > 1e-9) else 0.0
            ccap[i] = v_bound[i]  # the envelope's bound where the AGV is (inf: no path)
            if leader_of[i] < 0:
                ref_v[i] = vm
                ref_w[i] = vm * k_vl[i]
                off[i] = 0.0
                csp[i] = vm
        for i in range(n):
            led = leader_of[i]
            if led >= 0:
                if not math.isnan(k_fol[i]):
                    ref_v[i] = v_mid[led]
                    ref_w[i] = v_mid[led] * k_fol[i]
                    csp[i] = v_mid[led]
                body_gap = spacing - fc[F_BODY_REACH] + ex[i]
                ccap[i] = _min(v[led] + math.sqrt(2.0 * fc[F_CAP_BRAKE] * _max(body_gap - fc[F_MIN_GAP], 0.0)), bound_fol[i])
        # the control step: controller, guard, limits, arc
        for i in range(n):
            g = gust[sub, i] if gusty else 0.0
            x[i], y[i], th[i], v[i], w[i] = _agv_step(code, p, ctrl_state, lim, x[i], y[i], th[i], v[i], w[i], i, ex[i],
                                                      ey[i], eth[i], ref_v[i], ref_w[i], off[i], csp[i], dt, ccap[i],
                                                      fifo, d, False, False, 0.0, speed_factor, yaw_factor, g)
            dist[i] += abs(v[i]) * dt
            s_vl[i] = s_vl[i] + v_mid[i] * dt


@njit(cache=True, error_model="numpy")
def body_samples(x_front, y_front, heading, length, n_seg):
    """`portsim.cosim.traffic.body_samples` (n_seg + 1 points per body from front to rear bumper)."""
    nv = x_front.shape[0]
    xs = np.empty(nv * (n_seg + 1))
    ys = np.empty(nv * (n_seg + 1))
    owner = np.empty(nv * (n_seg + 1), np.int64)
    for i in range(nv):
        c, s = math.cos(heading[i]), math.sin(heading[i])
        for k in range(n_seg + 1):
            d = length[i] * (k / n_seg)
            xs[i * (n_seg + 1) + k] = x_front[i] - d * c
            ys[i * (n_seg + 1) + k] = y_front[i] - d * s
            owner[i * (n_seg + 1) + k] = i
    return xs, ys, owner


# ---------------------------------------------------------------------------- body outlines
@njit(cache=True, error_model="numpy")
def _corners(x, y, th, length, width, out_x, out_y):
    """`geometry.body_corners(x, y, th, length, 0.0, width)`: the front bumper is the reference."""
    c, s = math.cos(th), math.sin(th)
    hw = 0.5 * width
    rear = -length
    lx = (rear, 0.0, 0.0, rear)
    ly = (-hw, -hw, hw, hw)
    for k in range(4):
        out_x[k] = x + c * lx[k] - s * ly[k]
        out_y[k] = y + s * lx[k] + c * ly[k]


@njit(cache=True, error_model="numpy")
def _sat_separation(ax, ay, bx, by):
    """`geometry._sat_separation` of two rectangles (4 corners each), operation for operation."""
    best = -np.inf
    for side in range(2):
        px, py = (ax, ay) if side == 0 else (bx, by)
        for k in range(4):
            ex, ey = px[(k + 1) % 4] - px[k], py[(k + 1) % 4] - py[k]
            n0, n1 = ey, -ex
            norm = math.sqrt(n0 * n0 + n1 * n1)
            n0, n1 = n0 / norm, n1 / norm
            a_lo, a_hi, b_lo, b_hi = np.inf, -np.inf, np.inf, -np.inf
            for m in range(4):
                pa = n0 * ax[m] + n1 * ay[m]
                pb = n0 * bx[m] + n1 * by[m]
                a_lo, a_hi = _min(a_lo, pa), _max(a_hi, pa)
                b_lo, b_hi = _min(b_lo, pb), _max(b_hi, pb)
            best = _max(best, _max(b_lo - a_hi, a_lo - b_hi))
    return best


@njit(cache=True, error_model="numpy")
def body_overlaps(x_front, y_front, heading, length, width):
    """`geometry.body_overlaps` (no exemptions): (i, j, clearance) of every overlapping pair, i < j in
    lexicographic order. Bounding circles are swept along x (bodies sorted by their centres' x), so
    only pairs closer than two radii in x are visited: the cost grows with the fleet, not its square.
    An overlap's clearance is the SAT separation, as in the numpy reference."""
    n = x_front.shape[0]
    cx, cy, r = np.empty(n), np.empty(n), np.empty(n)
    kx, ky = np.empty((n, 4)), np.empty((n, 4))
    r_max = 0.0
    for i in range(n):
        cx[i] = x_front[i] + (-0.5 * length[i]) * math.cos(heading[i])
        cy[i] = y_front[i] + (-0.5 * length[i]) * math.sin(heading[i])
        r[i] = 0.5 * math.sqrt(length[i] * length[i] + width[i] * width[i])
        r_max = _max(r_max, r[i])
        _corners(x_front[i], y_front[i], heading[i], length[i], width[i], kx[i], ky[i])
    order = np.argsort(cx)
    ii, jj, cc = np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n)
    m = 0
    for a in range(n):
        i = order[a]
        for b in range(a + 1, n):
            j = order[b]
            if cx[j] - cx[i] >= 2.0 * r_max:
                break
            reach = r[i] + r[j]
            if (cx[i] - cx[j]) ** 2 + (cy[i] - cy[j]) ** 2 >= reach * reach:
                continue
            lo, hi = min(i, j), max(i, j)
            sep = _sat_separation(kx[lo], ky[lo], kx[hi], ky[hi])
            if sep < 0.0:
                if m == ii.shape[0]:  # more overlaps than bodies: room for twice as many
                    ii, jj, cc = np.concatenate((ii, ii)), np.concatenate((jj, jj)), np.concatenate((cc, cc))
                ii[m], jj[m], cc[m] = lo, hi, sep
                m += 1
    pick = np.argsort(ii[:m] * n + jj[:m])
    return ii[:m][pick], jj[:m][pick], cc[:m][pick]


# ---------------------------------------------------------------------------- traffic
GRID_KEY_BASE = 1 << 21  # cell keys: (ix + base) * 2 base + (iy + base); cells of ~47 m: any terminal fits


@njit(cache=True, error_model="numpy")
def _cell_key(ix, iy):
    return (ix + GRID_KEY_BASE) * (2 * GRID_KEY_BASE) + (iy + GRID_KEY_BASE)


@njit(cache=True, error_model="numpy")
def gap_ahead(bank_s, bank_table, bank_offset, hint, s_front, half_width, ox, oy, ohw, oowner, me, active,
              lookahead_m, step_m, margin_m):
    """`portsim.cosim.traffic.gap_ahead` with the obstacle samples in a uniform grid (cells of the
    look-ahead reach): each unit visits only the samples in the 3 x 3 cells around the start of its
    window, so the cost grows with the fleet, not its square. `hint` (N,): bank segment near each
    unit's front (the fleet's cached index)."""
    n = s_front.shape[0]
    gap = np.full(n, np.inf)
    k = ox.shape[0]
    if k == 0:
        return gap
    n_w = int(lookahead_m / step_m)
    steps = np.empty(n_w)
    for w in range(n_w):
        steps[w] = (w + 1) * step_m
    reach = lookahead_m + 2.0 * step_m
    reach2 = reach ** 2
    order, skeys = _sample_grid(ox, oy, reach)
    near = np.empty(k, np.int64)
    wx, wy = np.empty(n_w), np.empty(n_w)
    for u in range(n):
        if not active[u]:
            continue
        j = hint[u]
        have_window = False
        x_lo, x_hi, y_lo, y_hi = 0.0, 0.0, 0.0, 0.0
        g = bank_offset[u] + (s_front[u] + steps[0])
        j = _seek(bank_s, g, j)
        wt = _weight(bank_s, g, j)
        wx[0], wy[0] = _row(bank_table, 0, j, wt), _row(bank_table, 1, j, wt)
        for q in range(_samples_near(order, skeys, wx[0], wy[0], reach, near)):
            c = near[q]
            if oowner[c] == me[u]:
                continue
            if not (wx[0] - ox[c]) ** 2 + (wy[0] - oy[c]) ** 2 < reach2:
                continue
            if not have_window:  # the rest of the window, once something is near, and its bounding box
                jj = j
                x_lo, x_hi, y_lo, y_hi = wx[0], wx[0], wy[0], wy[0]
                for w in range(1, n_w):
                    g = bank_offset[u] + (s_front[u] + steps[w])
                    jj = _seek(bank_s, g, jj)
                    wt = _weight(bank_s, g, jj)
                    wx[w], wy[w] = _row(bank_table, 0, jj, wt), _row(bank_table, 1, jj, wt)
                    x_lo, x_hi = min(x_lo, wx[w]), max(x_hi, wx[w])
                    y_lo, y_hi = min(y_lo, wy[w]), max(y_hi, wy[w])
                have_window = True
            corridor = half_width[u] + ohw[c] + margin_m
            # farther than the corridor from the window's box (with a margin over rounding): from every
            # window point too, so it cannot stop the unit (the scan below would find best >= corridor^2)
            out = corridor + 1e-6
            if ox[c] < x_lo - out or ox[c] > x_hi + out or oy[c] < y_lo - out or oy[c] > y_hi + out:
                continue
            best = np.inf
            jb = 0
            for w in range(n_w):
                d2 = (wx[w] - ox[c]) ** 2 + (wy[w] - oy[c]) ** 2
                if d2 < best:
                    best = d2
                    jb = w
            if best < corridor ** 2:
                gap[u] = _min(gap[u], steps[jb] - 0.5 * step_m)
    return gap


@njit(cache=True, error_model="numpy")
def _sample_grid(ox, oy, cell_m):
    """The samples sorted by their cell of a uniform grid of `cell_m`: (order, sorted keys)."""
    keys = np.empty(ox.shape[0], np.int64)
    for c in range(ox.shape[0]):
        keys[c] = _cell_key(int(math.floor(ox[c] / cell_m)), int(math.floor(oy[c] / cell_m)))
    order = np.argsort(keys)
    return order, keys[order]


@njit(cache=True, error_model="numpy")
def _samples_near(order, skeys, x, y, cell_m, out):
    """The samples in the 3 x 3 cells around (x, y) (every sample within `cell_m` of it, and some
    further) into out[:m], cell by cell; returns m."""
    gx, gy = int(math.floor(x / cell_m)), int(math.floor(y / cell_m))
    m = 0
    for dx in range(-1, 2):
        for dy in range(-1, 2):
            key = _cell_key(gx + dx, gy + dy)
            lo = np.searchsorted(skeys, key, side="left")
            hi = np.searchsorted(skeys, key, side="right")
            for q in range(lo, hi):
                out[m] = order[q]
                m += 1
    return m


@njit(cache=True, error_model="numpy")
def fleet_gap_ahead(bank_s, bank_table, bank_offset, hint, x_front, y_front, heading, s_vl, leader_of, partner, parked,
                    active, length_m, front_overhang_m, half_width_m, n_seg, lookahead_m, step_m, margin_m,
                    x, y, th, follower, wheelbase_m, rear_overhang_m, spacing_m, reach_m, closer_m):
    """The gap ahead of every driver of the fleet in one call, as `AgvFleet.traffic_gap` composes it
    in numpy: each body's owner (its driver; a joining follower's is the leader it joins), the
    centre-line samples of the bodies on the road (`body_samples`), and `gap_ahead` from every
    active driver's front (front axle + `front_overhang_m`) against the samples of other owners, and
    no more than its `swept_gap` (the poses x, y, th of the fleet's control points)."""
    n = x_front.shape[0]
    owner = np.empty(n, np.int64)
    m = 0
    for i in range(n):
        owner[i] = leader_of[i] if leader_of[i] >= 0 else i
        if partner[i] >= 0:
            owner[i] = partner[i]
        if not parked[i]:
            m += 1
    on = np.empty(m, np.int64)
    m = 0
    for i in range(n):
        if not parked[i]:
            on[m] = i
            m += 1
    xs, ys, sv = body_samples(x_front[on], y_front[on], heading[on], np.full(m, length_m), n_seg)
    s_owner = np.empty(sv.shape[0], np.int64)
    for q in range(sv.shape[0]):
        s_owner[q] = owner[on[sv[q]]]
    s_front = np.empty(n)
    drive = np.empty(n, np.bool_)
    for i in range(n):
        s_front[i] = s_vl[i] + front_overhang_m
        drive[i] = active[i] and leader_of[i] < 0 and not parked[i]
    gap = gap_ahead(bank_s, bank_table, bank_offset, hint, s_front, np.full(n, half_width_m), xs, ys,
                    np.full(xs.shape[0], half_width_m), s_owner, owner, drive, lookahead_m, step_m, margin_m)
    m_idle = 0
    for q in range(m):
        if not active[owner[on[q]]]:
            m_idle += 1
    body_ax, body_ay, body_bx, body_by = np.empty(m_idle), np.empty(m_idle), np.empty(m_idle), np.empty(m_idle)
    body_owner = np.empty(m_idle, np.int64)
    b = 0
    for q in range(m):  # the bodies of units without a trip (docked, in service, waiting)
        i = on[q]
        if active[owner[i]]:
            continue
        body_ax[b], body_ay[b], body_bx[b], body_by[b] = _body_segment(x_front[i], y_front[i], heading[i], length_m, 0.0)
        body_owner[b] = owner[i]
        b += 1
    swept = swept_gap(bank_s, bank_table, bank_offset, hint, x, y, th, s_vl, follower, drive, owner, body_ax, body_ay,
                      body_bx, body_by, body_owner, half_width_m, wheelbase_m, front_overhang_m, rear_overhang_m,
                      spacing_m, lookahead_m, step_m, margin_m, reach_m, closer_m)
    for i in range(n):
        gap[i] = _min(gap[i], swept[i])
    return gap


@njit(cache=True, error_model="numpy")
def _segment_d2(px, py, ax, ay, bx, by):
    """`portsim.cosim.traffic._segment_d2` of one point and one segment."""
    ex, ey = bx - ax, by - ay
    t = _min(_max(((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey), 0.0), 1.0)
    qx, qy = ax + t * ex - px, ay + t * ey - py
    return qx * qx + qy * qy


@njit(cache=True, error_model="numpy")
def _segment_pair_d2(ax, ay, bx, by, cx, cy, dx, dy):
    """`portsim.cosim.traffic.segment_pair_d2` of two segments."""
    d2 = _min(_min(_segment_d2(cx, cy, ax, ay, bx, by), _segment_d2(dx, dy, ax, ay, bx, by)),
              _min(_segment_d2(ax, ay, cx, cy, dx, dy), _segment_d2(bx, by, cx, cy, dx, dy)))
    o1 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    o2 = (bx - ax) * (dy - ay) - (by - ay) * (dx - ax)
    o3 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
    o4 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
    if o1 * o2 < 0.0 and o3 * o4 < 0.0:
        return 0.0
    return d2


@njit(cache=True, error_model="numpy")
def _body_segment(x, y, th, behind_m, ahead_m):
    """`traffic.body_segments` of one body: (ax, ay, bx, by)."""
    ux, uy = math.cos(th), math.sin(th)
    return x - behind_m * ux, y - behind_m * uy, x + ahead_m * ux, y + ahead_m * uy


@njit(cache=True, error_model="numpy")
def _window_bodies(bank_s, bank_table, offset, hint, s_m, back_m, step_m, n_w, behind_m, ahead_m, ax, ay, bx, by):
    """`traffic.body_segments` of one body along a unit's window, columns 1..n_w (column 0, where it
    is now, is the caller's): column w with its control point on the path at s_m + w step_m - back_m
    (not before the path's start), along the path's heading there."""
    j = hint
    for w in range(1, n_w + 1):
        g = offset + _max(s_m + w * step_m - back_m, 0.0)
        j = _seek(bank_s, g, j)
        wt = _weight(bank_s, g, j)
        ph = _row(bank_table, 2, j, wt)
        ax[w], ay[w], bx[w], by[w] = _body_segment(_row(bank_table, 0, j, wt), _row(bank_table, 1, j, wt), ph,
                                                   behind_m, ahead_m)


@njit(cache=True, error_model="numpy")
def swept_gap(bank_s, bank_table, bank_offset, hint, x, y, th, s_vl, follower, drive, me, body_ax, body_ay, body_bx,
              body_by, oowner, half_width_m, wheelbase_m, front_overhang_m, rear_overhang_m, spacing_m, lookahead_m,
              step_m, margin_m, reach_m, closer_m):
    """`portsim.cosim.traffic.swept_gap` of the bodies `AgvFleet.swept_segments` predicts (the
    driver's, front axle on its path; its follower's, rear axle on the path `spacing_m` behind;
    each along the path's tangent) against the other owners' bodies (centre lines a -> b), their centres in a
    grid of cells of `reach_m`: a unit's window is built only once a body is near."""
    n = s_vl.shape[0]
    gap = np.full(n, np.inf)
    k = body_ax.shape[0]
    if k == 0:
        return gap
    n_w = int(lookahead_m / step_m)
    ox, oy = np.empty(k), np.empty(k)
    for c in range(k):
        ox[c], oy[c] = 0.5 * (body_ax[c] + body_bx[c]), 0.5 * (body_ay[c] + body_by[c])
    order, skeys = _sample_grid(ox, oy, reach_m)
    near = np.empty(k, np.int64)
    ahead = wheelbase_m + front_overhang_m  # a follower's body ahead of its rear axle
    behind = wheelbase_m + rear_overhang_m  # a driver's body behind its front axle
    corridor = half_width_m + half_width_m + margin_m
    lax, lay, lbx, lby = np.empty(n_w + 1), np.empty(n_w + 1), np.empty(n_w + 1), np.empty(n_w + 1)
    fax, fay, fbx, fby = np.empty(n_w + 1), np.empty(n_w + 1), np.empty(n_w + 1), np.empty(n_w + 1)
    for u in range(n):
        if not drive[u]:
            continue
        lax[0], lay[0], lbx[0], lby[0] = _body_segment(x[u], y[u], th[u], behind, front_overhang_m)
        f = follower[u]
        have_window = False
        for q in range(_samples_near(order, skeys, lbx[0], lby[0], reach_m, near)):
            c = near[q]
            if oowner[c] == me[u]:
                continue
            if not (lbx[0] - ox[c]) ** 2 + (lby[0] - oy[c]) ** 2 < reach_m ** 2:
                continue
            if not have_window:  # the unit's predicted bodies, once something is near
                _window_bodies(bank_s, bank_table, bank_offset[u], hint[u], s_vl[u], 0.0, step_m, n_w, behind,
                               front_overhang_m, lax, lay, lbx, lby)
                if f >= 0:
                    fax[0], fay[0], fbx[0], fby[0] = _body_segment(x[f], y[f], th[f], rear_overhang_m, ahead)
                    _window_bodies(bank_s, bank_table, bank_offset[u], hint[u], s_vl[u], spacing_m, step_m, n_w,
                                   rear_overhang_m, ahead, fax, fay, fbx, fby)
                have_window = True
            limit2 = -1.0
            for w in range(n_w + 1):
                d2 = _segment_pair_d2(lax[w], lay[w], lbx[w], lby[w], body_ax[c], body_ay[c], body_bx[c], body_by[c])
                if f >= 0:
                    d2 = _min(d2, _segment_pair_d2(fax[w], fay[w], fbx[w], fby[w], body_ax[c], body_ay[c], body_bx[c],
                                                   body_by[c]))
                if w == 0:
                    threshold = _min(corridor, math.sqrt(d2) - closer_m)
                    limit2 = threshold * threshold if threshold > 0.0 else -1.0
                elif d2 < limit2:
                    gap[u] = _min(gap[u], w * step_m - 0.5 * step_m)
                    break
    return gap


@njit(cache=True, error_model="numpy")
def _reservation_cursor(u, rear, reach, span_lo, span_hi, span_junction, span_in, span_out, holder, cur_valid,
                        cur_start, cur_rear, cur_next):
    """`JunctionReservations._near` for unit u: moves its cursor past the spans its rear has left
    and it does not hold, in place; returns the end (exclusive, from span_lo[u]) of the spans
    whose entry is within `reach`, which start at cur_start[u]."""
    if not cur_valid[u] or rear < cur_rear[u]:  # a new route, or a longer unit (coupled)
        cur_valid[u] = True
        cur_start[u] = 0
    lo, m = span_lo[u], span_hi[u] - span_lo[u]
    start = cur_start[u]
    while start < m and span_out[lo + start] < rear and holder[span_junction[lo + start]] != u:
        start += 1  # left behind and not held: never wanted again while the rear only grows
    cur_start[u], cur_rear[u] = start, rear
    cur_next[u] = span_in[lo + start] if start < m else np.inf
    end = start
    while end < m and not span_in[lo + end] > reach:
        end += 1
    return end


@njit(cache=True, error_model="numpy")
def reserve_junctions(released, s_front, s_rear, gap, span_lo, span_hi, span_junction, span_in, span_out,
                      holder, cur_valid, cur_start, cur_rear, cur_next, refused_since, step, request_m, stop_line_m):
    """`portsim.cosim.traffic.JunctionReservations.update_all`: `JunctionReservations.release` for
    each unit of `released` (the trips' order), then `update` for each in the order of
    `RequestQueue.order` (the first to ask gets a junction), and `RequestQueue.note`; state in
    arrays, in place: unit u's spans are span_lo[u]:span_hi[u] of the span tables, in order of
    entry; `holder` (J,) the unit holding each junction (-1 none); the cursor (`cur_*`, per unit):
    valid, the first span its rear has not left, its rear at the last update, that span's entry;
    `refused_since` (N,) the step of each unit's first refusal (-1 none), `step` this one.
    Returns the stop distance per unit (N,), inf where none."""
    for q in range(released.shape[0]):
        u = released[q]
        front, rear = s_front[u], s_rear[u]
        reach = front + request_m + 1.0
        if cur_valid[u] and rear >= cur_rear[u] and cur_next[u] > reach:
            continue  # nothing near, nothing held
        end = _reservation_cursor(u, rear, reach, span_lo, span_hi, span_junction, span_in, span_out, holder,
                                  cur_valid, cur_start, cur_rear, cur_next)
        for k in range(span_lo[u] + cur_start[u], span_lo[u] + end):
            if holder[span_junction[k]] == u and rear > span_out[k]:
                holder[span_junction[k]] = -1
    # the refused first, earliest refusal first, else the trips' order: a stable insertion sort
    m = released.shape[0]
    units, keys = released.copy(), np.empty(m, np.int64)
    for q in range(m):
        keys[q] = refused_since[released[q]] if refused_since[released[q]] >= 0 else step + 1
    for q in range(1, m):
        key, u, r = keys[q], units[q], q - 1
        while r >= 0 and keys[r] > key:
            keys[r + 1], units[r + 1] = keys[r], units[r]
            r -= 1
        keys[r + 1], units[r + 1] = key, u
    stops = np.full(s_front.shape[0], np.inf)
    for q in range(units.shape[0]):
        u = units[q]
        front, rear = s_front[u], s_rear[u]
        reach = front + request_m + 1.0
        if cur_valid[u] and rear >= cur_rear[u] and cur_next[u] > reach:
            cur_rear[u] = rear  # the next span starts beyond reach: nothing to release or to ask for
            continue
        end = _reservation_cursor(u, rear, reach, span_lo, span_hi, span_junction, span_in, span_out, holder,
                                  cur_valid, cur_start, cur_rear, cur_next)
        lo, start = span_lo[u], cur_start[u]
        if end == start:
            continue
        for k in range(lo + start, lo + end):
            if holder[span_junction[k]] == u and rear > span_out[k]:
                holder[span_junction[k]] = -1
        ask = min(request_m, gap[u])  # as Python's min (the first on a tie)
        wanted = np.zeros(end - start, np.bool_)
        blocked = False
        for k in range(start, end):
            s_in, s_out = span_in[lo + k], span_out[lo + k]
            if (s_out > rear and s_in - front <= ask and s_in > front - 1e-9) or (s_in <= front and front < s_out):
                wanted[k - start] = True
                h = holder[span_junction[lo + k]]
                blocked = blocked or (s_in > front and h != -1 and h != u)  # one it is in: no stop line
        if not blocked:
            for k in range(start, end):
                if wanted[k - start] and (holder[span_junction[lo + k]] == -1 or holder[span_junction[lo + k]] == u):
                    holder[span_junction[lo + k]] = u
            continue
        for k in range(start, end):  # the free ones it stands in are its own
            if wanted[k - start] and span_in[lo + k] <= front and holder[span_junction[lo + k]] == -1:
                holder[span_junction[lo + k]] = u
        first_in = np.inf
        for k in range(start, end):
            if wanted[k - start] and span_in[lo + k] > front and holder[span_junction[lo + k]] != u:
                first_in = min(first_in, span_in[lo + k])
        stops[u] = first_in - stop_line_m - front
    for q in range(m):  # refused: since its first refusal; through: out of the queue
        u = units[q]
        if stops[u] < np.inf:
            if refused_since[u] < 0:
                refused_since[u] = step
        else:
            refused_since[u] = -1
    return stops


@njit(cache=True, error_model="numpy")
def traffic_caps(gap, stops, extra_cap, standstill_m, brake):
    """`portsim.cosim.traffic.traffic_caps`, operation for operation."""
    n = gap.shape[0]
    stop_line, hold_cap, cap = np.empty(n, np.bool_), np.empty(n), np.empty(n)
    two_b = 2.0 * brake
    for i in range(n):
        gap_cap = math.sqrt(two_b * _max(gap[i] - standstill_m, 0.0))
        stop_cap = math.sqrt(two_b * _max((stops[i] + standstill_m) - standstill_m, 0.0))
        stop_line[i] = stop_cap < gap_cap
        hold_cap[i] = _min(gap_cap, stop_cap)
        cap[i] = _min(hold_cap[i], extra_cap[i])
    return stop_line, hold_cap, cap


# ---------------------------------------------------------------------------- route planning
# C's pow, as numpy's float64 scalar `x ** 2` calls it (it differs from x * x in the last bit in
# about 1 case in 1000, so the compiled profile must square the same way to match). Called by
# glibc's alias of pow, `powf64`, as an external symbol: a ctypes pointer is an address of this
# process, so a kernel holding one cannot be cached and was compiled again at every start (0.66 s
# of CPU, measured), and LLVM knows `pow` by name and would fold pow(x, 2.0) into x * x.
_libm = ctypes.CDLL(ctypes.util.find_library("m"))
POW_CACHED = hasattr(_libm, "powf64")  # glibc >= 2.27; elsewhere the uncached ctypes call
if POW_CACHED:
    import llvmlite.binding as _llvm
    from numba import types as _types

    _llvm.load_library_permanently(ctypes.util.find_library("m"))
    _c_pow = _types.ExternalFunction("powf64", _types.float64(_types.float64, _types.float64))
else:
    _c_pow = _libm.pow
    _c_pow.restype = ctypes.c_double
    _c_pow.argtypes = (ctypes.c_double, ctypes.c_double)


@njit(cache=POW_CACHED)
def _square_like_numpy_scalar(x):
    return _c_pow(x, 2.0)


@njit(cache=POW_CACHED)
def speed_profile_passes(v, s, ds, i_start, i_stop, s_stop, accel, decel):
    """The forward (acceleration) and backward (braking) passes of `paths.speed_profile`, in place
    (Python's min / max: on a tie the first).

    A sample no faster than the one it is reached from keeps its speed without the square root:
    sqrt(pow(u, 2) + q) >= u whenever q > 1e-12 u^2 (pow is within an ulp), so the pass would not
    lower it; pow, most of the passes' time, is then skipped (the same numbers, bit for bit)."""
    n = v.shape[0]
    for i in range(i_start, n - 1):
        u = v[i]
        q = 2.0 * accel * ds[i]
        if v[i + 1] <= u and q > 1e-12 * u * u:
            continue
        c = math.sqrt(_square_like_numpy_scalar(u) + q)
        if c < v[i + 1]:
            v[i + 1] = c
    for i in range(min(i_stop, n - 1) - 1, -1, -1):
        remaining = s_stop - s[i]
        if 0.0 > remaining:
            remaining = 0.0
        m = v[i]
        u = v[i + 1]
        q = 2.0 * decel * ds[i]
        if not (m <= u and q > 1e-12 * u * u):
            b = math.sqrt(_square_like_numpy_scalar(u) + q)
            if b < m:
                m = b
        c = math.sqrt(2.0 * decel * remaining)
        if c < m:
            m = c
        v[i] = m


def load_target() -> None:
    """numba's CPU target (its typing and lowering registries), which a process loads at its first
    compiled call (about 0.5 s of CPU), loaded now by the profile passes on two samples, typed as
    a run calls them (a route's read-only arc lengths): a process forked after this inherits it
    (`terminal.run.run_fleets`)."""
    v, s = np.zeros(2), np.array([0.0, 1.0])
    s.setflags(write=False)
    speed_profile_passes(v, s, np.diff(s), 0, 1, 1.0, 1.0, 1.0)
