"""The compiled control step (portsim.core.kernel) against the numpy reference (portsim.core.control,
portsim.core.supervisor, portsim.core.controllers): random states, every controller and formation
mode, to 1e-12. Plus the fixes made while unifying the fleet's step with the pair simulation's."""
from __future__ import annotations

from dataclasses import fields, replace

import numpy as np
import pytest

from portsim.core import kernel
from portsim.core.control import control_step
from portsim.core.controllers import CONTROLLER_NAMES, make_controller
from portsim.core.controllers import rac
from portsim.core.controllers.rac import P_LIM
from portsim.core.kinematics import LIM_ALPHA, ActuatorLimits, AgvState
from portsim.core.noise import NoiseConfig
from portsim.core.paths import path_from_polyline, speed_profile
from portsim.core.supervisor import SupervisorConfig, supervise
from portsim.cosim.fleet import AgvFleet, FleetSettings

TOL = 1e-12  # the bound; the two agree to a few ulp (measured: 0 on poses, 3e-17 on yaw rates)
DT = 0.01  # [s]
LIMITS = ActuatorLimits(ang_accel_max_radps2=5.0)
# every disturbance of [noise] at once, large enough to matter: 5 cm / 1 deg, a 3-period delay,
# 5% speed bias, gusts of 2 deg drift, 20% less yaw rate
NOISE = NoiseConfig(position_std_m=0.05, heading_std_rad=np.radians(1.0), delay_s=0.03, speed_bias=0.05,
                    gust_drift_std_rad=np.radians(2.0), gust_tau_s=1.0, yaw_rate_factor=0.8)
GAINS = {"smc": {"eps1": 0.01, "eps2": 0.01, "xi1": 0.001, "xi2": 0.01, "k1": 1.5, "k2": 1.5}, "pid": {},
         # rac with its error filter, a 3-period delay line and its drift observer
         "rac": {"filter_s": 0.05, "delay_s": 0.03, "drift_std_rad": 0.01, "position_std_m": 0.01,
                 "heading_std_rad": 0.003}}


def _random_errors(rng, n):
    return (rng.normal(0, 1.0, n), rng.normal(0, 0.5, n), rng.normal(0, 0.3, n), rng.uniform(0, 7, n),
            rng.normal(0, 0.2, n), rng.uniform(0, 7, n), rng.normal(0, 0.2, n), rng.normal(0, 0.05, n), rng.uniform(0, 7, n))


def _random_state(rng, ctrl, n):
    """A controller state with every flag mixed (primed / not, filter / not, delay line primed / not)."""
    st = ctrl.init_state(n)
    st[:] = rng.normal(0, 1.0, st.shape)
    st[:, 0] = rng.integers(0, 2, n)  # first column of every law with a state is a 0/1 flag
    if ctrl.name == "rac":
        st[:, 3] = rng.integers(0, 2, n)
        st[:, 7] = rng.integers(0, 2, n)
        st[:, rac.S_OBS] = rng.integers(0, 2, n)
        st[:, rac.S_OBS_PEE] = rng.uniform(0, 1e-4, n)  # a covariance: positive definite
        st[:, rac.S_OBS_PNN] = rng.uniform(0, 1e-4, n)
        st[:, rac.S_OBS_PEN] = rng.uniform(-0.9, 0.9, n) * np.sqrt(st[:, rac.S_OBS_PEE] * st[:, rac.S_OBS_PNN])
        st[:, rac.S_OBS_E] = rng.normal(0, 0.3, n)
        # units with a load lever (section 6) and without
        st[:, rac.lever_column(ctrl.params)] = np.where(rng.random(n) < 0.5, rng.uniform(0.5, 5.0, n), 0.0)
    return st


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_controllers_match_the_kernel(name):
    rng = np.random.default_rng(3)
    n = 400
    ctrl = make_controller(name, GAINS[name], LIMITS, DT)
    state = _random_state(rng, ctrl, n)
    args = _random_errors(rng, n)
    v, w, new = ctrl.law.command(ctrl.params, state.copy(), *args, DT)
    kstate = state.copy()
    kv, kw = kernel.command_arrays(ctrl.code, ctrl.params, kstate, *args, DT)
    np.testing.assert_allclose(kv, v, rtol=0, atol=TOL)
    np.testing.assert_allclose(kw, w, rtol=0, atol=TOL)
    np.testing.assert_allclose(kstate, new, rtol=0, atol=TOL)
    assert np.ptp(v) > 1.0 and np.ptp(w) > 0.1  # the random states exercise the laws, not one corner


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_control_step_matches_the_kernel(name):
    rng = np.random.default_rng(5)
    n = 300
    ctrl = make_controller(name, GAINS[name], LIMITS, DT)
    state = _random_state(rng, ctrl, n)
    x, y, th = rng.uniform(-100, 100, n), rng.uniform(-100, 100, n), rng.uniform(-np.pi, np.pi, n)
    v, w = rng.uniform(0, 7, n), rng.normal(0, 0.3, n)
    v[:5] = 0.0  # a fault stop from rest
    x_e, y_e, th_e, vr, wr, _, _, off, csp = _random_errors(rng, n)
    cap = np.where(rng.random(n) < 0.3, rng.uniform(0, 5, n), np.inf)
    fifo = rng.uniform(0, 5, (n, 4))  # a 2-period actuator delay line
    frozen, stop = rng.random(n) < 0.1, rng.random(n) < 0.1
    gust = rng.normal(0, 0.03, n)  # [rad] drift angles, and a wet road with a speed bias
    ref = control_step(ctrl, state.copy(), LIMITS.as_array(), x, y, th, v, w, x_e, y_e, th_e, vr, wr, off, csp, DT,
                       speed_cmd_cap_mps=cap, actuator_fifo=fifo.copy(), frozen=frozen, stop=stop, stop_decel_mps2=1.0,
                       plant=NOISE.plant, gust_rad=gust)
    k = [a.copy() for a in (x, y, th, v, w)]
    kst, kfifo = state.copy(), fifo.copy()
    kernel.control_step(ctrl.code, ctrl.params, kst, LIMITS.as_array(), *k, x_e, y_e, th_e, vr, wr, off, csp, DT, cap,
                        kfifo, frozen, stop, 1.0, np.array(NOISE.plant), gust)
    for got, want in zip(k + [kst, kfifo], ref):
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL)


def test_supervisor_matches_the_kernel():
    rng = np.random.default_rng(7)
    n = 2000
    cfg = SupervisorConfig(feedback=True, x_e_upper_m=1.0, x_e_lower_m=-0.5, lateral_threshold_m=0.5,
                           heading_threshold_rad=0.05, speed_max_mps=6.0)
    x_e, y_e, th_e = rng.uniform(-1, 2, n), rng.normal(0, 0.5, n), rng.normal(0, 0.1, n)
    vl, plan = rng.uniform(0, 7, n), rng.uniform(0, 7, n)
    plan_next = np.where(rng.random(n) < 0.2, vl, plan + rng.normal(0, 0.02, n))  # some on the plan (dead band)
    omega = rng.normal(0, 0.2, n)
    fault, latched = rng.random(n) < 0.05, rng.random(n) < 0.05
    want = supervise(cfg, x_e, y_e, th_e, vl, plan, plan_next, omega, fault, latched, DT)
    got = kernel.supervise_arrays(cfg.as_array(), x_e, y_e, th_e, vl, plan, plan_next, omega, fault, latched, DT)
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=0, atol=TOL)
    assert set(np.unique(want[2])) == {0, 1, 2, 3, 4}  # every rule fired somewhere


def _paths(rng, n_units):
    """Random smooth paths (bends of radius >= 15 m) with their speed profiles."""
    out = []
    for _ in range(n_units):
        th = np.cumsum(np.concatenate([[rng.uniform(-np.pi, np.pi)], rng.normal(0, 0.06, 300)]))
        pts = np.cumsum(np.stack([np.cos(th), np.sin(th)], 1), 0) + rng.uniform(-200, 200, 2)
        p = path_from_polyline(pts)
        out.append((p, speed_profile(p, p.length_m - 20.0, 6.0, 1.0, 0.5, 1.0)))
    return out


def _random_fleet(rng, settings, n_pairs=6, n_lone=4):
    n = 2 * n_pairs + n_lone
    paths = _paths(rng, n)
    pose = AgvState(np.zeros(n), np.zeros(n), np.zeros(n))
    fleet = AgvFleet(settings, pose)
    st = fleet.st
    for u, (p, prof) in enumerate(paths):
        s0 = rng.uniform(15, 120)
        fleet.assign_path(u, p, prof, s0, p.length_m - 20.0)
        x, y, h, _ = p.pose_at(s0)
        st.x_m[u], st.y_m[u], st.theta_rad[u] = x + rng.normal(0, 0.3), y + rng.normal(0, 0.3), h + rng.normal(0, 0.05)
        st.speed_mps[u], st.omega_radps[u] = rng.uniform(0, 6), rng.normal(0, 0.1)
        st.v_vl_mps[u] = rng.uniform(0, 6)
    for k in range(n_pairs):  # followers near their virtual follower
        lead, fol = 2 * k, 2 * k + 1
        st.leader_of[fol], st.follower[lead] = lead, fol
        fleet.law.ctrl.set_lever(st.ctrl_state, [lead, fol], 0.0)  # as `couple`: the lone units keep theirs
        st.active[fol] = st.has_path[fol] = False
        c, s = np.cos(st.theta_rad[lead]), np.sin(st.theta_rad[lead])
        st.x_m[fol] = st.x_m[lead] - 12.2 * c + rng.normal(0, 0.5)
        st.y_m[fol] = st.y_m[lead] - 12.2 * s + rng.normal(0, 0.5)
        st.theta_rad[fol] = st.theta_rad[lead] + rng.normal(0, 0.05)
    st.active[2 * n_pairs] = st.has_path[2 * n_pairs] = False  # a lone AGV holding
    st.speed_cap_mps[:] = np.where(rng.random(n) < 0.4, rng.uniform(0, 6, n), np.inf)  # traffic caps, some hard
    st.s_stop_m[1] = st.s_vl_m[1] + 0.01  # a driver about to reach its stop
    lone = 2 * n_pairs + 1  # a lone driver in its final metres (the rac's load law, section 6)
    st.s_stop_m[lone] = st.s_vl_m[lone] + 0.05
    x, y, h, _ = paths[lone][0].pose_at(st.s_vl_m[lone])  # near its reference: the law unsaturated
    st.x_m[lone], st.y_m[lone], st.theta_rad[lone] = x + 0.01, y - 0.01, h + 0.002
    st.speed_mps[lone], st.v_vl_mps[lone], st.omega_radps[lone] = 0.3, 0.3, 0.0
    return fleet


def _clone(fleet, backend):
    other = AgvFleet(replace(fleet.cfg, backend=backend), fleet.state)
    other.st, other.bank = fleet.st.copy(), fleet.bank
    return other


@pytest.mark.parametrize("noise", [NoiseConfig(), NOISE], ids=["exact", "noise"])
@pytest.mark.parametrize("mode", ["rigid", "path"])
@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_fleet_kernel_matches_the_numpy_step(name, mode, noise):
    rng = np.random.default_rng(11)
    # with [noise] the rac gets its delay from there
    gains = {k: v for k, v in GAINS[name].items() if not (k == "delay_s" and noise.delay_s > 0)}
    settings = FleetSettings(controller=name, gains=tuple(gains.items()), limits=LIMITS, formation_mode=mode,
                             noise=noise, noise_seed=7, load_lever_m=2.5)
    a = _random_fleet(rng, replace(settings, backend="numpy"))
    b = _clone(a, "kernel")
    moved = a.st.copy()
    for _ in range(5):  # five SUMO steps of 10 control periods
        a.advance(10)
        b.advance(10)
        for f in fields(a.st):
            if f.name != "seg_index":  # the kernel's own cache
                np.testing.assert_allclose(getattr(b.st, f.name), getattr(a.st, f.name), rtol=0, atol=TOL, err_msg=f.name)
    assert np.max(np.abs(a.st.x_m - moved.x_m)) > 1.0  # it drove
    assert a.st.hard_brake.any()  # the hard-braking branch ran
    assert a.st.fifo.shape == (a.n, 2 * noise.delay_steps(DT))  # the delay line is wired


def _spy_fleet(fleet):
    """Record the controller's inputs (numpy reference) on every call."""
    seen = []
    ctrl = fleet.law.ctrl

    def spy(p, state, x_e, y_e, theta_e, v_ref, w_ref, v_own, w_own, off, csp, dt, _orig=ctrl.law.command):
        seen.append(dict(v_ref=np.array(v_ref), w_ref=np.array(w_ref), v_own=np.array(v_own), off=np.array(off)))
        return _orig(p, state, x_e, y_e, theta_e, v_ref, w_ref, v_own, w_own, off, csp, dt)

    fleet.law = replace(fleet.law, ctrl=replace(ctrl, law=replace(ctrl.law, command=spy)))
    return seen


def _turning_pair(settings, omega_radps=0.2, speed_mps=4.0):
    st0 = AgvState([0.0, -12.2], [0.0, 0.0], [0.0, 0.0], [speed_mps, speed_mps], [omega_radps, 0.0])
    fleet = AgvFleet(replace(settings, backend="numpy"), st0)
    fleet.couple(0, 1)
    fleet.st.x_m[1] += 5.0  # undo the control-point move: the follower's rear axle at the virtual follower
    return fleet


def test_rigid_follower_gets_its_leaders_yaw_rate():
    fleet = _turning_pair(FleetSettings(formation_mode="rigid"))
    seen = _spy_fleet(fleet)
    fleet.advance(1)
    # before the fix the follower's reference yaw rate was 0 whatever its leader did
    assert seen[0]["w_ref"][1] == pytest.approx(0.2, abs=1e-15)
    assert seen[0]["v_ref"][1] == pytest.approx(4.0, abs=1e-15)


def test_followers_virtual_leader_stays_put():
    # before the fix ref_v aliased the virtual leaders' speed: a follower's s_vl crept at its leader's speed
    fleet = _turning_pair(FleetSettings(formation_mode="rigid"))
    s0 = fleet.s_vl[1]
    fleet.advance(10)
    assert fleet.s_vl[1] == s0


def test_rac_on_the_network_gets_the_scenarios_limits_and_context():
    lim = ActuatorLimits(ang_accel_max_radps2=5.0, speed_max_mps=7.0)
    fleet = _turning_pair(FleetSettings(controller="rac", limits=lim, formation_mode="rigid"))
    p = fleet.law.ctrl.params
    assert p[P_LIM + LIM_ALPHA] == 5.0 and np.array_equal(p[P_LIM:], lim.as_array())
    seen = _spy_fleet(fleet)
    fleet.advance(1)
    # context: the AGVs' own speeds, and the rigid P_vf's course offset atan2(-L omega, v)
    np.testing.assert_array_equal(seen[0]["v_own"], [4.0, 4.0])
    assert seen[0]["off"][1] == pytest.approx(np.arctan2(-12.2 * 0.2, 4.0), abs=1e-15)


def test_fleet_virtual_leader_tracks_the_profile_acceleration():
    # the supervisor's plan-acceleration tracking (lost in the fleet's old copy of its rules): a virtual
    # leader on a profile that accelerates at 1.0 m/s^2 stays on it under a 0.5 m/s^2 feedback rate
    rng = np.random.default_rng(2)
    (p, _), = _paths(rng, 1)
    prof = speed_profile(p, p.length_m - 20.0, 6.0, 1.0, 0.5, 100.0)  # no curve bound: v = sqrt(2 s) up to 6 m/s
    sup = SupervisorConfig(feedback=True, x_e_upper_m=1.0, x_e_lower_m=-0.5, feedback_accel_mps2=0.5)
    s0 = 2.0  # [m]
    x, y, h, _ = p.pose_at(s0)
    fleet = AgvFleet(FleetSettings(supervisor=sup), AgvState([x], [y], [h]))
    fleet.assign_path(0, p, prof, s0, p.length_m - 20.0)
    fleet.st.v_vl_mps[0] = v0 = np.sqrt(2.0 * (s0 + 0.5))  # on the profile (it is read 0.5 m ahead)
    fleet.advance(300)  # 3 s
    on_profile = np.sqrt(2.0 * (fleet.s_vl[0] + 0.5))
    # one period behind the profile (the fleet steers to the plan at its position: a dt = 1 cm/s),
    # 2 mm/s for the profile's linear interpolation between its 0.25 m samples
    assert 0.0 <= on_profile - fleet.v_vl[0] <= 1.0 * DT + 0.002
    # 1.0 m/s^2 for 3 s, less one or two periods; the old rules gave v0 + 0.5 * 3 s
    assert fleet.v_vl[0] == pytest.approx(v0 + 3.0 - 1.5 * DT, abs=0.01)


def test_pair_simulation_kernel_matches_numpy():
    from portsim.paper.scenario import PAPER_SCENARIO_DIR, load_paper_scenario
    from portsim.paper.simulation import PairSimulation
    # noise + actuator delay, a reported fault, both paper controllers, and path mode with its docking
    # plan (the whole run: the plan is made near its end)
    for sid, name, t_s in (("S3", "smc", 5.0), ("S3", "pid", 5.0), ("S3-noisy", "rac", 5.0),
                           ("S1-feedback", "smc", 8.0), ("T1-path", "rac", None)):
        s = load_paper_scenario(PAPER_SCENARIO_DIR / f"{sid}.toml")
        cfg = replace(s.config_for(name), duration_s=t_s or s.config.duration_s)
        a = PairSimulation(cfg, backend="numpy").run()
        b = PairSimulation(cfg, backend="kernel").run()
        for key in a.series:
            np.testing.assert_allclose(b[key], a[key], rtol=0, atol=TOL, err_msg=f"{sid} {name} {key}")


# ---------------------------------------------------------------------------- traffic
def test_gap_ahead_and_body_samples_match_the_numpy_reference():
    from portsim.cosim.traffic import YieldSettings, body_samples
    rng = np.random.default_rng(13)
    settings = FleetSettings(backend="numpy")
    a = _random_fleet(rng, settings, n_pairs=10, n_lone=20)
    b = _clone(a, "kernel")
    n = a.n
    # bodies of every AGV plus some that belong to no unit, scattered around the paths
    st = a.st
    xf = np.concatenate([st.x_m + 0.6 * np.cos(st.theta_rad), rng.uniform(-250, 250, 30)])
    yf = np.concatenate([st.y_m + 0.6 * np.sin(st.theta_rad), rng.uniform(-250, 250, 30)])
    hf = rng.uniform(-np.pi, np.pi, n + 30)
    length = np.full(n + 30, 6.2)
    ref = body_samples(xf, yf, hf, length)
    got = body_samples(xf, yf, hf, length, backend="kernel")
    for g, w in zip(got, ref):
        np.testing.assert_allclose(g, w, rtol=0, atol=TOL)
    sx, sy, sv = ref
    owner = np.where(st.leader_of >= 0, st.leader_of, np.arange(n))
    s_owner = np.concatenate([owner, np.full(30, -1)])[sv]
    s_front = st.s_vl_m + 0.6
    active = st.active & (st.leader_of < 0)
    ys = YieldSettings()
    want = a.gap_ahead(s_front, np.full(n, 1.25), sx, sy, np.full(sx.size, 1.25), s_owner, ys, active, owner)
    b.advance(1)  # the kernel's cached segment index from a real step (its hint), then back to the same state
    b.st = a.st.copy()
    b.st.seg_index[:] = 0  # a stale hint: the look-up walks from wherever it starts
    got = b.gap_ahead(s_front, np.full(n, 1.25), sx, sy, np.full(sx.size, 1.25), s_owner, ys, active, owner)
    np.testing.assert_array_equal(got, want)
    assert np.isfinite(want).sum() >= 3 and np.isinf(want).sum() >= 3  # blocked and free units both


def _traffic_case(seed):
    """A random fleet (numpy and kernel twins) with front bumpers, some AGVs parked, some lone ones
    joining a leader, and lone AGVs put 5-40 m ahead on other drivers' paths (obstacles)."""
    from portsim.core.geometry import BodyGeometry
    rng = np.random.default_rng(100 + seed)
    a = _random_fleet(rng, FleetSettings(backend="numpy"), n_pairs=int(rng.integers(2, 12)), n_lone=int(rng.integers(8, 24)))
    b = _clone(a, "kernel")
    b.advance(1)  # a real step's cached segment index (the kernel's hint), then back to the same state
    b.st = a.st.copy()
    n, st, g = a.n, a.st, BodyGeometry()
    reach = np.where(st.leader_of >= 0, g.wheelbase_m + g.front_overhang_m, g.front_overhang_m)
    xf, yf, hf = st.x_m + reach * np.cos(st.theta_rad), st.y_m + reach * np.sin(st.theta_rad), st.theta_rad.copy()
    lone = np.flatnonzero((st.leader_of < 0) & (st.follower < 0))
    drivers = np.flatnonzero(st.active & (st.leader_of < 0))
    obstacles = rng.choice(lone, size=lone.size // 2, replace=False)
    for k in obstacles:
        d = rng.choice(drivers[drivers != k])
        x, y, h, _ = a.bank.paths[d].pose_at(st.s_vl_m[d] + g.front_overhang_m + rng.uniform(5.0, 40.0))
        xf[k], yf[k], hf[k] = x + rng.normal(0, 1.0), y + rng.normal(0, 1.0), h + rng.normal(0, 0.3)
    parked = rng.random(n) < 0.15
    partner = np.full(n, -1)
    joining = rng.choice(lone, size=min(3, lone.size), replace=False)
    partner[joining] = rng.choice(lone, size=joining.size)
    return a, b, xf, yf, hf, partner, parked, g


@pytest.mark.parametrize("seed", range(8))
def test_fleet_gap_ahead_in_one_call_matches_the_numpy_composition(seed):
    """`AgvFleet.traffic_gap`: owners, samples of the bodies on the road and the gap ahead in one
    kernel call, against the numpy composition (body_samples + gap_ahead), with parked AGVs and
    joining followers (a partner's body is not an obstacle to the leader it joins)."""
    from portsim.cosim.traffic import YieldSettings
    a, b, xf, yf, hf, partner, parked, g = _traffic_case(seed)
    ys = YieldSettings()
    want = a.traffic_gap(xf, yf, hf, partner, parked, g, ys)
    np.testing.assert_array_equal(b.traffic_gap(xf, yf, hf, partner, parked, g, ys), want)
    st = a.st
    drivers = st.active & (st.leader_of < 0) & ~parked
    assert np.isinf(want[~drivers]).all()  # only active drivers on the road get a gap
    everyone = a.traffic_gap(xf, yf, hf, np.full(a.n, -1), np.zeros(a.n, dtype=bool), g, ys)
    np.testing.assert_array_equal(b.traffic_gap(xf, yf, hf, np.full(a.n, -1), np.zeros(a.n, dtype=bool), g, ys), everyone)
    assert (everyone[drivers] <= want[drivers]).all()  # more bodies on the road, no partners: never more room


def test_fleet_gap_ahead_cases_block_and_free():
    """Across the family of cases above, drivers are both blocked and free (the comparison is not vacuous)."""
    from portsim.cosim.traffic import YieldSettings
    finite = infinite = 0
    for seed in range(8):
        a, _b, xf, yf, hf, partner, parked, g = _traffic_case(seed)
        gap = a.traffic_gap(xf, yf, hf, partner, parked, g, YieldSettings())
        drivers = a.st.active & (a.st.leader_of < 0) & ~parked
        finite += np.isfinite(gap[drivers]).sum()
        infinite += np.isinf(gap[drivers]).sum()
    assert finite >= 40 and infinite >= 40  # measured: 49 and 106


def test_fleet_gap_ahead_swept_path_binds_in_some_cases():
    """The gap of `AgvFleet.traffic_gap` is the nearer of the gap ahead and the swept-path stop
    (`traffic.swept_gap`, against the bodies of units without a trip), and across the cases above
    the swept path is the nearer for some drivers: the kernel and numpy are held equal on it too."""
    from portsim.cosim import traffic
    from portsim.cosim.traffic import YieldSettings
    shorter = 0
    for seed in range(8):
        a, _b, xf, yf, hf, partner, parked, g = _traffic_case(seed)
        ys = YieldSettings()
        both = a.traffic_gap(xf, yf, hf, partner, parked, g, ys)
        owner = np.where(a.st.leader_of >= 0, a.st.leader_of, np.arange(a.n))
        owner = np.where(partner >= 0, partner, owner)
        on = ~parked
        sx, sy, sv = traffic.body_samples(xf[on], yf[on], hf[on], np.full(int(on.sum()), g.length_m))
        s_owner, drive = owner[np.flatnonzero(on)[sv]], a.st.active & (a.st.leader_of < 0) & on
        hw, shw = np.full(a.n, 0.5 * g.width_m), np.full(sx.size, 0.5 * g.width_m)
        ahead = a.gap_ahead(a.st.s_vl_m + g.front_overhang_m, hw, sx, sy, shw, s_owner, ys, drive, owner)
        ids = np.flatnonzero(on & ~a.st.active[owner])  # the bodies of units without a trip
        rear_x, rear_y = xf[ids] - g.length_m * np.cos(hf[ids]), yf[ids] - g.length_m * np.sin(hf[ids])
        swept = traffic.swept_gap(*a.swept_segments(g, ys), hw, rear_x, rear_y, xf[ids], yf[ids],
                                  np.full(ids.size, 0.5 * g.width_m), owner[ids], owner, drive, ys, a.swept_reach_m(g, ys))
        np.testing.assert_array_equal(both, np.minimum(ahead, swept))
        shorter += int(np.sum(swept < ahead))
    assert shorter >= 2, shorter  # measured: 2 (seeded cases)


def test_junction_cursor_visits_fewer_spans_with_the_same_answers():
    from portsim.cosim.traffic import JunctionReservations, YieldSettings
    rng = np.random.default_rng(17)
    spans = tuple((f"J{k}", 40.0 * k + 10.0, 40.0 * k + 25.0) for k in range(30))
    ys = YieldSettings()
    fast, slow = JunctionReservations(), JunctionReservations()
    fronts = {u: rng.uniform(0, 50) for u in range(4)}
    answers = []
    for _ in range(600):
        for u in range(4):
            fronts[u] += rng.uniform(0, 1.5)
            s_rear = fronts[u] - 18.4
            gap = rng.choice([np.inf, rng.uniform(0, 40)])
            got = fast.update(u, spans, fronts[u], s_rear, ys, gap)
            want = slow.update(u, list(spans), fronts[u], s_rear, ys, gap)  # a new list: the cursor starts over
            assert got == want and fast.holder == slow.holder
            answers.append(got)
    assert np.isfinite(answers).any() and np.isinf(answers).any()
    # the cursor sits on the first span unit 0's rear has not left: the ones behind are never visited
    left = sum(s_out < fronts[0] - 18.4 for _, _, s_out in spans)
    assert left > 0 and fast._cursor[0][2] == left


def _random_spans(rng, n_junctions, s0_m=0.0):
    """A route's conflict-junction spans: (junction id, s_in, s_out), chained ones overlapping, a
    junction met twice now and then, not always in entry order."""
    spans, s = [], s0_m
    for _ in range(int(rng.integers(0, 12))):
        s += rng.uniform(0.0, 40.0)
        spans.append((f"J{rng.integers(n_junctions)}", s, s + rng.uniform(2.0, 25.0)))
    if rng.random() < 0.3:
        rng.shuffle(spans)
    return tuple(spans)


@pytest.mark.parametrize("seed", range(6))
def test_junction_reservations_kernel_matches_python(seed):
    """`CompiledJunctionReservations` (kernel.reserve_junctions, state in arrays) against the Python
    `JunctionReservations` on generated traffic: units in a changing order asking for a few shared
    junctions, standing or creeping, coupling (a longer unit: its rear jumps back), new routes after
    release_all, inactive units skipped. Same stops and holders at every step."""
    from portsim.cosim.traffic import CompiledJunctionReservations, JunctionReservations, YieldSettings
    rng = np.random.default_rng(200 + seed)
    n_units, n_junctions = int(rng.integers(3, 9)), int(rng.integers(2, 8))
    ys = YieldSettings()
    ref, got = JunctionReservations(), CompiledJunctionReservations(n_units, [f"J{k}" for k in range(n_junctions)])
    spans = [_random_spans(rng, n_junctions) for _ in range(n_units)]
    front = rng.uniform(0.0, 30.0, n_units)
    length = np.full(n_units, 6.2)
    order = list(range(n_units))
    stats = {"stops": 0, "held": 0}
    for _ in range(1500):
        for u in range(n_units):
            r = rng.random()
            if r < 0.004:  # trip over: release, a new route from where it stands
                ref.release_all(u)
                got.release_all(u)
                spans[u] = _random_spans(rng, n_junctions, front[u] - rng.uniform(0.0, 10.0))
            elif r < 0.008:  # coupled or split at rest: the unit's length changes
                length[u] = 18.4 if length[u] == 6.2 else 6.2
        if rng.random() < 0.01:
            rng.shuffle(order)  # another trip began
        front += np.where(rng.random(n_units) < 0.3, 0.0, rng.uniform(0.0, 1.5, n_units))
        rear = front - length
        gap = np.where(rng.random(n_units) < 0.5, np.inf, rng.uniform(0.0, 40.0, n_units))
        units = [u for u in order if rng.random() < 0.95]
        want = ref.update_all(units, [spans[u] for u in units], front, rear, gap, ys)
        np.testing.assert_array_equal(got.update_all(units, [spans[u] for u in units], front, rear, gap, ys), want)
        assert got.holder == ref.holder
        stats["stops"] += int(np.isfinite(want).sum())
        stats["held"] += len(ref.holder)
    assert stats["stops"] > 500 and stats["held"] > 3000, stats  # stopped and holding (measured: >= 822, >= 3835)


def test_speed_profile_passes_match_the_numpy_reference():
    """Bit for bit on generated paths, limits, starts and stops, lone units and pairs (the kernel
    skips the square root where a sample is no faster than the one before it)."""
    rng = np.random.default_rng(19)
    skipped = 0
    for (p, _) in _paths(rng, 40):
        s_stop = rng.uniform(0.3, 0.95) * p.length_m
        args = (p, s_stop, rng.uniform(2.0, 8.0), rng.uniform(0.3, 1.0), rng.uniform(0.3, 1.0), rng.uniform(0.5, 2.0))
        kw = dict(speed_start_mps=rng.uniform(0, 3), s_start_m=rng.uniform(0, 10),
                  yaw_accel_radps2=rng.choice([np.inf, 0.125]), trailing_m=rng.choice([0.0, 12.2]))
        want = speed_profile(*args, **kw)
        got = speed_profile(*args, **kw, backend="kernel")
        np.testing.assert_array_equal(got, want)
        assert want.max() > 1.0 and want[-1] == 0.0
        skipped += int(np.count_nonzero(np.diff(want) == 0.0))
    assert skipped > 20000  # samples on plateaus, where the skip applies (measured: 30 312)


def test_compiled_square_is_numpy_scalar_power_and_cached():
    """The profile's square (C's pow through glibc's `powf64`) gives numpy's float64 scalar `x ** 2`
    bit for bit, also where x * x differs in the last bit (so LLVM has not folded it into a
    product), and the passes are cached on disk (no compile at every start)."""
    if not kernel.POW_CACHED:
        pytest.skip("no powf64 in this libm: the uncached ctypes call is used")
    rng = np.random.default_rng(29)
    x = np.concatenate([rng.uniform(0.0, 8.0, 20000), rng.exponential(3.0, 20000), 10.0 ** rng.uniform(-6, 3, 10000)])
    got = np.array([kernel._square_like_numpy_scalar(v) for v in x.tolist()])
    want = np.array([np.float64(v) ** 2 for v in x])
    np.testing.assert_array_equal(got, want)
    assert np.count_nonzero(want != x * x) > 20  # the cases that tell pow from a product (measured: 48)
    assert type(kernel.speed_profile_passes._cache).__name__ != "NullCache"


def test_body_overlaps_kernel_matches_the_numpy_reference():
    """Random crowds of small and 15 m bodies (overlapping, touching-close and apart), plus pairs
    standing nose to tail as a formation does: the kernel's sweep finds the same pairs as the numpy
    check and as every pair through `polygon_clearance` without a prefilter, clearances to 1e-12."""
    from portsim.core.geometry import body_corners, body_overlaps, polygon_clearance
    from portsim.cosim import traffic
    rng = np.random.default_rng(23)
    n_hits = 0
    for _ in range(150):
        n = int(rng.integers(2, 70))
        x, y = rng.uniform(0, 80, n), rng.uniform(0, 40, n)
        h = rng.uniform(-np.pi, np.pi, n)
        length, width = rng.choice([6.2, 15.0], n), rng.choice([2.5, 3.0], n)
        k = n // 2  # nose to tail: body k's front bumper just behind (or just into) body 0's rear
        h[k] = h[0] + rng.normal(0, 0.02)
        x[k], y[k] = (np.array([x[0], y[0]]) - (length[0] + rng.uniform(-0.2, 0.3)) * np.array([np.cos(h[0]), np.sin(h[0])]))
        want = body_overlaps(x, y, h, length, width)
        got = traffic.body_overlaps(x, y, h, length, width, backend="kernel")
        assert [w[:2] for w in got] == [w[:2] for w in want]
        np.testing.assert_allclose([w[2] for w in got], [w[2] for w in want], rtol=0, atol=TOL)
        ii, jj = np.triu_indices(n, k=1)
        corners = body_corners(x, y, h, length, 0.0, width)
        brute = polygon_clearance(corners[ii], corners[jj])
        assert [w[:2] for w in got] == [(int(i), int(j)) for i, j in zip(ii[brute < 0], jj[brute < 0])]
        exempt = got[:1] and [got[0][1::-1]]  # the first pair, named the other way round
        assert traffic.body_overlaps(x, y, h, length, width, pairs_exempt=exempt, backend="kernel") == got[1:]
        assert traffic.body_overlaps(x, y, h, length, width) == want  # the numpy backend is the reference
        n_hits += len(got)
    assert n_hits > 150  # the family overlaps often


def test_wrap_is_the_modulo_bit_for_bit():
    """`kernel._wrap` skips the modulo where it is exact ([-pi, pi)): the same bits as Python's
    `(a + pi) % 2 pi - pi` (numba's float modulo) on random angles, the branch's edges and beyond."""
    import math

    rng = np.random.default_rng(7)
    pi = math.pi
    edges = [-pi, pi, 0.0, -0.0, math.nextafter(pi, 0.0), math.nextafter(-pi, -4.0), math.nextafter(pi, 4.0),
             2 * pi, -2 * pi, 1e-300, -1e-300, 1e6, -1e6, math.inf, -math.inf, math.nan]
    values = np.concatenate([rng.uniform(-pi, pi, 20000), rng.normal(0.0, 30.0, 20000), np.array(edges)])
    wrap = kernel._wrap
    got = np.array([wrap(float(a)) for a in values])
    want = np.array([(float(a) + pi) % (2 * pi) - pi for a in values])
    assert got.tobytes() == want.tobytes()
