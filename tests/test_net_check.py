"""terminal_a (issue 12 layout) and `portsim net check` on it, on the own_terminal fixture (a
planner's hand-drawn network) and on broken copies of it."""
from __future__ import annotations

import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fixture_paths import FIXTURE_NETWORKS_DIR, NETWORKS_DIR
from portsim.network.check import FleetRoom, check_network, small_agv_min_radius_m
from portsim.network.net import build_network, load_buffers, load_handover_points, load_net, net_file_of
from portsim.network.routes import Router, approach_of, route_path

TERMINAL_A = NETWORKS_DIR / "terminal_a"
OWN = FIXTURE_NETWORKS_DIR / "own_terminal"


@pytest.fixture(scope="module")
def net():
    return load_net(net_file_of(TERMINAL_A))


@pytest.fixture(scope="module")
def points(net):
    return load_handover_points(TERMINAL_A, net=net)


@pytest.fixture(scope="module")
def report(net):
    return check_network(TERMINAL_A, [FleetRoom("small", 80, 6.2, 8.2), FleetRoom("single", 40, 15.0, 17.0)], net=net)


def test_cranes_blocks_and_spots(points):
    cranes: dict[str, list] = {}
    blocks: dict[str, list] = {}
    for p in points:
        (cranes if p.kind == "crane" else blocks).setdefault(p.station_id, []).append(p)
    assert len(cranes) == 4 and all(len(v) == 3 for v in cranes.values())
    assert len(blocks) == 6 and all(len(v) == 2 for v in blocks.values())
    # three parallel handover lanes under each crane: separate edges, same x, 4 m apart, along the quay
    for spots in cranes.values():
        assert len({p.edge_id for p in spots}) == 3
        assert {round(p.x_m, 6) for p in spots} == {round(spots[0].x_m, 6)}
        assert sorted(p.y_m for p in spots) == pytest.approx([12.0, 16.0, 20.0])
        assert all(abs(p.heading_rad) < 1e-6 for p in spots)
    xs = sorted(v[0].x_m for v in cranes.values())
    assert [b - a for a, b in zip(xs[:-1], xs[1:])] == pytest.approx([130.0] * 3)
    # blocks perpendicular to the quay, spots heading inland, 13 m inside the block's waterside end
    # (make_sources.py: a 15 m AGV queued behind one being served clears the yard-road junction);
    # apron 120-140 m behind the landside rail (y = 35)
    assert all(p.heading_rad == pytest.approx(math.pi / 2) for v in blocks.values() for p in v)
    apron_m = min(p.y_m for v in blocks.values() for p in v) - 13.0 - 35.0
    assert 120.0 <= apron_m <= 140.0


def test_one_way_no_head_on(net):
    pairs = {(e.getFromNode().getID(), e.getToNode().getID()) for e in net.getEdges(withInternal=False)}
    assert not any((b, a) in pairs for a, b in pairs)


def test_two_bypass_roads_past_every_crane(net, points):
    """The crane road and the bypass both run the whole quay, inland of every crane's spots."""
    xs = [p.x_m for p in points if p.kind == "crane"]
    for prefix in ("crane_road_", "bypass_"):
        edges = [e for e in net.getEdges(withInternal=False) if e.getID().startswith(prefix)]
        shape_x = [x for e in edges for x, _y in e.getLane(0).getShape()]
        assert min(shape_x) < min(xs) and max(shape_x) > max(xs), prefix


def test_straight_and_turning_approaches(net, points):
    """From every other point, classify the approach the co-simulation's router would take."""
    router = Router.for_points(net, points)
    seen: dict[str, set] = {"crane": set(), "block": set()}
    for b in points:
        for a in points:
            if a is b:
                continue
            edges, _length_m = router.route(a.edge_id, a.pos_m, b.edge_id, b.pos_m)
            rp = route_path(net, edges)
            seen[b.kind].add(approach_of(rp.path, rp.edge_start_s_m[-1] + b.pos_m))
    assert seen == {"crane": {"straight", "turning"}, "block": {"straight", "turning"}}


def test_routes_keep_out_of_other_handover_lanes(net, points):
    """No route from a point to another threads a crane pocket or block loop on its way; where the
    plain shortest path (no penalty) does not either, the route is that path, metre for metre."""
    router, plain = Router.for_points(net, points), Router(net)
    lanes = {p.edge_id for p in points}
    threading = 0
    for a in points:
        for b in points:
            if a is b:
                continue
            edges, length_m = router.route(a.edge_id, a.pos_m, b.edge_id, b.pos_m)
            assert not lanes & set(edges[1:-1]), (a.point_id, b.point_id, edges)
            plain_edges, plain_m = plain.route(a.edge_id, a.pos_m, b.edge_id, b.pos_m)
            if lanes & set(plain_edges[1:-1]):
                threading += 1
                assert length_m > plain_m  # the short cut it gives up
            else:
                assert (edges, length_m) == (plain_edges, pytest.approx(plain_m, abs=1e-9))
    assert threading > 0  # terminal_a has such short cuts (block loops from the cross lanes)


def test_check_report_on_terminal_a(report):
    assert report.first_error() is None
    assert not report.unreachable and len(report.corners) == 24 * 23 + 2 * 24 * len(load_buffers(TERMINAL_A))
    assert report.min_lane_width_m == pytest.approx(4.0)
    # tightest corner: netconvert's 15 m node radius at the west-lane splits, 11.4 m as measured,
    # above the small AGV's 5 m / tan(35 deg) = 7.14 m
    assert report.small_min_radius_m == pytest.approx(5.0 / math.tan(math.radians(35.0)))
    assert report.tightest.radius_m == pytest.approx(11.4, abs=0.3)
    assert report.tightest.radius_m > report.small_min_radius_m
    # buffer: room for both fleets doubled (80 small, 40 single). Per side of an edge, one bay
    # every 8.2 m (small) / 17 m (single) from 12 m + the AGV's length to the stretch's end:
    # bypass_0 (12..151 m) 17 / 8, bypass_1 and _2 (12..124 m) 13 / 6, crane_road_0 (12..149 m) 16 / 8
    assert [n for _f, n in report.room] == [2 * (17 + 13 + 13 + 16), 2 * (8 + 6 + 6 + 8)] == [118, 56]


def test_committed_points_match_the_generator(tmp_path):
    """make_sources.py writes what is committed (nodes, edges, connections, points)."""
    work = tmp_path / "terminal_a"
    shutil.copytree(TERMINAL_A, work)
    proc = subprocess.run([sys.executable, str(work / "make_sources.py")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    for name in ("terminal_a.nod.xml", "terminal_a.edg.xml", "terminal_a.con.xml", "handover_points.toml"):
        assert (work / name).read_text() == (TERMINAL_A / name).read_text(), name


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "portsim", "net", "check", *args], capture_output=True, text=True)


def test_cli_ok_on_terminal_a_and_own_terminal():
    proc = _cli("terminal_a")
    assert proc.returncode == 0, proc.stderr
    assert "result: ok" in proc.stdout and "tightest radius 11.4 m" in proc.stdout
    assert "small fleet: 118 bays" in proc.stdout and "for 40 AGVs: ok" in proc.stdout
    proc = _cli(str(OWN), "--small-agvs", "6", "--single-agvs", "2")
    assert proc.returncode == 0, proc.stderr
    assert "20 of 20 routes exist" in proc.stdout


def _broken_copy(tmp_path: Path) -> Path:
    dst = tmp_path / "own_terminal"
    shutil.copytree(OWN, dst)
    return dst


def test_unreachable_point_exits_2_naming_it(tmp_path):
    d = _broken_copy(tmp_path)
    nod = d / "own_terminal.nod.xml"
    nod.write_text(nod.read_text().replace("</nodes>", '    <node id="lost_a" x="100" y="200"/>\n'
                                                        '    <node id="lost_b" x="150" y="200"/>\n</nodes>'))
    edg = d / "own_terminal.edg.xml"
    edg.write_text(edg.read_text().replace("</edges>", '    <edge id="lost" from="lost_a" to="lost_b" numLanes="1" width="4"/>\n</edges>'))
    hp = d / "handover_points.toml"
    hp.write_text(hp.read_text() + '\n[[point]]\npoint_id = "block_9"\nkind = "block"\nedge_id = "lost"\npos_m = 20.0\n')
    build_network(d)
    proc = _cli(str(d), "--small-agvs", "6", "--single-agvs", "2")
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert "\n" not in line and "block_9" in line and "cannot reach" in line


def test_too_tight_corner_exits_2_naming_the_edge(tmp_path):
    d = _broken_copy(tmp_path)
    edg = d / "own_terminal.edg.xml"
    # the quay exit's 20 m arc replaced by a 3 m one: tighter than the small AGV can steer
    text = re.sub(r'(id="quay_out".*?shape=")[^"]*(")', lambda m: m.group(1) + "180,0 237,0 238.5,0.4 239.6,1.5 240,3 240,20" + m.group(2), edg.read_text())
    edg.write_text(text)
    build_network(d)
    rep = check_network(d)
    assert rep.tightest.where == "edge quay_out" and rep.tightest.radius_m < small_agv_min_radius_m()
    proc = _cli(str(d), "--small-agvs", "6", "--single-agvs", "2")
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert "\n" not in line and "edge quay_out" in line and "below the small AGV's minimum 7.14 m" in line


def test_buffer_too_small_names_the_fleet(tmp_path):
    proc = _cli(str(OWN), "--small-agvs", "13", "--single-agvs", "2")
    assert proc.returncode == 2 and "small fleet's 13 AGVs" in proc.stderr and "12 bays" in proc.stderr


def test_buffer_spots_and_validation(tmp_path):
    (stretch,) = load_buffers(OWN)
    # 5..55 m, both sides: fronts at 5 + 6.2, then every 8.2 m while <= 55: 6 positions x 2 sides
    assert stretch.spots(8.2, 6.2) == [11.2, 19.4, 27.6, 35.8, 44.0, 52.2] * 2
    d = _broken_copy(tmp_path)
    hp = d / "handover_points.toml"
    hp.write_text(hp.read_text().replace("end_m = 55.0", "end_m = 500.0"))
    from portsim.util.errors import PortsimInputError

    with pytest.raises(PortsimInputError, match=r"handover_points.toml: buffer #1: keys 'start_m', 'end_m'"):
        load_buffers(d)


@pytest.mark.parametrize("key, n, fleet, room", [("small_agvs", 119, "small", 118), ("single_agvs", 57, "single", 56)])
def test_fleet_sizes_checked_against_the_buffer_at_load(tmp_path, key, n, fleet, room):
    from portsim.terminal.scenario import load_terminal_scenario, resolve_scenario
    from portsim.util.errors import PortsimInputError

    text = resolve_scenario("terminal_a").read_text()
    text = re.sub(rf"^{key} = \d+", f"{key} = {n}", text, flags=re.M)
    p = tmp_path / "big.toml"
    p.write_text(text)
    with pytest.raises(PortsimInputError) as info:
        load_terminal_scenario(p)
    msg = str(info.value)
    assert f"big.toml: [fleets] {key}: the {fleet} fleet's {n} AGVs do not fit in the buffer of terminal_a ({room} bays" in msg
    # both fleets doubled fit
    text = re.sub(r"^small_agvs = \d+", "small_agvs = 80", re.sub(r"^single_agvs = \d+", "single_agvs = 40", text, flags=re.M), flags=re.M)
    p.write_text(text)
    config, _net, _ = load_terminal_scenario(p)
    assert (config.n_small_agvs, config.n_single_agvs) == (80, 40)


def test_seed_draws_the_job_list():
    from portsim.terminal.scenario import load_terminal_scenario, resolve_scenario

    path = resolve_scenario("terminal_a")
    one, _, _ = load_terminal_scenario(path, seed=1)
    again, _, _ = load_terminal_scenario(path, seed=1)
    two, _, _ = load_terminal_scenario(path, seed=2)
    assert one.workload.jobs == again.workload.jobs and one.workload.jobs != two.workload.jobs
    assert (one.seed, two.seed) == (1, 2)


@pytest.mark.parametrize("table", ["point", "buffer"])
def test_a_point_or_bay_on_a_lane_other_than_0_is_refused(tmp_path, table):
    """The routes run along lane 0 of every edge: a crane spot on lane 1 was docked at from lane 0,
    4 m off, and its moves still counted."""
    from portsim.util.errors import PortsimInputError

    d = _broken_copy(tmp_path)
    edge = "yard" if table == "point" else "west"
    edg = d / "own_terminal.edg.xml"
    edg.write_text(re.sub(rf'(id="{edge}"[^>]*?)numLanes="1"', r'\1numLanes="2"', edg.read_text()))
    build_network(d)
    hp = d / "handover_points.toml"
    text = hp.read_text()
    if table == "point":
        text = text.replace('edge_id = "yard"\npos_m = 190.0', 'edge_id = "yard"\nlane_index = 1\npos_m = 190.0')
        where = "point 'block_1'"
    else:
        # two lanes' wider junctions shorten the edge to 30.2 m
        text = text.replace('edge_id = "west"\n', 'edge_id = "west"\nlane_index = 1\n').replace("end_m = 55.0", "end_m = 25.0")
        where = "buffer #1"
    hp.write_text(text)
    load = load_handover_points if table == "point" else load_buffers
    with pytest.raises(PortsimInputError) as info:
        load(d)
    assert str(info.value) == (f"{hp}: {where}: key 'lane_index': 1: portsim's AGVs drive lane 0 of every edge; "
                               "model parallel lanes as parallel one-lane edges (as networks/terminal_a does)")
    hp.write_text(text.replace("lane_index = 1", "lane_index = 0"))
    assert len(load(d)) == (4 if table == "point" else 1)


def test_net_check_lists_a_point_on_a_bend_and_fails(tmp_path):
    d = tmp_path / "loop"
    shutil.copytree(FIXTURE_NETWORKS_DIR / "loop", d)
    hp = d / "handover_points.toml"
    hp.write_text(hp.read_text().replace('edge_id = "quay"\nlane_index = 0\npos_m = 150.0',
                                         'edge_id = "quay"\nlane_index = 0\npos_m = 275.0'))
    rep = check_network(d)
    # every route into crane_0 comes along the quay: the same 0.74 rad under the 15 m carrier
    assert {b.point for b in rep.bent} == {"crane_0"}
    assert [round(b.turn_rad, 2) for b in rep.bent] == [0.74]
    assert rep.fit_error().startswith("loop: point crane_0: the path from block_0 turns 0.74 rad under a docked carrier")
    assert "handover footprints: BENT under a docked carrier (15.0 m, at most 0.02 rad); crane_0 0.74 rad" in rep.lines()
    # the arc starts 260 m along the lane (x = 280), eased over the path's 3 m smoothing: the
    # carrier's front 7.5 m ahead of pos_m = 253 is on it (0.040 rad), of 251 not (0.0015)
    hp.write_text(hp.read_text().replace("pos_m = 275.0", "pos_m = 253.0"))
    assert [round(b.turn_rad, 3) for b in check_network(d).bent] == [0.04]
    hp.write_text(hp.read_text().replace("pos_m = 253.0", "pos_m = 251.0"))
    assert check_network(d).bent == []


@pytest.mark.parametrize("n_small, fits", [(10, True), (11, False)])
def test_without_a_buffer_net_check_counts_the_depot_the_run_parks_in(tmp_path, n_small, fits):
    """The loop has no [[buffer]]: a run parks its fleets in generated depot slots (10 for the
    small AGVs), so net check counts those, and agrees with the scenario loader."""
    from portsim.terminal.scenario import load_terminal_scenario
    from portsim.util.errors import PortsimInputError

    loop = FIXTURE_NETWORKS_DIR / "loop"
    proc = _cli(str(loop), "--small-agvs", str(n_small), "--single-agvs", "2")
    assert f"depot room (no [[buffer]]), small fleet: 10 generated slots for {n_small} AGVs: " in proc.stdout
    scenario = tmp_path / "s.toml"
    scenario.write_text(f'id = "s"\nnetwork = "{loop}"\n[simulation]\nduration_s = 60\n[workload]\nn_jobs = 4\n'
                        f"[fleets]\nsmall_agvs = {n_small}\nsingle_agvs = 2\n")
    if fits:
        assert proc.returncode == 0 and proc.stdout.strip().endswith("result: ok")
        load_terminal_scenario(scenario)
    else:
        assert proc.returncode == 2
        assert proc.stderr.strip() == ("portsim: error: loop: the depot (no [[buffer]]: slots on the edges without a "
                                       "handover point) holds 10 slots for the small fleet's 11 AGVs")
        with pytest.raises(PortsimInputError, match="do not fit in the depot of loop"):
            load_terminal_scenario(scenario)


def test_a_depot_with_no_slot_says_to_add_a_buffer(tmp_path):
    """Every edge of the loop carries a handover point once the west one does: no depot slot, and
    no fleet size would help."""
    from portsim.terminal.scenario import load_terminal_scenario
    from portsim.util.errors import PortsimInputError

    d = tmp_path / "loop"
    shutil.copytree(FIXTURE_NETWORKS_DIR / "loop", d)
    hp = d / "handover_points.toml"
    hp.write_text(hp.read_text() + '\n[[point]]\npoint_id = "park_0"\nkind = "parking"\nedge_id = "west"\npos_m = 40.0\n'
                  '\n[[point]]\npoint_id = "park_1"\nkind = "parking"\nedge_id = "east"\npos_m = 40.0\n')
    scenario = tmp_path / "s.toml"
    scenario.write_text(f'id = "s"\nnetwork = "{d}"\n[simulation]\nduration_s = 60\n[workload]\nn_jobs = 4\n')
    with pytest.raises(PortsimInputError) as info:
        load_terminal_scenario(scenario)
    assert str(info.value) == (f"{scenario}: [fleets] single_agvs: the single fleet's 5 AGVs do not fit in the depot of "
                               "loop (0 slots of 20 m on 0 edges without a handover point; give the network [[buffer]] "
                               "stretches in loop/handover_points.toml)")
