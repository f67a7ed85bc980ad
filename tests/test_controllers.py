"""SMC (Con1) and incremental PID (Con2) of portsim.core.controllers: convergence, Lyapunov decrease,
reaching law, PID equivalence, factory validation."""
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from portsim.core.controllers import PidGains, SmcGains, make_controller, sliding_surfaces
from portsim.core.formation import TrackingError, tracking_error
from portsim.core.kinematics import ActuatorLimits, integrate_pose, limit_commands
from portsim.paper.scenario import load_paper_scenario

ROOT = Path(__file__).resolve().parent.parent
DT = 0.01  # [s] 100 Hz
S3_GAINS = SmcGains(eps1=0.01, eps2=0.01, xi1=0.001, xi2=0.01, k1=1.5, k2=1.5)  # spec section 6, Con1
# no actuator saturation: every bound far outside what the loop asks for
WIDE = ActuatorLimits(speed_min_mps=-100.0, speed_max_mps=100.0, steer_max_rad=1.55, accel_min_mps2=-1e9,
                      accel_max_mps2=1e9, ang_accel_max_radps2=1e9)


def _pose_with_error(x_e, y_e, theta_e, ref=(0.0, 0.0, 0.0)):
    """Follower pose whose Eq. 9 error against `ref` is (x_e, y_e, theta_e)."""
    xr, yr, thr = ref
    th = thr - theta_e
    c, s = math.cos(th), math.sin(th)
    return xr - (c * x_e - s * y_e), yr - (s * x_e + c * y_e), th


def _track_straight(gains, limits, e0, v_ref=5.0, t_end=20.0, dt=DT):
    """One follower tracking a straight-line unicycle reference at v_ref; errors at every sample."""
    ctrl = make_controller("smc", asdict(gains), limits, dt)
    state = ctrl.init_state(1)
    xr, yr, thr = np.zeros(1), np.zeros(1), np.zeros(1)
    xf, yf, thf = (np.array([c]) for c in _pose_with_error(*e0))
    vf, wf = np.array([v_ref]), np.zeros(1)
    out = []
    for _ in range(int(round(t_end / dt))):
        e = tracking_error(xr, yr, thr, xf, yf, thf)
        out.append((e.x_e[0], e.y_e[0], e.theta_e[0]))
        v_cmd, w_cmd, state = ctrl.command(state, e, v_ref, 0.0, dt, speed_mps=vf, omega_radps=wf)
        vf, wf = limit_commands(v_cmd, w_cmd, vf, wf, limits, dt)
        xf, yf, thf = integrate_pose(xf, yf, thf, vf, wf, dt)
        xr, yr, thr = integrate_pose(xr, yr, thr, v_ref, 0.0, dt)
    e = tracking_error(xr, yr, thr, xf, yf, thf)
    out.append((e.x_e[0], e.y_e[0], e.theta_e[0]))
    return np.array(out)


def test_smc_converges_from_small_offsets_with_s3_limits():
    # S3's actuator limits as the scenario file sets them (ang. accel "implied" -> unlimited; spec
    # section 7: with the literal 0.25 rad/s^2 this law diverges, which is not what is tested here)
    limits = load_paper_scenario(ROOT / "scenarios/paper/S3.toml").config.follower_limits
    errs = _track_straight(S3_GAINS, limits, (0.3, 0.2, 0.05))
    x_e, y_e, th_e = errs[-1]
    # the brief's docking-grade bounds: 1 mm / 1 mrad after 20 s (the run reaches them near 3.3 s,
    # after which the errors decay exponentially to rounding level)
    assert abs(x_e) < 1e-3 and abs(y_e) < 1e-3 and abs(th_e) < 1e-3


def test_lyapunov_non_increasing_and_reaching_law_without_saturation():
    v_ref = 5.0
    errs = _track_straight(S3_GAINS, WIDE, (0.3, 0.2, 0.05), v_ref=v_ref)
    s1, s2 = sliding_surfaces(TrackingError(errs[:, 0], errs[:, 1], errs[:, 2]), v_ref)
    V = 0.5 * (s1 ** 2 + s2 ** 2)
    dV = np.diff(V)
    # relative slack 1e-9 for the discrete step; absolute 1e-24: once V is that small the errors are
    # ~1e-12 m, the rounding level of poses ~100 m from the origin, and V just jitters
    assert np.all(dV <= 1e-9 * V[:-1] + 1e-24)
    assert V[0] > 0.3 and V[-1] < 1e-20  # it does go somewhere: 0.39 -> rounding level


def _reaching_law_residual(dt):
    errs = _track_straight(S3_GAINS, WIDE, (0.3, 0.2, 0.05), t_end=2.0, dt=dt)
    s1, s2 = sliding_surfaces(TrackingError(errs[:, 0], errs[:, 1], errs[:, 2]), 5.0)
    g = S3_GAINS
    res = []
    for s, eps, xi, k in ((s1, g.eps1, g.xi1, g.k1), (s2, g.eps2, g.xi2, g.k2)):
        law = -eps * s[:-1] / (np.abs(s[:-1]) + xi) - k * s[:-1]
        res.append(np.max(np.abs(np.diff(s) / dt - law)))
    return np.array(res)


def test_sliding_surface_rate_matches_reaching_law_to_first_order():
    r_coarse, r_fine = _reaching_law_residual(0.01), _reaching_law_residual(0.001)
    # first order in dt: the forward-difference residual scales with dt, so 10x smaller dt gives
    # 10x smaller residual; 0.09..0.11 allows the O(dt^2) remainder (measured ratio 0.0996 / 0.112)
    # and rejects a constant (order-0) mismatch, which would leave the ratio near 1
    ratio = r_fine / r_coarse
    assert np.all((ratio > 0.08) & (ratio < 0.12)), ratio
    # and the coarse residual is small against the rate itself (|s1'| reaches 1.26 1/s)
    assert r_coarse[0] < 0.1 and r_coarse[1] < 0.01


def _reaching_law_time(s, s0, eps, xi, k):
    """Closed-form time to go from s0 to s (0 < s <= s0) under s' = -eps s/(s+xi) - k s.

    With c = k xi + eps:  t(s) = (xi/c) ln(s0/s) + (eps/(c k)) ln((k s0 + c)/(k s + c)).
    """
    c = k * xi + eps
    return (xi / c) * np.log(s0 / s) + (eps / (c * k)) * np.log((k * s0 + c) / (k * s + c))


def test_longitudinal_case_follows_reaching_law_solution():
    g = S3_GAINS
    s0, t_end = 0.3, 5.0
    errs = _track_straight(g, WIDE, (s0, 0.0, 0.0), v_ref=5.0, t_end=t_end)
    # a straight longitudinal case stays longitudinal: no steering appears (exact zeros)
    assert np.all(errs[:, 1] == 0.0) and np.all(errs[:, 2] == 0.0)
    s = errs[:, 0]
    # discrete dynamics are exactly forward Euler of the reaching law (v constant over each step);
    # 1e-12: rounding of positions ~25 m from the origin
    euler = [s0]
    for _ in range(len(s) - 1):
        z = euler[-1]
        euler.append(z + DT * (-g.eps2 * z / (abs(z) + g.xi2) - g.k2 * z))
    np.testing.assert_allclose(s, euler, atol=1e-12)
    # against the continuous solution: bisect t(s) = t_k for every sample
    t = np.arange(len(s)) * DT
    lo, hi = np.full_like(t, 1e-300), np.full_like(t, s0)
    for _ in range(200):
        mid = np.sqrt(lo * hi)  # bisection in log space, s spans many decades
        late = _reaching_law_time(mid, s0, g.eps2, g.xi2, g.k2) > t
        lo, hi = np.where(late, mid, lo), np.where(late, hi, mid)
    exact = np.sqrt(lo * hi)
    # forward Euler's global relative error for s' = -lam s is ~ lam^2 t dt / 2; the effective rate
    # lam = eps/(|s|+xi) + k is at most k + eps/xi = 2.5 1/s, so at t = 5 s the bound is 0.16 relative
    lam_max = g.k2 + g.eps2 / g.xi2
    rel_bound = 0.5 * lam_max ** 2 * t * DT
    assert np.all(np.abs(s - exact) <= rel_bound * exact + 1e-15)
    # and the run covers a real decay: the solution falls from 0.3 m to ~8e-6 m by 5 s
    assert exact[-1] < 1e-3 and s[-1] < 1e-3


def _positional_pid(e, kp, ki, kd, T):
    """u_k = Kp e_k + Ki T sum_{j<=k} e_j + Kd (e_k - e_{k-1}) / T, no derivative kick at k = 0."""
    e = np.asarray(e)
    de = np.diff(e, prepend=e[0])
    return kp * e + ki * T * np.cumsum(e) + kd * de / T


def _pid_outputs(errs_x, errs_w_y, gains, T):
    ctrl = make_controller("pid", asdict(gains), dt_s=T)
    state = ctrl.init_state(1)
    uv, uw = [], []
    for ex, ey in zip(errs_x, errs_w_y):
        # theta_e = 0, so the lateral loop's error is y_e itself; references 0 -> outputs are u
        v, w, state = ctrl.command(state, TrackingError(np.array([ex]), np.array([ey]), np.array([0.0])), 0.0, 0.0, T,
                                   speed_mps=np.zeros(1), omega_radps=np.zeros(1))
        uv.append(v[0])
        uw.append(w[0])
    return np.array(uv), np.array(uw)


def _pid_case():
    rng = np.random.default_rng(11)
    ex = np.cumsum(rng.normal(0, 0.05, 400)) + 0.8
    ey = np.cumsum(rng.normal(0, 0.02, 400)) - 0.3
    return ex, ey, PidGains(), DT


def test_incremental_pid_equals_positional_pid():
    ex, ey, g, T = _pid_case()
    uv, uw = _pid_outputs(ex, ey, g, T)
    # 1e-9: 400 incremental additions of terms up to Kd/T e ~ 2 accumulate ~1e-13 rounding
    np.testing.assert_allclose(uv, _positional_pid(ex, g.kp_long, g.ki_long, g.kd_long, T), atol=1e-9)
    np.testing.assert_allclose(uw, _positional_pid(ey, g.kp_lat, g.ki_lat, g.kd_lat, T), atol=1e-9)


def test_pid_lateral_error_uses_preview_point():
    g = PidGains(preview_m=5.0)
    ctrl = make_controller("pid", asdict(g), dt_s=DT)
    _, w, _ = ctrl.command(ctrl.init_state(1), TrackingError(np.array([0.0]), np.array([0.1]), np.array([0.02])), 0.0,
                           0.3, DT, speed_mps=np.zeros(1), omega_radps=np.zeros(1))
    # first output is (Kp_lat + Ki_lat T)(y_e + d sin theta_e) on top of the reference yaw rate
    # (a positional PID's first step, no derivative kick; rounding only)
    assert w[0] == pytest.approx(0.3 + (g.kp_lat + g.ki_lat * DT) * (0.1 + 5.0 * math.sin(0.02)), abs=1e-15)


def test_make_controller_rejects_bad_names_and_gains():
    assert make_controller("smc").name == "smc"
    assert make_controller("pid", {"kp_long": 0.0}).name == "pid"  # zero PID gain is allowed (>= 0)
    with pytest.raises(ValueError, match=r"unknown controller 'lqr' \(known: smc, pid, rac\)"):
        make_controller("lqr")
    with pytest.raises(ValueError, match=r"SMC gain k1 must be > 0"):
        make_controller("smc", {"k1": -1.0})
    with pytest.raises(ValueError, match=r"SMC gain xi2 must be > 0"):
        make_controller("smc", {"xi2": 0.0})
    with pytest.raises(ValueError, match=r"PID gain ki_lat must be >= 0"):
        make_controller("pid", {"ki_lat": -0.1})
    with pytest.raises(TypeError, match=r"kp_long"):  # a PID gain name is not an SMC gain
        make_controller("smc", {"kp_long": 1.0})


@pytest.mark.parametrize("lookahead_m", [None, 2.5])  # None: the default gains, L_d = 4.0 m
def test_rac_lateral_error_decays_per_lookahead_distance(lookahead_m):
    # the rac's surface psi = theta_c + atan(e_lat / L_d): started on it (psi = 0), a small lateral
    # offset decays as exp(-s / L_d) per distance travelled, at any speed (rac.py, "1. Lateral").
    # A 10 % change of L_d moves e(2 L_d) / e0 from 0.135 to 0.163 (issue 18's planted bug)
    v_ref, e0, dt = 2.0, 0.02, DT
    ctrl = make_controller("rac", {} if lookahead_m is None else {"lookahead_m": lookahead_m}, WIDE, dt)
    lookahead_m = 4.0 if lookahead_m is None else lookahead_m
    state = ctrl.init_state(1)
    theta_e = 0.0
    for _ in range(50):  # on the surface: theta_c = -atan(e_lat / L_d), e_lat = cos(theta_c) e0 when x_e = 0
        theta_e = -math.atan(math.cos(theta_e) * e0 / lookahead_m)
    xr, yr, thr = np.zeros(1), np.zeros(1), np.zeros(1)
    xf, yf, thf = (np.array([c]) for c in _pose_with_error(0.0, e0, theta_e))
    vf, wf = np.array([v_ref]), np.zeros(1)
    lateral = []
    for _ in range(int(round(3.0 * lookahead_m / v_ref / dt))):
        e = tracking_error(xr, yr, thr, xf, yf, thf)
        lateral.append(abs(float(yf[0] - yr[0])))  # the reference runs along y = 0
        v_cmd, w_cmd, state = ctrl.command(state, e, v_ref, 0.0, dt, speed_mps=vf, omega_radps=wf)
        vf, wf = limit_commands(v_cmd, w_cmd, vf, wf, WIDE, dt)
        xf, yf, thf = integrate_pose(xf, yf, thf, vf, wf, dt)
        xr, yr, thr = integrate_pose(xr, yr, thr, v_ref, 0.0, dt)
    s = v_ref * dt * np.arange(len(lateral))
    for k in (1.0, 2.0):
        got = np.interp(k * lookahead_m, s, lateral) / e0
        assert got == pytest.approx(math.exp(-k), rel=0.01), (k, got)  # measured within 0.6 %
