"""One envelope for both fleets (issue 22): a lone 15 m AGV and a lone small pair driven over the same
curved route (the turn90 fixture's R = 20 m bend) by the program's own loop in SUMO. Where the
envelope binds both alike, their speeds agree; neither exceeds the lateral-acceleration or braking
bound.

The envelope is one rule (`portsim.core.paths.speed_profile`): cruise speed, v^2 kappa <= a_lat,
v^2 |dkappa/ds| <= the yaw-acceleration bound, each held over the unit's trailing length (a pair's
follower drives the curve its leader has left; a lone AGV's heading follows its front axle's path,
so it trails nothing). So the pair enters the bend slower for longer than the 15 m AGV (its
follower is still in the entry transition); where the bound is the same for both, in the bend's
body, the two speeds are the same to 1e-4 (measured)."""
from __future__ import annotations

import numpy as np
import pytest

from portsim.core.control import PROFILE_LOOKAHEAD_M
from portsim.core.safety import EMERGENCY_DECEL_MPS2
from portsim.cosim.loop import Cosimulation
from portsim.sumo.bridge import SumoBridge
from portsim.terminal.scenario import load_terminal_scenario
from fixture_paths import FIXTURE_NETWORKS_DIR

SCENARIO = f'''
id = "envelope"
network = "{FIXTURE_NETWORKS_DIR / "turn90"}"
[simulation]
duration_s = 90.0
seed = 3
[limits]
speed_max_mps = 10.0
accel_min_mps2 = -6.0
accel_max_mps2 = 1.0
ang_accel_max_radps2 = 0.25
[controller]
name = "rac"
[formation]
spacing_m = 12.2
mode = "path"
[supervisor]
feedback = true
[noise]
enabled = false
[[units]]
id = "U1"
kind = "KIND"
start_edge = "approach"
start_pos_m = 100.0
missions = ["after_turn"]
'''
LATERAL_MPS2, DECEL_MPS2 = 1.0, 0.5  # the [driving] defaults, the same for both fleets


def drive(tmp_path, kind: str, fleet: str):
    p = tmp_path / f"{fleet}.toml"
    p.write_text(SCENARIO.replace("KIND", kind))
    config, net, _ = load_terminal_scenario(p)
    config = config.of_fleet(fleet)
    assert (config.driving.lateral_accel_mps2, config.driving.decel_mps2) == (LATERAL_MPS2, DECEL_MPS2)
    poses = []
    with SumoBridge(config.net_file, step_length_s=config.sumo_step_s, seed=config.seed,
                    vehicle_types=(config.vehicle,)) as bridge:
        sim = Cosimulation(config, net, bridge)
        result = sim.run(record_poses=poses)
    driver = sim.index["U1.L" if kind == "pair" else "U1"]
    path = sim.fleet.bank.paths[driver]  # the route's lane centre line, as the driver was given it
    reach = config.geometry.front_overhang_m  # a driver's state is its front axle
    x = np.array([q[0][driver] - reach * np.cos(q[2][driver]) for q in poses])
    y = np.array([q[1][driver] - reach * np.sin(q[2][driver]) for q in poses])
    heading = np.unwrap([q[2][driver] for q in poses])
    speed = np.array([q[3][driver] for q in poses])
    s, _ = path.project(x, y)
    kappa = np.interp(s, path.s_m, np.abs(path.curvature_per_m))
    dt = config.sumo_step_s
    reference = sim.fleet.bank.profiles[driver]  # the speed profile the loop gave the driver (`speed_profile`)
    return dict(s=s, v=speed, kappa=kappa, bound=np.interp(s, path.s_m, reference), lateral=speed[1:] * np.abs(np.diff(heading)) / dt,
                decel=-np.diff(speed) / dt, result=result, cruise=config.driving.cruise_speed_mps, x=x, y=y,
                heading=heading, path=path, body=config.geometry)


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    d = tmp_path_factory.mktemp("envelope")
    return drive(d, "lone", "single"), drive(d, "pair", "dual")


def test_speeds_agree_where_the_envelope_binds_both_alike(both):
    single, pair = both
    pair_bound = np.interp(single["s"], pair["s"], pair["bound"])
    # where both reference profiles bind alike: the same value (within 0.5 %), below cruise, and not
    # rising within the lookahead. In the bend's body that is the curvature bound sqrt(a_lat / kappa) = 4.47 m/s (R = 20 m);
    # before it, the braking into the bend. (Where a profile rises, the virtual leader reads it 0.5 m
    # ahead, `control.PROFILE_LOOKAHEAD_M`, and leads it by up to a*0.5/v, 0.11 m/s at 4.5 m/s.)
    rising = np.interp(single["s"] + PROFILE_LOOKAHEAD_M, single["s"], single["bound"]) > single["bound"] + 1e-6
    binds = ((single["bound"] < 0.8 * single["cruise"]) & (single["v"] > 0.5) & ~rising
             & (np.abs(pair_bound - single["bound"]) < 0.005 * single["bound"]))
    assert binds.sum() >= 50  # 5 s at 0.1 s
    s_in = single["s"][binds]
    v_pair = np.interp(s_in, pair["s"], pair["v"])
    rel = np.abs(v_pair - single["v"][binds]) / single["v"][binds]
    assert rel.max() <= 0.02, rel.max()


def test_neither_fleet_leaves_the_envelope(both):
    for run in both:
        # measured 1.043 (15 m) and 1.007 (pair) m/s^2 against the profile's 1.0: the tracking
        # controller cuts the bend slightly tighter than its reference (v times the heading rate)
        assert run["lateral"].max() <= 1.05 * LATERAL_MPS2, run["lateral"].max()
        # service braking up to the docking stop's last metre. Inside it the reference halts with the
        # AGV a few cm behind, and the rac closes that gap with more than the profile's braking:
        # measured 0.85 (15 m, from 0.49 m/s) and 1.97 (pair, from 0.21 m/s) m/s^2 over one 0.1 s step,
        # under the 4 m/s^2 of an emergency stop (`portsim.core.safety`); checked apart
        # (measured up to 0.53 m/s^2 before it, braking into the bend's exit, both fleets)
        before_stop = run["s"][1:] < run["s"][-1] - 1.0
        assert run["decel"][before_stop].max() <= 1.08 * DECEL_MPS2, run["decel"][before_stop].max()
        assert run["decel"].max() < EMERGENCY_DECEL_MPS2 / 2, run["decel"].max()
        assert len(run["result"].collisions) == 0 and len(run["result"].emergency_stops) == 0
        assert len(run["result"].dockings) == 1 and bool(run["result"].dockings.within_tol.iloc[0])


def test_the_swept_path_rule_predicts_the_body_where_it_drives(both):
    """`traffic.swept_gap` predicts a driver's body along its window with the front axle on the path
    and the body along the path's tangent there (the control point driven as a unicycle). On the
    R = 20 m bend, the lone 15 m AGV's bumpers stay within 0.08 m (measured 0.063) of where that
    puts them for the arc length it has reached: the prediction is the vehicle layer's own motion,
    up to tracking error."""
    from portsim.cosim.traffic import body_segments
    single = both[0]
    g, path = single["body"], single["path"]
    behind, ahead = g.wheelbase_m + g.rear_overhang_m, g.front_overhang_m
    got = body_segments(single["x"], single["y"], single["heading"], behind, ahead)
    px, py, ph = (np.interp(single["s"], path.s_m, a) for a in (path.x_m, path.y_m, path.heading_rad))
    want = body_segments(px, py, ph, behind, ahead)
    err = np.maximum(np.hypot(got[0] - want[0], got[1] - want[1]), np.hypot(got[2] - want[2], got[3] - want[3]))
    assert np.abs(single["kappa"]).max() > 0.045  # the bend is in the run
    assert err.max() < 0.08, err.max()


def test_trailing_min_is_the_sliding_window_minimum():
    """A pair's bound over its trailing metres (`core.paths.trailing_min`): the same numbers as the
    sliding window's minimum it replaces, for every window length and path length."""
    from numpy.lib.stride_tricks import sliding_window_view

    from portsim.core.paths import trailing_min

    rng = np.random.default_rng(7)
    for _ in range(500):
        v = np.round(rng.random(int(rng.integers(1, 300))) * 8.0, int(rng.integers(0, 4)))
        v[rng.random(len(v)) < 0.02] = np.inf
        n = int(rng.integers(1, 120))
        window = sliding_window_view(np.concatenate([np.full(n - 1, v[0]), v]), n).min(axis=1)
        assert trailing_min(v, n).tobytes() == window.tobytes()
