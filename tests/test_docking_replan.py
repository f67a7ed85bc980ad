"""The docking path on the leader's measured speed and braking (issue 19 item 3, model mismatch): the
speed-scaled plan the prediction assumes (`LeaderPlan.at_speed`, closed forms), a generated family of
leaders off their plans' speed and deceleration (uniform in +-10%, not the study's +-10% exactly)
docked within the terminal's tolerance, and no re-plan where the leader does what was predicted."""
import numpy as np
import pytest

from portsim.core.kinematics import integrate_pose
from portsim.paper import approaches as ap
from portsim.paper.docking_study import NETWORK_TOL, SETTINGS, run_setting, study_simulation
from portsim.paper.simulation import PairSimulation, final_braking_m

FAMILY_SEED = 19  # not the study's 2026 (the figures in docs/paper.md) nor the other tests' 7 / 11
MISMATCH = next(st for st in SETTINGS if st.mismatch)


def segment_poses(plan):
    """The pose after each constant-speed segment (exact arcs), up to the final deceleration."""
    x = y = th = 0.0
    v = plan.initial_speed_mps
    out = []
    for sg in plan.segments:
        if sg.accel_mps2 != 0.0:
            break
        x, y, th = (float(a) for a in integrate_pose(x, y, th, v, sg.omega_radps, sg.duration_s))
        out.append((x, y, th))
    return np.array(out)


@pytest.mark.parametrize("index", range(0, 120, 17))
@pytest.mark.parametrize("scale", (0.9, 1.07))
def test_at_speed_is_the_same_path_braking_at_the_plan_rate(index, scale):
    """The plan at scale times its speed: the same poses at every segment end before the braking (the
    same path), the final deceleration at the plan's rate from scale v, so its braking distance is
    scale^2 v^2 / (2 a), and it ends at rest having turned as much."""
    a = ap.generate_approaches(120, FAMILY_SEED)[index]
    plan = a.plan()
    fast = plan.at_speed(scale)
    np.testing.assert_allclose(segment_poses(fast), segment_poses(plan), rtol=0, atol=1e-9)
    assert fast.initial_speed_mps == pytest.approx(scale * a.speed_mps, rel=1e-15)
    assert final_braking_m(plan) == pytest.approx(a.braking_m, rel=1e-12)
    assert final_braking_m(fast) == pytest.approx(scale ** 2 * a.braking_m, rel=1e-12)
    assert fast.segments[-1].accel_mps2 == plan.segments[-1].accel_mps2
    assert fast.speed_at(fast.end_s) == pytest.approx(0.0, abs=1e-12)
    turned = sum(sg.omega_radps * sg.duration_s for sg in fast.segments)
    assert turned == pytest.approx(a.total_turn_rad, abs=1e-12)
    # the study's mismatch is this plan with the deceleration scaled as well
    t = np.linspace(0.0, fast.end_s, 20001)
    truth = a.plan(scale, 1.0)
    np.testing.assert_allclose(fast.speed_at(t), truth.speed_at(t), rtol=0, atol=1e-9)


def family(n_pool: int):
    """The pool's approaches whose follower plans a docking path (its leader's final straight is too
    short to hold the docking pose)."""
    pool = ap.generate_approaches(n_pool, FAMILY_SEED)
    sim = study_simulation(pool, SETTINGS[0], FAMILY_SEED)[0]
    return [x for x, d in zip(pool, sim.docking_path_due) if d]


def test_mismatched_leaders_dock_on_their_measured_stop():
    """The study's mismatch (each leader's speed and final deceleration 10% off its plan, signs drawn)
    on every approach of a generated pool whose follower plans a docking path: those feasible on the
    predicted plan and on the one driven (a docking path within the follower's limits) dock within
    20 mm / 0.035 rad (the terminal's tolerance); measured: 22 of the 36, all within 0.58 mm / 0.15 mrad.
    Planted: without the re-plan on the measured braking (`_replan_docking` never called) the largest
    miss is 33 mm; without the measured speed (SPEED_SCALE_TOL = inf) 73 mm."""
    picked = family(200)
    assert len(picked) >= 30
    df = run_setting(picked, MISMATCH, FAMILY_SEED)
    f = df[df["feasible"] & (df["true_plan_docking_reason"] == "")]
    assert len(f) >= 0.6 * len(df)
    np.testing.assert_allclose(np.abs(df[["speed_scale", "decel_scale"]] - 1.0), 0.1, rtol=1e-12)
    assert f["stop_pos_err_m"].max() <= NETWORK_TOL[0]
    assert f["stop_heading_err_rad"].max() <= NETWORK_TOL[1]
    assert f["stop_pos_err_m"].max() < 1e-3 and f["stop_heading_err_rad"].max() < 3e-4


def test_no_replan_where_the_leader_runs_its_plan():
    """Leaders on their predicted plans: the measured speed is the plan's (scale 1) and the measured
    braking stops where predicted (within REPLAN_TOL_M), so no docking path is re-planned: each stays as
    planned (sig0 = 0, no offset)."""
    picked = family(80)
    sim = study_simulation(picked, SETTINGS[0], FAMILY_SEED)[0]
    sim.run()
    plans = [p for p in sim._dock_plans if p is not None]
    assert len(plans) == len(picked)
    for p in plans:
        assert p["scale"] == 1.0 and p["measured"]
        assert p["sig0"] == 0.0 and not np.any(p["offset"])
