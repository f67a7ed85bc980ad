"""The rac's docking on generated approaches (issue 11 item 1): the generator, the feasibility
check, the vectorised per-pair plans, the targets over a fixed sample of generated approaches,
the study command's option checks."""

import numpy as np
import pytest

from portsim.cli import main
from portsim.core.controllers.rac import docking_feasibility
from portsim.core.kinematics import ActuatorLimits
from portsim.paper import approaches as ap
from portsim.paper.docking_study import NETWORK_TOL, SETTINGS, TIGHT_TOL, run_setting

SAMPLE_SEED = 7


def test_generator_ranges_and_seed():
    a = ap.generate_approaches(400, 3)
    assert a == ap.generate_approaches(400, 3)
    assert a != ap.generate_approaches(400, 4)
    turning = [x for x in a if x.turning]
    assert 0.7 < len(turning) / len(a) < 0.95  # KIND_SHARES: 0.15 straight
    kinds = {k: [x for x in a if x.kind == k] for k in ap.KINDS}
    for k, share in zip(ap.KINDS, ap.KIND_SHARES):
        assert abs(len(kinds[k]) / len(a) - share) < 0.07, k
    for x in a:
        assert ap.SPEED_MPS[0] <= x.speed_mps <= ap.SPEED_MPS[1]
        assert ap.DECEL_MPS2[0] <= x.decel_mps2 <= ap.DECEL_MPS2[1]
        assert max(ap.FINAL_STRAIGHT_M[0], x.braking_m) <= x.final_straight_m <= ap.FINAL_STRAIGHT_M[1]
        assert abs(x.offset_along_m) <= ap.OFFSET_POS_M and abs(x.offset_lat_m) <= ap.OFFSET_POS_M
        assert abs(x.offset_heading_rad) <= ap.OFFSET_HEADING_RAD
        assert len(x.arcs) == {"straight": 0, "turn": 1}.get(x.kind, 2)
        deg_range = ap.TURN_DEG if x.kind == "turn" else ap.TURN2_DEG
        for turn, radius in x.arcs:
            assert ap.RADIUS_M[0] <= radius <= ap.RADIUS_M[1]
            assert deg_range[0] <= abs(np.degrees(turn)) <= deg_range[1]
        if len(x.arcs) == 2:
            (t1, _), (t2, _) = x.arcs
            assert (np.sign(t1) == np.sign(t2)) == (x.kind == "turns-same")
            assert (x.gap_m == 0.0) == (x.kind == "s-bend")
            assert x.kind == "s-bend" or ap.GAP_M[0] <= x.gap_m <= ap.GAP_M[1]
    for k in ("turn", "s-bend", "turns-same", "turns-opposite"):  # both ways
        first = [x.arcs[0][0] for x in kinds[k]]
        assert min(first) < 0 < max(first), k
    assert min(x.speed_mps for x in a) < 1.5 and max(x.speed_mps for x in a) > 5.5


@pytest.mark.parametrize("index", range(0, 400, 37))
def test_plan_drives_the_approach_geometry(index):
    """The plan's travel: lead-in + the arcs R |turn| (+ the gap between two) + final straight; it turns
    by the approach's angle and ends at rest (closed forms of piecewise-constant acceleration)."""
    x = ap.generate_approaches(400, 3)[index]
    for scale in ((1.0, 1.0), (1.1, 0.9)):
        plan = x.plan(*scale)
        t = np.linspace(0.0, plan.end_s, 200001)
        v = plan.speed_at(t)
        travel = np.trapezoid(v, t)
        arcs = sum(r * abs(turn) for turn, r in x.arcs) + x.gap_m
        braking = (x.speed_mps * scale[0]) ** 2 / (2 * x.decel_mps2 * scale[1])
        expected = x.lead_in_m + arcs + x.final_straight_m - x.braking_m + braking
        assert travel == pytest.approx(expected, rel=1e-6)
        turned = sum(s.omega_radps * s.duration_s for s in plan.segments)
        assert turned == pytest.approx(x.total_turn_rad, abs=1e-12)
        assert plan.speed_at(plan.end_s) == pytest.approx(0.0, abs=1e-12)


def test_feasibility_flags_impossible_approaches():
    lim = ActuatorLimits()  # the literal limits, 0.25 rad/s^2
    kw = dict(spacing_m=12.2, limits=lim, tol_pos_m=TIGHT_TOL[0], tol_heading_rad=TIGHT_TOL[1], turn_rad=1.0,
              reference_yaw_accel_radps2=0.125)
    # comfortable: slow, wide, long final straight
    assert docking_feasibility(speed_mps=2.0, decel_mps2=0.5, radius_m=40.0, final_straight_m=40.0, **kw) == ""
    # below the steering bound 5 / tan(35 deg) = 7.14 m
    why = docking_feasibility(speed_mps=2.0, decel_mps2=0.5, radius_m=6.0, final_straight_m=40.0, **kw)
    assert why.startswith("radius below steering bound") and f"{lim.min_turn_radius_m:.2f}" in why
    # 6 m/s on R = 12 m, the reference unwinding at 0.125 rad/s^2: v^2 / (2 R a_r) = 36 / 3 = 12 m of
    # turn exit, longer than a 5 m straight
    why = docking_feasibility(speed_mps=6.0, decel_mps2=1.5, radius_m=12.0, final_straight_m=5.0, **kw)
    assert why.startswith("final straight shorter than the turn exit") and "12.0 m" in why
    # the same approach is feasible with a reference unwinding at 1 rad/s^2 (36 / 24 = 1.5 m) on AGVs that
    # can follow it (5 rad/s^2), not on the literal ones (the reference is bounded by the limit too)
    fast = {**kw, "reference_yaw_accel_radps2": 1.0}
    assert docking_feasibility(speed_mps=6.0, decel_mps2=1.5, radius_m=12.0, final_straight_m=5.0,
                               **{**fast, "limits": lim.with_(ang_accel_max_radps2=5.0)}) == ""
    why = docking_feasibility(speed_mps=6.0, decel_mps2=1.5, radius_m=12.0, final_straight_m=5.0, **fast)
    assert "= 6.0 m" in why  # 36 / (2 12 0.25)
    why = docking_feasibility(speed_mps=11.0, decel_mps2=0.5, radius_m=40.0, final_straight_m=40.0, **kw)
    assert why.startswith("speed above limit")
    # two arcs: the plan's yaw rate is shaped over its whole range (an S-bend 20 m / 20 m at 5 m/s:
    # 0.25 - (-0.25) = 0.5 rad/s, 4 s at 0.125 rad/s^2), half the last ramp on the final straight: 10 m
    s_bend = {**kw, "arcs": ((0.8, 20.0), (-0.8, 20.0)), "turn_rad": -0.8}
    why = docking_feasibility(speed_mps=5.0, decel_mps2=1.5, radius_m=20.0, final_straight_m=9.0, **s_bend)
    assert why.startswith("final straight shorter than the turn exit") and "= 10.0 m" in why
    assert docking_feasibility(speed_mps=5.0, decel_mps2=1.5, radius_m=20.0, final_straight_m=11.0, **s_bend) == ""
    why = docking_feasibility(speed_mps=2.0, decel_mps2=0.5, radius_m=40.0, final_straight_m=40.0,
                              **{**kw, "arcs": ((0.5, 6.0), (1.0, 40.0))})
    assert why.startswith("radius below steering bound")  # the first arc counts too


def test_batch_equals_single_runs():
    """A pair's result does not depend on the other pairs of the vectorised run (a plan per pair,
    the docking prediction on the pairs that plan): the batch against each approach alone."""
    a = ap.generate_approaches(40, SAMPLE_SEED)
    # a docking path the follower can drive (9 to 12 m of final straight), and a long final straight
    picked = ([x for x in a if x.turning and 9.0 < x.final_straight_m < 12.2][:1]
              + [x for x in a if x.final_straight_m > 20][:1])
    batch = run_setting(picked, SETTINGS[0], SAMPLE_SEED)
    for i, x in enumerate(picked):
        alone = run_setting([x], SETTINGS[0], SAMPLE_SEED)
        for col in ("stop_pos_err_m", "stop_heading_err_rad", "max_lateral_dev_m"):
            assert batch[col][i] == pytest.approx(alone[col][0], rel=1e-9, abs=1e-12)


def test_cli_rejects_bad_options(tmp_path, capsys):
    for argv in (["--n", "0"], ["--n", "x"], ["--seed", "-1"], ["--settings", "0.25"]):
        assert main(["docking-study", *argv, "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "docking-study" in err
    (tmp_path / "f").write_text("")
    assert main(["docking-study", "--n", "1", "--out", str(tmp_path / "f")]) == 2
    assert not (tmp_path / "o").exists()


TARGET_SEED = 11  # a sample the controller was not developed on (the study's figures in the README are seed 7)


def test_targets_on_generated_approaches():
    """Issue 11's targets under the literal limits (0.25 rad/s^2) over 40 generated approaches: among
    the feasible ones >= 95% dock within 5 mm / 5 mrad and all within 20 mm / 0.035 rad; the check
    leaves most of them feasible (0.94 of seed 7's 200) and every infeasible one names its reason."""
    df = run_setting(ap.generate_approaches(40, TARGET_SEED), SETTINGS[0], TARGET_SEED)
    f = df[df["feasible"]]
    assert len(f) >= 0.8 * len(df)
    tight = (f["stop_pos_err_m"] <= TIGHT_TOL[0]) & (f["stop_heading_err_rad"] <= TIGHT_TOL[1])
    loose = (f["stop_pos_err_m"] <= NETWORK_TOL[0]) & (f["stop_heading_err_rad"] <= NETWORK_TOL[1])
    assert tight.mean() >= 0.95
    assert loose.all()
    assert (df.loc[~df["feasible"], "reason"].str.len() > 0).all()
    # the docking-path checks are the follower's own limits: what they flag needs more than 0.25 rad/s^2
    # or a tighter turn than the steering bound; what they pass needs neither
    r_min = ActuatorLimits().min_turn_radius_m
    accel_flag = df["reason"].str.startswith("docking path beyond")
    steer_flag = df["reason"].str.startswith("docking path tighter")
    assert (df.loc[accel_flag, "docking_yaw_accel_radps2"] > 0.25).all()
    assert (df.loc[steer_flag, "docking_min_radius_m"] < r_min).all()
    assert (df.loc[df["feasible"], "docking_yaw_accel_radps2"] <= 0.25).all()
    assert (df.loc[df["feasible"], "docking_min_radius_m"] >= r_min).all()
