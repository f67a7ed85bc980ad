"""SumoBridge against real SUMO (libsumo) on tiny networks built in tmp, plus the pure pose maths."""
from __future__ import annotations

import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from portsim.core.geometry import (
    body_overlaps,
    front_bumper_to_rear_axle,
    nav_deg_to_math,
    rear_axle_to_front_bumper,
)
from portsim.core.vehicle import SMALL_AGV
from portsim.sumo.bridge import SumoBridge, _binary

WHEELBASE_M = 5.0  # [m] small AGV
FRONT_OVERHANG_M = 0.6  # [m]
POS_TOL_M = 0.01  # [m] round-trip tolerance
ANGLE_TOL_DEG = 0.1  # [deg]


def _netconvert(folder: Path, nodes: str, edges: str) -> Path:
    (folder / "n.nod.xml").write_text(f"<nodes>{nodes}</nodes>")
    (folder / "e.edg.xml").write_text(f"<edges>{edges}</edges>")
    net = folder / "net.net.xml"
    subprocess.run(
        [_binary("netconvert"), "-n", str(folder / "n.nod.xml"), "-e", str(folder / "e.edg.xml"),
         "-o", str(net), "--no-turnarounds", "true", "--no-warnings", "true"],
        check=True, capture_output=True,
    )
    return net


@pytest.fixture(scope="module")
def straight_net(tmp_path_factory) -> Path:
    """Two-lane 200 m road along +x, split at x=100 (edges ab, bc)."""
    d = tmp_path_factory.mktemp("straight")
    return _netconvert(
        d,
        '<node id="a" x="0" y="0"/><node id="b" x="100" y="0"/><node id="c" x="200" y="0"/>',
        '<edge id="ab" from="a" to="b" numLanes="2" speed="10"/>'
        '<edge id="bc" from="b" to="c" numLanes="2" speed="10"/>',
    )


@pytest.fixture(scope="module")
def turn_net(tmp_path_factory) -> Path:
    """Approach along +x, then a one-lane quarter circle (r = 40 m) turning left to +y, then +y."""
    d = tmp_path_factory.mktemp("turn90")
    r = 40.0
    arc = " ".join(f"{50 + r * math.sin(p):.3f},{r - r * math.cos(p):.3f}"
                   for p in np.linspace(0.0, math.pi / 2, 19))
    return _netconvert(
        d,
        '<node id="a" x="0" y="0"/><node id="b" x="50" y="0"/>'
        f'<node id="c" x="{50 + r}" y="{r}"/><node id="d" x="{50 + r}" y="{r + 60}"/>',
        '<edge id="ab" from="a" to="b" numLanes="1" speed="10" spreadType="center"/>'
        f'<edge id="bc" from="b" to="c" numLanes="1" speed="10" spreadType="center" shape="{arc}"/>'
        '<edge id="cd" from="c" to="d" numLanes="1" speed="10" spreadType="center"/>',
    )


def _angle_diff_deg(a, b):
    return abs((np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0)


# ----- pure conversions (no SUMO) ------------------------------------------------------------
def test_rear_axle_to_front_bumper_by_hand():
    # heading 90 deg maths (north): bumper 5.6 m north of the axle, nav angle 0
    x, y, nav = rear_axle_to_front_bumper(10.0, 20.0, math.pi / 2, WHEELBASE_M, FRONT_OVERHANG_M)
    assert x == pytest.approx(10.0, abs=1e-12) and y == pytest.approx(25.6, abs=1e-12)
    assert float(nav) == pytest.approx(0.0, abs=1e-9)
    # heading 30 deg maths: offset 5.6 * (cos 30, sin 30) = (4.849742..., 2.8); nav = 60 deg
    x, y, nav = rear_axle_to_front_bumper(1.0, 2.0, math.radians(30.0), WHEELBASE_M, FRONT_OVERHANG_M)
    assert x == pytest.approx(1.0 + 5.6 * math.sqrt(3) / 2, abs=1e-12)
    assert y == pytest.approx(2.0 + 2.8, abs=1e-12)
    assert float(nav) == pytest.approx(60.0, abs=1e-9)
    # heading -135 deg maths (south-west): nav 225
    _, _, nav = rear_axle_to_front_bumper(0.0, 0.0, math.radians(-135.0), WHEELBASE_M, FRONT_OVERHANG_M)
    assert float(nav) == pytest.approx(225.0, abs=1e-9)


def test_front_bumper_to_rear_axle_inverts_vectorised():
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-100, 100, 50), rng.uniform(-100, 100, 50)
    th = rng.uniform(-math.pi, math.pi, 50)
    xf, yf, nav = rear_axle_to_front_bumper(x, y, th, WHEELBASE_M, FRONT_OVERHANG_M)
    np.testing.assert_allclose(np.hypot(xf - x, yf - y), 5.6, atol=1e-9)
    xb, yb, thb = front_bumper_to_rear_axle(xf, yf, nav, WHEELBASE_M, FRONT_OVERHANG_M)
    np.testing.assert_allclose(xb, x, atol=1e-9)
    np.testing.assert_allclose(yb, y, atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (thb - th))), 0.0, atol=1e-12)


def test_body_overlaps_pure():
    # 0 and 1 overlap (bumpers 3 m apart, same line), 2 is 30 m ahead, 3 beside 0 with 0.1 m gap
    x = np.array([0.0, 3.0, 33.0, 0.0])
    y = np.array([0.0, 0.0, 0.0, 2.6])
    th = np.zeros(4)
    hits = body_overlaps(x, y, th, 6.2, 2.5)
    assert [(i, j) for i, j, _ in hits] == [(0, 1)]
    assert hits[0][2] == pytest.approx(-2.5, abs=1e-9)  # full width overlap is the smaller depth
    assert body_overlaps(x, y, th, 6.2, 2.5, pairs_exempt=[(1, 0)]) == []
    # rotated: vehicle 1 points south, its bumper 0.5 m north of 0's axis -> 0.75 m into 0's side
    hits = body_overlaps([0.0, -3.0], [0.0, 0.5], [0.0, -math.pi / 2], [6.2, 6.2], [2.5, 2.5])
    assert [(i, j) for i, j, _ in hits] == [(0, 1)]
    assert hits[0][2] == pytest.approx(-0.75, abs=1e-9)
    # ... and 0.1 m clear of it
    assert body_overlaps([0.0, -3.0], [0.0, 1.35], [0.0, -math.pi / 2], 6.2, 2.5) == []


# ----- SUMO round trips ----------------------------------------------------------------------
@pytest.mark.parametrize("heading_deg", [0.0, 10.0, -20.0, 45.0, 90.0, 180.0, -135.0])
def test_place_round_trip_straight(straight_net, tmp_path, heading_deg):
    # pose given at the rear axle -> front bumper -> moveToXY -> read back -> rear axle
    xa, ya, th = 40.0, -2.3, math.radians(heading_deg)
    xf, yf, nav = rear_axle_to_front_bumper(xa, ya, th, WHEELBASE_M, FRONT_OVERHANG_M)
    with SumoBridge(straight_net) as b:
        b.add_vehicle("v", SMALL_AGV.type_id, ["ab", "bc"])
        for _ in range(3):  # insert, then hold the pose
            b.place(["v"], [xf], [yf], [th])
            b.step()
        x_s, y_s, th_s = b.positions(["v"])
        nav_s = b.api.vehicle.getAngle("v")
    assert math.hypot(x_s[0] - xf, y_s[0] - yf) < POS_TOL_M
    assert _angle_diff_deg(nav_s, nav) < ANGLE_TOL_DEG
    assert _angle_diff_deg(math.degrees(th_s[0]), heading_deg) < ANGLE_TOL_DEG
    xb, yb, thb = front_bumper_to_rear_axle(x_s[0], y_s[0], nav_s, WHEELBASE_M, FRONT_OVERHANG_M)
    assert math.hypot(xb - xa, yb - ya) < POS_TOL_M
    assert _angle_diff_deg(math.degrees(thb), heading_deg) < ANGLE_TOL_DEG


def test_place_round_trip_on_curve(turn_net):
    with SumoBridge(turn_net) as b:
        shape = np.array(b.api.lane.getShape("bc_0"))
        k = len(shape) // 2  # a point inside the arc, heading along the local chord
        p, q = shape[k], shape[k + 1]
        xf, yf = 0.5 * (p + q)
        th = math.atan2(q[1] - p[1], q[0] - p[0])
        assert 20.0 < math.degrees(th) < 70.0  # really on the bend
        b.add_vehicle("v", SMALL_AGV.type_id, ["ab", "bc", "cd"])
        for _ in range(3):
            b.place(["v"], [xf], [yf], [th], edge_ids=["bc"], lane_indices=[0])
            b.step()
        x_s, y_s, th_s = b.positions(["v"])
        lane = b.lane_of("v")
        nav_s = b.api.vehicle.getAngle("v")
    assert lane == "bc_0"
    assert math.hypot(x_s[0] - xf, y_s[0] - yf) < POS_TOL_M
    assert _angle_diff_deg(nav_s, 90.0 - math.degrees(th)) < ANGLE_TOL_DEG
    assert abs(math.degrees(th_s[0] - th)) < ANGLE_TOL_DEG


FIXTURE_TURN90 = Path(__file__).parent / "fixtures" / "networks" / "turn90" / "turn90.net.xml"


@pytest.mark.skipif(not FIXTURE_TURN90.is_file(), reason="shared turn90 fixture not present")
def test_place_round_trip_along_fixture_turn90():
    """Rear-axle poses along the whole r = 20 m bend of the shared fixture -> SUMO -> back."""
    with SumoBridge(FIXTURE_TURN90) as b:
        shape = np.array(b.api.lane.getShape("turn_0"))
        mid = 0.5 * (shape[1:] + shape[:-1])
        heading = np.arctan2(*(shape[1:] - shape[:-1]).T[::-1])
        bend = np.flatnonzero(np.abs(np.degrees(heading) - 45.0) < 44.0)  # strictly inside the arc
        assert bend.size >= 10
        ids = [f"v{k}" for k in range(bend.size)]
        for vid in ids:
            b.add_vehicle(vid, SMALL_AGV.type_id, ["approach", "turn"])
        xf, yf, th = mid[bend, 0], mid[bend, 1], heading[bend]
        for _ in range(2):
            b.place(ids, xf, yf, th)
            b.step()
        x_s, y_s, th_s = b.positions(ids)
        lanes = {b.lane_of(v) for v in ids}
    assert lanes == {"turn_0"}
    np.testing.assert_array_less(np.hypot(x_s - xf, y_s - yf), POS_TOL_M)
    np.testing.assert_array_less(np.degrees(np.abs(np.angle(np.exp(1j * (th_s - th))))), ANGLE_TOL_DEG)


def test_speed_follows_motion(straight_net):
    with SumoBridge(straight_net) as b:
        b.add_vehicle("v", SMALL_AGV.type_id, ["ab", "bc"])
        v_mps = 4.0
        for k in range(6):
            b.place(["v"], [20.0 + v_mps * 0.1 * k], [-1.6], [0.0], speed_mps=v_mps)
            b.step()
        assert b.speeds(["v"])[0] == pytest.approx(v_mps, abs=1e-9)


def test_sumo_speed_is_the_displacements_on_a_lane(straight_net):
    """What setPreviousSpeed does not do: on a lane SUMO reports a placed vehicle's displacement
    over the step as its speed (standing still told 3 m/s reads 0; moving 0.3 m per 0.1 s step
    told 0 reads 3 m/s). The speed told shows only where that measure fails (`SumoBridge.place`)."""
    with SumoBridge(straight_net) as b:
        b.add_vehicle("v", SMALL_AGV.type_id, ["ab", "bc"])
        for _ in range(3):
            b.place(["v"], [30.0], [-1.6], [0.0], speed_mps=3.0)
            b.step()
            assert b.speeds(["v"])[0] == 0.0
        for k in range(1, 4):
            b.place(["v"], [30.0 + 0.3 * k], [-1.6], [0.0], speed_mps=0.0)
            b.step()
            assert b.speeds(["v"])[0] == pytest.approx(3.0, abs=1e-9)


def test_lane_occupancy_one_vehicle(straight_net):
    with SumoBridge(straight_net) as b:
        b.add_vehicle("v", SMALL_AGV.type_id, ["ab", "bc"])
        for _ in range(2):
            b.place(["v"], [50.0], [-1.6], [0.0])  # centre of lane ab_1, body 43.8..50 m
            b.step()
        assert b.lane_of("v") == "ab_1"
        occ = b.lane_occupancy()
        length_m = b.lane_length_m("ab_1")
    assert occ["ab_1"] == pytest.approx(SMALL_AGV.length_m / length_m, abs=1e-6)
    assert occ["ab_0"] == 0.0 and occ["bc_1"] == 0.0


def test_overlap_reported_by_sumo_and_geometry(straight_net):
    ids = ["a", "b"]
    with SumoBridge(straight_net) as b:
        for vid in ids:
            b.add_vehicle(vid, SMALL_AGV.type_id, ["ab", "bc"])
        # first step inserts; SUMO does not check collisions in the insertion step
        b.place(ids, [30.0, 60.0], [-1.6, -1.6], [0.0, 0.0])
        b.step()
        assert b.collisions() == []
        # b's front bumper 2 m behind a's: 4.2 m of body overlap
        b.place(ids, [50.0, 48.0], [-1.6, -1.6], [0.0, 0.0])
        b.step()
        sumo_hits = b.collisions()
        x, y, th = b.positions(ids)
    assert len(sumo_hits) == 1
    t_s, collider, victim, kind = sumo_hits[0]
    assert {collider, victim} == set(ids) and kind == "collision"
    assert t_s == pytest.approx(0.2, abs=1e-9)
    hits = body_overlaps(x, y, th, SMALL_AGV.length_m, SMALL_AGV.width_m)
    assert [(i, j) for i, j, _ in hits] == [(0, 1)]
    assert hits[0][2] == pytest.approx(-2.5, abs=1e-6)  # smaller penetration: the full width


def test_no_collision_20m_apart(straight_net):
    ids = ["a", "b"]
    with SumoBridge(straight_net) as b:
        for vid in ids:
            b.add_vehicle(vid, SMALL_AGV.type_id, ["ab", "bc"])
        seen = []
        for k in range(10):
            x0 = 30.0 + 0.5 * k
            b.place(ids, [x0 + 20.0, x0], [-1.6, -1.6], [0.0, 0.0], speed_mps=5.0)
            b.step()
            seen += b.collisions()
        x, y, th = b.positions(ids)
    assert seen == []
    assert body_overlaps(x, y, th, SMALL_AGV.length_m, SMALL_AGV.width_m) == []


@pytest.mark.parametrize("exc", [ZeroDivisionError, KeyboardInterrupt])
def test_close_on_exception_then_restart(straight_net, exc):
    bridge = SumoBridge(straight_net)
    with pytest.raises(exc):
        with bridge:
            bridge.add_vehicle("v", SMALL_AGV.type_id, ["ab"])
            bridge.step()
            raise exc()
    assert not bridge.running
    bridge.close()  # idempotent
    with SumoBridge(straight_net) as b2:  # libsumo: only possible if the first one closed
        b2.step()
        assert b2.time_s == pytest.approx(0.1, abs=1e-9)


def test_second_libsumo_bridge_refused_while_running(straight_net):
    with SumoBridge(straight_net):
        with pytest.raises(RuntimeError):
            SumoBridge(straight_net).start()


def test_outputs_written(straight_net, tmp_path):
    out = tmp_path / "run"
    with SumoBridge(straight_net, out_dir=out, step_length_s=0.05) as b:
        b.add_vehicle("v", SMALL_AGV.type_id, ["ab", "bc"])
        for k in range(4):
            b.place(["v"], [20.0 + 0.25 * k], [-1.6], [0.0])
            b.step()
    cfg = out / "portsim.sumocfg"
    fcd = out / "fcd.xml"
    assert cfg.is_file() and fcd.is_file()
    opts = {e.tag: e.get("value") for e in ET.parse(cfg).getroot() if isinstance(e.tag, str)}
    assert opts["collision.action"] == "warn" and opts["step-length"] == "0.05"
    # a copy of the network next to the file, named relatively: the folder runs wherever it is moved
    assert opts["net-file"] == straight_net.name
    assert (out / straight_net.name).read_bytes() == straight_net.read_bytes()
    steps = ET.parse(fcd).getroot().findall("timestep")
    xs = [float(v.get("x")) for s in steps for v in s.findall("vehicle") if v.get("id") == "v"]
    np.testing.assert_allclose(xs, [20.0, 20.25, 20.5, 20.75], atol=1e-2)  # FCD has 2 decimals


def test_traci_backend_same_results(straight_net):
    """The traci path (used for sumo-gui) gives the same poses; it may run beside a libsumo run."""
    with SumoBridge(straight_net) as lib, SumoBridge(straight_net, use_traci=True) as tra:
        for b in (lib, tra):
            b.add_vehicle("v", SMALL_AGV.type_id, ["ab", "bc"])
            for k in range(3):
                b.place(["v"], [30.0 + 0.5 * k], [-1.2], [0.05])
                b.step()
        np.testing.assert_allclose(np.array(lib.positions(["v"])), np.array(tra.positions(["v"])), atol=1e-9)
    assert not tra.running


@pytest.mark.parametrize("network_helper", [True, False])
def test_starts_without_sumo_home(straight_net, monkeypatch, network_helper):
    monkeypatch.delenv("SUMO_HOME", raising=False)
    if not network_helper:  # the bridge's own fallback, as if portsim.network.net were absent
        monkeypatch.setitem(sys.modules, "portsim.network.net", None)
    with SumoBridge(straight_net) as b:
        b.step()
        assert b.time_s == pytest.approx(0.1, abs=1e-9)


def test_missing_net_is_input_error(tmp_path):
    from portsim.util.errors import PortsimInputError

    with pytest.raises(PortsimInputError):
        SumoBridge(tmp_path / "nope.net.xml").start()


def test_nav_angle_helper_consistent():
    assert float(nav_deg_to_math(90.0)) == pytest.approx(0.0, abs=1e-12)


def test_import_does_not_load_sumo():
    code = ("import sys, portsim, portsim.sumo.bridge, portsim.core.geometry; "
            "assert not {'libsumo', 'traci'} & set(sys.modules), sorted(sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("step_length_s", [0.1, 0.05, 0.25, 0.3])
def test_time_kept_in_python_equals_sumo_time(straight_net, step_length_s):
    """`time_s` counts SUMO's milliseconds instead of calling getTime: the same float as
    SUMO's own clock at every step (3000 steps: an error per step would add up)."""
    with SumoBridge(straight_net, step_length_s=step_length_s) as b:
        b.add_vehicle("v", SMALL_AGV.type_id, ["ab", "bc"])
        for _ in range(3000):
            t = b.step()
            assert t == b.time_s == float(b.api.simulation.getTime())
        assert b.time_s == pytest.approx(3000 * step_length_s, rel=1e-12)
