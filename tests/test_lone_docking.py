"""A lone AGV docks its load, not its control point (`rac` section 6): the small AGV's container sits
2.5 m behind the front axle it steers, so a heading error at the stop (the crab of a side wind) moves
the container by 2.5 m x the angle. A generated family of lone final approaches under the windy-wet
scenario's [noise], driven by the network fleet (`cosim.fleet.AgvFleet`, the compiled kernel as the
program runs it), docked with the lever law and without; and a held drift against its closed form."""
from __future__ import annotations

import math

import numpy as np
import pytest

from portsim.core.controllers import make_controller
from portsim.core.docking import body_centre_behind_front_axle_m, docking_errors, within_tolerance
from portsim.core.kinematics import ActuatorLimits, AgvState
from portsim.core.noise import NoiseConfig
from portsim.core.paths import path_from_polyline, speed_bound, speed_profile
from portsim.core.vehicle import SMALL_AGV
from portsim.cosim.fleet import AgvFleet, FleetSettings
from straight_stop import brake_to_stop

DT = 0.01  # [s]
LIMITS = ActuatorLimits(ang_accel_max_radps2=0.25)  # the printed limit; the small AGV's 5 m wheelbase, 35 deg
LEVER_M = body_centre_behind_front_axle_m(SMALL_AGV.body)  # 2.5 m
# scenarios/terminal_a_windy_wet.toml's [noise] over the terminal defaults
WINDY_WET = NoiseConfig(position_std_m=0.01, heading_std_rad=math.radians(0.2), delay_s=0.05, speed_bias=-0.02,
                        gust_drift_std_rad=math.radians(0.3), gust_tau_s=2.0, yaw_rate_factor=0.9)
POS_TOL_M, HEADING_TOL_RAD = 0.02, 0.035


def _approach(rng):
    """A lead-in straight, on two of three approaches an arc of 30-90 deg either way (R 12-40 m), a final
    straight of 12-40 m; cruise 1-6 m/s, braking 0.3-1 m/s^2. Returns (path, stop s, cruise, decel)."""
    pts = [np.zeros(2), np.array([rng.uniform(10.0, 40.0), 0.0])]
    heading = 0.0
    if rng.random() < 2.0 / 3.0:
        turn, radius = rng.choice([-1.0, 1.0]) * math.radians(rng.uniform(30.0, 90.0)), rng.uniform(12.0, 40.0)
        centre = pts[-1] + radius * np.array([-math.sin(heading), math.cos(heading)]) * np.sign(turn)
        for a in np.linspace(0.0, turn, 40)[1:]:
            h = heading + a
            pts.append(centre - radius * np.array([-math.sin(h), math.cos(h)]) * np.sign(turn))
        heading += turn
    final = rng.uniform(12.0, 40.0)
    pts.append(pts[-1] + (final + 5.0) * np.array([math.cos(heading), math.sin(heading)]))
    path = path_from_polyline(np.array(pts))
    return path, path.length_m - 5.0, rng.uniform(1.0, 6.0), rng.uniform(0.3, 1.0)


def _dock_family(n: int, seed: int, lever_m: float):
    """Drive n generated lone approaches to rest; the docking rows of their containers."""
    rng = np.random.default_rng(seed)
    approaches = [_approach(rng) for _ in range(n)]
    pose = np.array([p.pose_at(0.0)[:3] for p, *_ in approaches])
    settings = FleetSettings(controller="rac", limits=LIMITS, formation_mode="path", dt_s=DT, noise=WINDY_WET,
                             noise_seed=seed, load_lever_m=lever_m)
    fleet = AgvFleet(settings, AgvState(pose[:, 0], pose[:, 1], pose[:, 2]))
    for u, (path, s_stop, cruise, decel) in enumerate(approaches):
        bound = speed_bound(path, cruise, 1.0, 0.125)
        profile = speed_profile(path, s_stop, cruise, 1.0, decel, 1.0, yaw_accel_radps2=0.125, bound_mps=bound)
        fleet.assign_path(u, path, profile, 0.0, s_stop, bound)
    for _ in range(4000):  # 400 s at most
        fleet.advance(10)
        if np.all(fleet.v_vl == 0.0) and np.all(np.abs(fleet.st.speed_mps) < 0.005):
            break
    st = fleet.state
    rows = []
    for u, (path, s_stop, *_rest) in enumerate(approaches):
        x, y, h, _ = path.pose_at(s_stop - LEVER_M)  # the handover point: where the container's centre belongs
        rows.append(docking_errors((x, y), h, (st.x_m[u], st.y_m[u], st.theta_rad[u]), None, SMALL_AGV.body, 12.2))
    assert np.all(fleet.v_vl == 0.0) and np.all(np.abs(st.speed_mps) < 0.005)  # all at rest
    return rows


def _share_within(rows) -> float:
    return float(np.mean([within_tolerance(r, POS_TOL_M, HEADING_TOL_RAD) for r in rows]))


def test_a_lone_agv_docks_its_container_in_the_wind():
    rows = _dock_family(60, seed=19, lever_m=LEVER_M)
    pos = np.array([r["pos_err_m"] for r in rows])
    heading = np.abs([r["heading_err_rad"] for r in rows])
    front = np.array([r["leader_pos_err_m"] for r in rows])
    # measured: all 60 within, container p95 7.0 mm, max 8.0 mm; heading max 17.6 mrad (the zero
    # dynamics' cost, inside the 35 mrad tolerance; 24.6 mrad with the blend on the reference's distance
    # to go alone, without the unit's lag behind it)
    assert _share_within(rows) == 1.0
    assert np.percentile(pos, 95) < 0.0080 and pos.max() < 0.0095, (np.percentile(pos, 95), pos.max())
    assert heading.max() < 0.020, heading.max()
    # the control point is what gave way: it stands off its own target by more than the container
    # (medians measured 14.8 and 4.5 mm)
    assert np.median(front) > 2.0 * np.median(pos), (np.median(front), np.median(pos))


def test_without_the_lever_the_crab_moves_the_container():
    # the same family steering the front axle only (lever 0, the law before section 6): the heading
    # at rest carries the crab and the container misses by up to 2.5 m x the angle
    rows = _dock_family(60, seed=19, lever_m=0.0)
    pos = np.array([r["pos_err_m"] for r in rows])
    assert _share_within(rows) < 0.75, _share_within(rows)  # measured 0.65
    assert pos.max() > 0.035, pos.max()  # measured 40.6 mm


def _held_drift_docking(drift_rad: float, lever_m: float):
    """A lone AGV, exact sensing, no delay, brakes from 3 m/s at 0.5 m/s^2 to a stop along y = 0 while a
    held side force drifts it at `drift_rad`. Returns (front axle y, heading, container y) at rest."""
    noise = NoiseConfig(gust_drift_std_rad=0.005, position_std_m=0.01, heading_std_rad=0.003)  # the observer's model
    ctrl = make_controller("rac", {}, LIMITS, DT, noise=noise)
    state = ctrl.init_state(1)
    ctrl.set_lever(state, slice(None), lever_m)
    _x, y, th, v, _s = brake_to_stop(ctrl, state, LIMITS, DT, 3.0, 3.0, drift_rad)
    assert v < 1e-3
    return y, th, y - LEVER_M * math.sin(th)


def test_a_held_drift_against_the_closed_form():
    eta = 0.005  # [rad] about one std of the windy-wet gust
    # front axle only: it crabs, heading -eta off the lane (its course along it), and the container
    # stops LEVER_M sin(eta) = 12.5 mm to the side of where the front axle is
    y_f, th, y_c = _held_drift_docking(eta, 0.0)
    assert th == pytest.approx(-eta, rel=0.15)
    assert abs(y_c - y_f) == pytest.approx(LEVER_M * math.sin(eta), rel=0.15)
    # (measured: heading -4.6 mrad, front 5.7 mm, container 17.3 mm off). With the lever the container
    # is put on the lane (measured 1.2 mm) and the front axle is what stands aside (19.3 mm), its
    # heading turned to the other side of the lane (7.3 mrad)
    y_f, th, y_c = _held_drift_docking(eta, LEVER_M)
    assert abs(y_c) < 0.0015, y_c
    assert y_f > 0.015 and th > 0.005, (y_f, th)
