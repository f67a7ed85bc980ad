"""The formation feedback mechanism (portsim.core.supervisor, spec section 5): every branch of
`supervise`, then closed-loop S1 runs with and without feedback and with a reported fault."""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from portsim.paper.simulation import Fault, simulate_pair
from portsim.paper.scenario import load_paper_scenario
from portsim.core.supervisor import Mode, SupervisorConfig, supervise

ROOT = Path(__file__).resolve().parent.parent
DT = 0.01
CFG = SupervisorConfig(feedback=True, x_e_upper_m=2.5, x_e_lower_m=-0.1, lateral_threshold_m=0.5,
                       heading_threshold_rad=0.05, feedback_accel_mps2=0.7, posture_omega_scale=0.5,
                       stop_decel_mps2=1.0, speed_max_mps=10.0)


def _sup(cfg=CFG, x_e=0.0, y_e=0.0, theta_e=0.0, vl=5.0, plan=5.0, plan_next=5.0, omega=0.0, fault=False,
         latched=False):
    a = lambda v, t=float: np.array([v], dtype=t)  # noqa: E731
    accel, w, mode, latch = supervise(cfg, a(x_e), a(y_e), a(theta_e), a(vl), a(plan), a(plan_next), a(omega),
                                      a(fault, bool), a(latched, bool), DT)
    return accel[0], w[0], Mode(mode[0]), bool(latch[0])


def test_follower_lags_slows_leader():
    accel, w, mode, latch = _sup(x_e=2.6, plan_next=5.005)
    assert accel == -0.7 and mode is Mode.SLOW_LEADER and not latch  # exact: the configured rate


def test_follower_too_close_speeds_leader():
    accel, w, mode, _ = _sup(x_e=-0.2, plan_next=4.995)
    assert accel == 0.7 and mode is Mode.SPEED_LEADER


@pytest.mark.parametrize("plan_accel", [0.5, 0.0, -0.3])
def test_inside_follows_plan_acceleration(plan_accel):
    accel, w, mode, _ = _sup(x_e=1.0, vl=5.0, plan=5.0, plan_next=5.0 + plan_accel * DT)
    # (plan_next - v) / dt: the difference of two ~5 m/s speeds divided by 0.01 carries ~1e-13 of
    # rounding, so 1e-9 is a safe bound
    assert accel == pytest.approx(plan_accel, abs=1e-9)
    assert mode is Mode.NOMINAL


def test_return_to_plan_is_capped_at_feedback_rate():
    accel, _, mode, _ = _sup(x_e=0.0, vl=3.0, plan=5.0, plan_next=5.0)
    assert accel == 0.7 and mode is Mode.NOMINAL  # 2 m/s below the plan: back at the feedback rate


@pytest.mark.parametrize("theta_e,omega,expect_posture", [
    (0.1, 0.2, True),     # follower lags the left turn: leader's CCW rate reduced
    (-0.1, -0.2, True),   # spec example: misaligned left while leader turns right -> reduce CW rate
    (-0.1, 0.2, False),   # opposite sign: unchanged
    (0.1, -0.2, False),
    (0.04, 0.2, False),   # |theta_e| below the threshold 0.05
])
def test_posture_rule(theta_e, omega, expect_posture):
    accel, w, mode, _ = _sup(x_e=0.5, y_e=0.1, theta_e=theta_e, omega=omega)
    if expect_posture:
        assert w == pytest.approx(0.5 * omega, abs=1e-15) and mode is Mode.POSTURE  # rounding only
    else:
        assert w == pytest.approx(omega, abs=1e-15) and mode is Mode.NOMINAL


@pytest.mark.parametrize("x_e,y_e", [(2.6, 0.0), (-0.2, 0.0), (1.0, 0.6)])
def test_posture_rule_needs_position_inside(x_e, y_e):
    # lagging, too close, or laterally off (|y_e| > 0.5): heading rule not applied
    _, w, mode, _ = _sup(x_e=x_e, y_e=y_e, theta_e=0.1, omega=0.2)
    assert w == pytest.approx(0.2, abs=1e-15)
    assert mode is not Mode.POSTURE


def test_feedback_off_disables_all_three():
    off = replace(CFG, feedback=False)
    for x_e in (2.6, -0.2):
        accel, w, mode, _ = _sup(off, x_e=x_e, plan_next=5.005)
        assert accel == pytest.approx(0.5, abs=1e-9) and mode is Mode.NOMINAL  # the plan's 0.5 m/s^2
    _, w, mode, _ = _sup(off, x_e=0.5, theta_e=0.1, omega=0.2)
    assert w == pytest.approx(0.2, abs=1e-15) and mode is Mode.NOMINAL


def test_fault_latches_stop_and_never_reverses():
    accel, _, mode, latch = _sup(x_e=0.0, vl=5.0, plan_next=5.005, fault=True)
    assert accel == -1.0 and mode is Mode.FAULT_STOP and latch
    # latched: stays stopping after the fault report ends, whatever the follower's error says
    accel, _, mode, latch = _sup(x_e=-0.5, vl=4.0, fault=False, latched=True)
    assert accel == -1.0 and mode is Mode.FAULT_STOP and latch
    # near standstill the deceleration is cut so the reference lands on 0, never below
    accel, _, _, _ = _sup(vl=0.004, latched=True)
    assert 0.004 + accel * DT == pytest.approx(0.0, abs=1e-15)  # rounding of one multiply-add
    assert 0.004 + accel * DT >= -1e-18
    accel, _, _, _ = _sup(vl=0.0, plan=0.0, latched=True)
    assert accel == 0.0


def test_curvature_preserved_when_leader_is_slowed():
    plan_v, plan_w, vl = 5.0, 0.25, 3.7
    accel, w, mode, _ = _sup(x_e=3.0, vl=vl, plan=plan_v, plan_next=plan_v, omega=plan_w)
    assert mode is Mode.SLOW_LEADER
    # omega / v equals the plan's curvature (two roundings)
    assert w / vl == pytest.approx(plan_w / plan_v, rel=1e-14)


def test_reference_capped_at_speed_max():
    accel, _, _, _ = _sup(x_e=-0.5, vl=9.999, plan=10.0, plan_next=10.0)
    assert 9.999 + accel * DT == pytest.approx(10.0, abs=1e-12)  # lands on v_max, rounding only


# --- closed loop: S1 (spec section 6, 7) ---

@pytest.fixture(scope="module")
def s1_feedback():
    s = load_paper_scenario(ROOT / "scenarios/paper/S1-feedback.toml")
    return s, simulate_pair(s.config_for("smc"))


@pytest.fixture(scope="module")
def s1_nofeedback():
    s = load_paper_scenario(ROOT / "scenarios/paper/S1-nofeedback.toml")
    return s, simulate_pair(s.config_for("smc"))


def test_s1_feedback_slows_leader_while_follower_lags(s1_feedback):
    s, r = s1_feedback
    x_e = r["x_e_m"][:, 0]
    plan_v = s.config.plan.speed_at(r.t_s)
    lag = x_e > 2.5
    assert lag.sum() > 100  # the 5 s follower fault does open the gap past the threshold
    # leader strictly below the plan at every lagging sample (measured margin >= 3.5 mm/s)
    assert np.all(r["leader_v_mps"][lag, 0] < plan_v[lag])
    assert np.all(r["mode"][lag, 0] == Mode.SLOW_LEADER)
    # spec section 7: the pair parks with |x_e| below a centimetre, and the peak stays a few metres
    # (the leader only starts braking once x_e > 2.5 m; measured peak 4.87 m)
    assert abs(x_e[-1]) < 0.01
    assert x_e.max() < 6.0
    assert r["leader_v_mps"][-1, 0] < 1e-6 and r["follower_v_mps"][-1, 0] < 1e-6
    assert r.clearance_m()[:, 0].min() > 0.0  # no contact


def test_s1_nofeedback_leader_follows_plan_and_follower_overshoots(s1_nofeedback):
    s, r = s1_nofeedback
    x_e = r["x_e_m"][:, 0]
    t = r.t_s
    # the speed logged at t_k is the one held over [t_k, t_k + dt): the plan's at the step midpoint
    plan_mid = s.config.plan.speed_at(t + 0.5 * s.config.dt_s)
    during = t < s.config.plan.end_s - 1e-9
    # the leader just tracks the plan: its SMC tracks the virtual leader with zero error while no
    # limit binds (the plan's 0.7 m/s^2 is inside the 1 m/s^2 actuator limit); 1e-9 = rounding
    np.testing.assert_allclose(r["leader_v_mps"][during, 0], plan_mid[during], atol=1e-9)
    assert np.all(r["mode"][:, 0] == Mode.NOMINAL)
    # spec section 7: "x_e peaks near 25 m and overshoots to about -2 m (collision)"
    assert x_e.max() == pytest.approx(25.0, abs=1.0)    # measured 24.6
    assert x_e.min() == pytest.approx(-2.0, abs=0.25)   # measured -2.04; the bodies are 1.0 m apart at x_e=0
    assert r.clearance_m()[:, 0].min() < 0.0


@pytest.mark.parametrize("agent", ["follower", "leader"])
def test_reported_fault_stops_both_smoothly(s1_feedback, agent):
    s, _ = s1_feedback
    # formed at rest (no start fault), then a 0.5 s reported fault at cruise (7 m/s at t = 12 s)
    faults = (Fault(agent, 12.0, 12.5, reported=True),)
    r = simulate_pair(s.config_for("smc", faults=faults))
    t = r.t_s
    vl, vf = r["leader_v_mps"][:, 0], r["follower_v_mps"][:, 0]
    assert vl[-1] < 1e-6 and vf[-1] < 1e-6  # both parked by 40 s
    assert r["mode"][-1, 0] == Mode.FAULT_STOP
    # the virtual leader's speed never goes below zero
    assert r["vl_v_mps"][:, 0].min() >= 0.0
    # leader decelerations no stronger than stop_decel (1e-9: rounding of speed differences / dt)
    after = t[:-1] >= 12.0
    decel = np.diff(vl) / s.config.dt_s
    assert decel[after].min() >= -s.config.supervisor.stop_decel_mps2 - 1e-9
    # and it does stop from 7 m/s: about 7 s at 1 m/s^2
    # (the step before the fault holds the plan's 7 m/s; 1e-9: rounding)
    assert vl[np.searchsorted(t, 12.0) - 1] == pytest.approx(7.0, abs=1e-9)
    assert r.clearance_m()[:, 0].min() > 0.0


def test_reported_lasting_follower_fault_stops_both(s1_feedback):
    s, _ = s1_feedback
    faults = (Fault("follower", 12.0, 40.0, reported=True),)
    r = simulate_pair(s.config_for("smc", faults=faults))
    assert r["leader_v_mps"][-1, 0] < 1e-6 and r["follower_v_mps"][-1, 0] < 1e-6
    assert r.clearance_m()[:, 0].min() > 0.0
