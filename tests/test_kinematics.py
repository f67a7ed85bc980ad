"""Exact arc integration and actuator limits (portsim.core.kinematics) against closed forms."""
import math

import numpy as np
import pytest

from portsim.core.kinematics import (ActuatorLimits, AgvState, front_axle, integrate_pose, limit_commands, rear_axle,
                                step)

DT = 0.01  # [s] the project's 100 Hz control period


@pytest.mark.parametrize("theta0", [0.0, 0.7, -2.3, math.pi, 3 * math.pi / 2])
def test_straight_line_one_call_and_many_steps(theta0):
    x0, y0 = 1.5, -4.0
    # one 2 s step: the omega = 0 branch (sinc(0) = 1) must give exactly v t along the heading;
    # atol 1e-9 as the brief asks, far above the ~1e-15 rounding of a single cos/sin product
    x, y, th = integrate_pose(x0, y0, theta0, 3.0, 0.0, 2.0)
    assert x == pytest.approx(x0 + 6.0 * math.cos(theta0), abs=1e-9)
    assert y == pytest.approx(y0 + 6.0 * math.sin(theta0), abs=1e-9)
    assert th == theta0  # no yaw rate: heading untouched, bit for bit
    # 200 steps of 10 ms: 200 roundings of ~1e-15 m each stay far below 1e-9
    x, y, th = x0, y0, theta0
    for _ in range(200):
        x, y, th = integrate_pose(x, y, th, 3.0, 0.0, DT)
    assert math.hypot(x - x0, y - y0) == pytest.approx(6.0, abs=1e-9)
    assert x == pytest.approx(x0 + 6.0 * math.cos(theta0), abs=1e-9)
    assert y == pytest.approx(y0 + 6.0 * math.sin(theta0), abs=1e-9)


def _circle(x0, y0, th0, v, w, t):
    """Closed form of a unicycle at constant (v, omega): circle of radius v / omega."""
    r = v / w
    return x0 + r * (math.sin(th0 + w * t) - math.sin(th0)), y0 - r * (math.cos(th0 + w * t) - math.cos(th0)), th0 + w * t


@pytest.mark.parametrize("theta0", [0.0, 0.4, -1.9])
def test_constant_radius_circle_quarter_and_full_revolution(theta0):
    v, w = 4.0, math.pi / 20  # S3's turn: R = 80 / pi = 25.46 m
    x0, y0 = 3.0, -1.0
    x, y, th = x0, y0, theta0
    for _ in range(1000):  # 10 s at 100 Hz: a quarter turn
        x, y, th = integrate_pose(x, y, th, v, w, DT)
    xc, yc, thc = _circle(x0, y0, theta0, v, w, 10.0)
    # each step is the exact arc, so only rounding accumulates: 1000 steps x ~1e-14 m << 1e-9
    assert (x, y, th) == pytest.approx((xc, yc, thc), abs=1e-9)
    # the point lies on the circle of radius v / omega around the centre left of the start
    cx, cy = x0 - (v / w) * math.sin(theta0), y0 + (v / w) * math.cos(theta0)
    assert math.hypot(x - cx, y - cy) == pytest.approx(v / w, abs=1e-9)
    for _ in range(3000):  # 40 s in all = 2 pi / omega: one full revolution
        x, y, th = integrate_pose(x, y, th, v, w, DT)
    # 4000 steps of rounding ~1e-14 m: still well inside the brief's 1e-9
    assert (x, y) == pytest.approx((x0, y0), abs=1e-9)
    assert th - 2 * math.pi == pytest.approx(theta0, abs=1e-9)


def test_vectorised_integration_equals_separate_calls():
    rng = np.random.default_rng(7)
    n = 9
    x, y = rng.uniform(-50, 50, n), rng.uniform(-50, 50, n)
    th = rng.uniform(-math.pi, math.pi, n)
    v, w = rng.uniform(0, 10, n), rng.uniform(-0.5, 0.5, n)
    w[2] = 0.0  # include the straight-line branch
    xv, yv, thv = integrate_pose(x, y, th, v, w, 0.37)
    for i in range(n):
        xi, yi, thi = integrate_pose(x[i], y[i], th[i], v[i], w[i], 0.37)
        # same formula element-wise; 1e-12 only allows for SIMD vs scalar libm rounding of sin/cos
        assert (xv[i], yv[i], thv[i]) == pytest.approx((xi, yi, thi), abs=1e-12)
    # the whole-fleet step as well, with limits active
    lim = ActuatorLimits()
    st = AgvState(x, y, th, v, w)
    cmd_v, cmd_w = rng.uniform(-2, 12, n), rng.uniform(-1, 1, n)
    out = step(st, cmd_v, cmd_w, lim, DT)
    for i in range(n):
        one = step(AgvState(x[i], y[i], th[i], v[i], w[i]), cmd_v[i], cmd_w[i], lim, DT)
        for a, b in ((out.x_m[i], one.x_m[0]), (out.y_m[i], one.y_m[0]), (out.theta_rad[i], one.theta_rad[0]),
                     (out.speed_mps[i], one.speed_mps[0]), (out.omega_radps[i], one.omega_radps[0])):
            assert a == pytest.approx(b, abs=1e-12)  # same reason as above


def test_front_rear_axle_round_trip():
    rng = np.random.default_rng(3)
    x, y = rng.uniform(-1e3, 1e3, 50), rng.uniform(-1e3, 1e3, 50)
    th = rng.uniform(-4, 4, 50)
    xf, yf = front_axle(x, y, th, 5.0)
    # front axle is exactly one wheelbase ahead along the heading (rounding of ~1e3 m coords: 1e-12)
    np.testing.assert_allclose(np.hypot(xf - x, yf - y), 5.0, atol=1e-9)
    np.testing.assert_allclose(np.arctan2(yf - y, xf - x), np.arctan2(np.sin(th), np.cos(th)), atol=1e-9)
    xr, yr = rear_axle(xf, yf, th, 5.0)
    # two additions of 5 m offsets to 1e3 m coordinates: a few ulp of 1e3 (~1e-13); 1e-10 is ample
    np.testing.assert_allclose(xr, x, atol=1e-10)
    np.testing.assert_allclose(yr, y, atol=1e-10)


def _random_commands(rng, n_steps):
    """Piecewise-constant commands held 0.1-3 s, so speeds and rates actually reach the bounds."""
    v, w = np.empty(n_steps), np.empty(n_steps)
    k = 0
    while k < n_steps:
        hold = int(rng.integers(10, 300))
        v[k:k + hold] = rng.choice([rng.uniform(-3, 14), 0.0, 12.0])  # below 0, hard stop, above v_max
        w[k:k + hold] = rng.uniform(-2.0, 2.0)
        k += hold
    return v, w


@pytest.mark.parametrize("omega_cap", [np.inf, 0.12])
def test_limit_commands_respects_every_bound(omega_cap):
    lim = ActuatorLimits(omega_max_radps=omega_cap)
    rng = np.random.default_rng(20250101)
    n_steps = 20000
    v_cmd, w_cmd = _random_commands(rng, n_steps)
    v_prev, w_prev = 0.0, 0.0
    shrunk = 0
    for k in range(n_steps):
        v, w = limit_commands(v_cmd[k], w_cmd[k], v_prev, w_prev, lim, DT)
        assert lim.speed_min_mps <= v <= lim.speed_max_mps
        dv = v - v_prev
        # 1e-12: rounding of the difference of two speeds <= 10 m/s (~2e-15) with a wide margin
        assert lim.accel_min_mps2 * DT - 1e-12 <= dv <= lim.accel_max_mps2 * DT + 1e-12
        bound = min(abs(v) * math.tan(lim.steer_max_rad) / lim.wheelbase_m, omega_cap)
        # the final np.clip returns the module's bound itself; recomputed here in another order of
        # operations it may differ by an ulp or two, hence the relative 1e-12
        assert abs(w) <= bound * (1 + 1e-12)
        dw = abs(w - w_prev)
        if dw > lim.ang_accel_max_radps2 * DT + 1e-12:  # 1e-12: rounding of a difference of rates < 2 rad/s
            # only allowed where the steering bound took |omega| below what the rate limit could reach
            assert abs(w) == pytest.approx(bound, rel=1e-12) and abs(w) < abs(w_prev)
            shrunk += 1
        v_prev, w_prev = v, w
    if omega_cap == np.inf:
        assert shrunk > 0  # the sequence does exercise the hard-braking exception


def test_frozen_agvs_keep_their_rates():
    lim = ActuatorLimits()
    st = AgvState([0.0, 0.0, 10.0], [0.0, 5.0, 0.0], [0.0, 1.0, -1.0], [3.0, 3.0, 0.0], [0.05, 0.05, 0.0])
    frozen = np.array([True, False, True])
    out = step(st, [0.0, 0.0, 5.0], [0.0, 0.0, 0.3], lim, DT, frozen=frozen)
    # frozen: commands ignored, the previous rates are held exactly
    assert out.speed_mps[0] == 3.0 and out.omega_radps[0] == 0.05
    assert out.speed_mps[2] == 0.0 and out.omega_radps[2] == 0.0
    # ... and the pose moves with the held rates (same arc formula)
    x, y, th = integrate_pose(0.0, 0.0, 0.0, 3.0, 0.05, DT)
    assert (out.x_m[0], out.y_m[0], out.theta_rad[0]) == pytest.approx((x, y, th), abs=1e-15)
    assert (out.x_m[2], out.y_m[2], out.theta_rad[2]) == (10.0, 0.0, -1.0)
    # the free AGV obeys the command under the limits: braking at 6 m/s^2 -> 3 - 0.06 m/s
    assert out.speed_mps[1] == pytest.approx(3.0 - 6.0 * DT, abs=1e-12)
