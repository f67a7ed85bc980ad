"""Formation geometry (portsim.core.formation, paper Eq. 7, 9, 10) against hand computations."""
import math

import numpy as np
import pytest

from portsim.core.formation import tracking_error, tracking_error_rates, virtual_follower
from portsim.core.kinematics import integrate_pose


def test_error_transform_by_hand():
    # follower (1, 2, pi/6), reference (4, 6, pi/3): dx = 3, dy = 4, cos(pi/6) = sqrt(3)/2, sin(pi/6) = 1/2
    #   x_e =  cos * 3 + sin * 4 = 1.5 sqrt(3) + 2   = 4.598076211353316
    #   y_e = -sin * 3 + cos * 4 = -1.5 + 2 sqrt(3)  = 1.964101615137754
    #   theta_e = pi/3 - pi/6 = pi/6
    e = tracking_error(4.0, 6.0, math.pi / 3, 1.0, 2.0, math.pi / 6)
    # 1e-12: a handful of roundings on numbers of order 5 (~1e-15 each)
    assert e.x_e == pytest.approx(1.5 * math.sqrt(3) + 2, abs=1e-12)
    assert e.y_e == pytest.approx(-1.5 + 2 * math.sqrt(3), abs=1e-12)
    assert e.theta_e == pytest.approx(math.pi / 6, abs=1e-12)
    # |(x_e, y_e)| is the distance 5, a rotation does not change it
    assert e.position_m == pytest.approx(5.0, abs=1e-12)


def test_heading_error_is_wrapped():
    # reference at +3.0 rad, follower at -3.0 rad: the short way round is 6 - 2 pi = -0.283 rad
    e = tracking_error(0.0, 0.0, 3.0, 0.0, 0.0, -3.0)
    assert e.theta_e == pytest.approx(6.0 - 2 * math.pi, abs=1e-12)  # rounding only


def test_virtual_follower_eq7():
    # leader control point (10, 20) heading 2 pi / 3, L_lvf = 12.2:
    #   x_vf = 10 - 12.2 cos(120 deg) = 10 + 6.1 = 16.1
    #   y_vf = 20 - 12.2 sin(120 deg) = 20 - 6.1 sqrt(3) = 9.434362...
    x, y, th = virtual_follower(10.0, 20.0, 2 * math.pi / 3, 12.2)
    assert x == pytest.approx(16.1, abs=1e-12)  # rounding of cos(2 pi / 3) times 12.2
    assert y == pytest.approx(20.0 - 6.1 * math.sqrt(3), abs=1e-12)
    assert th == 2 * math.pi / 3
    # a follower sitting exactly on P_vf with the leader's heading has zero error
    e = tracking_error(x, y, th, 16.1, 20.0 - 6.1 * math.sqrt(3), 2 * math.pi / 3)
    assert abs(e.x_e) < 1e-12 and abs(e.y_e) < 1e-12 and e.theta_e == 0.0


def test_scenario_s2_initial_errors():
    # spec section 1: leader (0, 0, 0), follower (-120.5, -0.5, 0.15), L_lvf = 12.2
    # P_vf = (-12.2, 0, 0); dx = 108.3, dy = 0.5
    #   x_e =  cos(0.15) 108.3 + sin(0.15) 0.5 = 107.0829 + 0.0747 = 107.1586
    #   y_e = -sin(0.15) 108.3 + cos(0.15) 0.5 = -16.1841 + 0.4944 = -15.6898
    xvf, yvf, thvf = virtual_follower(0.0, 0.0, 0.0, 12.2)
    e = tracking_error(xvf, yvf, thvf, -120.5, -0.5, 0.15)
    # y_e: the paper prints 15.69 (two decimals): to 0.01 m as the spec says
    assert e.y_e == pytest.approx(-15.69, abs=0.01)
    # x_e: the paper prints 107.2 (one decimal); the exact value is 107.1586, so it can only be
    # checked to half a unit of the printed digit (0.05 m), not to 0.01 m. The hand value to 1e-3.
    assert e.x_e == pytest.approx(107.2, abs=0.05)
    assert e.x_e == pytest.approx(107.1586, abs=1e-3)
    assert e.theta_e == pytest.approx(-0.15, abs=1e-12)


@pytest.mark.parametrize("ref,fol", [
    ((4.0, 0.1), (3.5, -0.2)),   # both turning, opposite senses
    ((7.0, 0.0), (6.0, 0.05)),   # straight reference
    ((0.2, np.pi / 20), (0.25, 0.0)),  # rig speeds
])
def test_error_rates_eq10_match_finite_difference(ref, fol):
    (vr, wr), (vf, wf) = ref, fol
    pr = (3.0, -2.0, 0.8)
    pf = (-5.0, -9.0, 0.3)

    def err_at(t):
        xr, yr, thr = integrate_pose(*pr, vr, wr, t)  # exact arcs, also for t < 0
        xf, yf, thf = integrate_pose(*pf, vf, wf, t)
        e = tracking_error(xr, yr, thr, xf, yf, thf)
        return np.array([e.x_e, e.y_e, e.theta_e])

    h = 1e-5
    fd = (err_at(h) - err_at(-h)) / (2 * h)
    rates = np.array(tracking_error_rates(tracking_error(*pr, *pf), vf, wf, vr, wr))
    # central difference: truncation ~h^2 |e'''| ~ 1e-10, rounding ~1e-15 / h ~ 1e-10; 1e-6 leaves room
    np.testing.assert_allclose(rates, fd, atol=1e-6)
