"""Networks: committed nets match their sources; terminal_a's layout, reachability, approach
geometry, lane widths and turn radii; handover-point validation."""
from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest

from portsim.util.errors import PortsimInputError
from fixture_paths import FIXTURE_NETWORKS_DIR, NETWORKS_DIR
from portsim.network.net import build_network, load_handover_points, load_net, net_file_of, nets_equal

TERMINAL_A = NETWORKS_DIR / "terminal_a"
SINGLE_LANE = FIXTURE_NETWORKS_DIR / "single_lane_terminal"  # terminal_a before issue 12
NETWORK_DIRS = [TERMINAL_A, SINGLE_LANE] + [FIXTURE_NETWORKS_DIR / n for n in ("straight", "turn90", "merge", "own_terminal")]

AGV_MIN_TURN_RADIUS_M = 7.0  # [m] 5 m wheelbase, ~35 degree steering limit
STRAIGHT_APPROACH_M = 50.0  # [m] "straight docking approach": last 50 m straight
# "Turning approach": a ~90 degree turn whose end is 20-30 m before the point, so a pair
# (control points 12.2 m apart) is straight when it docks. netconvert's 15 m corner is a
# ~27.6 m long curve, so the whole turn lies within 55 m of the point (not 40 m: the two
# wishes "turn within 40 m" and "point 20-30 m after the turn" conflict at radius 15 m).
TURN_WINDOW_M = 55.0  # [m]
STRAIGHT_AFTER_TURN_M = 20.0  # [m]


@pytest.fixture(scope="module")
def terminal_net():
    return load_net(net_file_of(SINGLE_LANE))


@pytest.fixture(scope="module")
def terminal_points(terminal_net):
    return load_handover_points(SINGLE_LANE, net=terminal_net)


# ----------------------------------------------------------------------------- helpers

def circumradius_m(p0, p1, p2) -> float:
    a, b, c = math.dist(p0, p1), math.dist(p1, p2), math.dist(p0, p2)
    cross = (p1[0] - p0[0]) * (p2[1] - p0[1]) - (p1[1] - p0[1]) * (p2[0] - p0[0])
    if abs(cross) < 1e-9:
        return math.inf
    return a * b * c / (2.0 * abs(cross))


def min_radius_m(shape) -> float:
    """Smallest circumradius of consecutive vertex triples (segments > 0.05 m)."""
    pts = [p for k, p in enumerate(shape) if k == 0 or math.dist(p, shape[k - 1]) > 0.05]
    return min((circumradius_m(*pts[k:k + 3]) for k in range(len(pts) - 2)), default=math.inf)


def path_lanes(net, edges) -> list:
    """Lanes driven along an edge sequence, junction (internal) lanes included."""
    lanes = [edges[0].getLane(0)]
    for nxt in edges[1:]:
        conns = [c for c in lanes[-1].getOutgoing() if c.getToLane().getEdge() is nxt]
        assert conns, f"no connection {lanes[-1].getID()} -> {nxt.getID()}"
        via = conns[0].getViaLaneID()
        while via:
            internal = net.getLane(via)
            lanes.append(internal)
            via = internal.getOutgoing()[0].getViaLaneID()
        lanes.append(conns[0].getToLane())
    return lanes


def approach_headings(net, edges, pos_m: float, back_m: float) -> list[float]:
    """Headings [rad] of the path polyline over the `back_m` metres before `pos_m` on the last edge."""
    shape: list[tuple[float, float]] = []
    lanes = path_lanes(net, edges)
    for lane in lanes[:-1]:
        shape += [tuple(p) for p in lane.getShape()]
    # last lane: only up to pos_m
    last = lanes[-1].getShape()
    run_m = 0.0
    shape.append(tuple(last[0]))
    for p0, p1 in zip(last[:-1], last[1:]):
        seg_m = math.dist(p0, p1)
        if run_m + seg_m >= pos_m:
            t = (pos_m - run_m) / seg_m
            shape.append((p0[0] + t * (p1[0] - p0[0]), p0[1] + t * (p1[1] - p0[1])))
            break
        shape.append(tuple(p1))
        run_m += seg_m
    headings: list[float] = []
    dist_m = 0.0
    for p0, p1 in zip(reversed(shape[:-1]), reversed(shape[1:])):
        seg_m = math.dist(p0, p1)
        if seg_m > 1e-6:
            headings.append(math.atan2(p1[1] - p0[1], p1[0] - p0[0]))
        dist_m += seg_m
        if dist_m >= back_m:
            break
    assert dist_m >= back_m - 1e-6, "path shorter than the window"
    return headings


def max_turn_rad(headings: list[float]) -> float:
    """Largest heading difference from the heading at the point (first entry)."""
    return max(abs((h - headings[0] + math.pi) % (2 * math.pi) - math.pi) for h in headings)


def approach_paths(net, target, back_m: float) -> list[list]:
    """Every edge sequence ending at `target`'s edge that covers at least `back_m` metres
    before the point (walking incoming edges backwards)."""
    done: list[list] = []

    def walk(edges: list, covered_m: float) -> None:
        if covered_m >= back_m:
            done.append(edges)
            return
        for prev in edges[0].getIncoming():
            if prev.isSpecial():
                continue
            walk([prev] + edges, covered_m + prev.getLength() + 20.0)  # +20 m: junction, generously

    walk([net.getEdge(target.edge_id)], target.pos_m)
    return done


# ----------------------------------------------------------------------------- builds

@pytest.mark.parametrize("net_dir", NETWORK_DIRS, ids=lambda p: p.name)
def test_committed_net_matches_sources(net_dir: Path, tmp_path: Path):
    built = build_network(net_dir, tmp_path / f"{net_dir.name}.net.xml")
    assert built.is_file()
    assert nets_equal(built, net_file_of(net_dir)), f"{net_dir.name}: rebuild with `portsim net build`"
    # and the build is deterministic
    again = build_network(net_dir, tmp_path / "again.net.xml")
    assert nets_equal(built, again)


@pytest.mark.parametrize("net_dir", NETWORK_DIRS, ids=lambda p: p.name)
def test_handover_points_on_network(net_dir: Path):
    net = load_net(net_file_of(net_dir))
    points = load_handover_points(net_dir, net=net)
    assert points
    for p in points:
        lane = net.getEdge(p.edge_id).getLane(p.lane_index)
        assert 0.0 <= p.pos_m <= lane.getLength()
        # the derived pose lies on the lane centre line, at pos_m
        pos_on_lane_m, dist_m = lane.getClosestLanePosAndDist((p.x_m, p.y_m))
        assert dist_m < 1e-3, p.point_id
        assert pos_on_lane_m == pytest.approx(p.pos_m, abs=0.05), p.point_id


def test_fixture_geometry():
    straight = load_handover_points(FIXTURE_NETWORKS_DIR / "straight")
    assert [(p.x_m, p.y_m) for p in straight] == [pytest.approx((280.0, 0.0))]
    turn = load_handover_points(FIXTURE_NETWORKS_DIR / "turn90")[0]
    assert (turn.x_m, turn.y_m) == (pytest.approx(220.0, abs=1e-6), pytest.approx(65.0, abs=0.1))
    assert turn.heading_rad == pytest.approx(math.pi / 2, abs=1e-6)
    net = load_net(net_file_of(FIXTURE_NETWORKS_DIR / "turn90"))
    assert min_radius_m(net.getEdge("turn").getLane(0).getShape()) == pytest.approx(20.0, rel=0.07)
    merge_net = load_net(net_file_of(FIXTURE_NETWORKS_DIR / "merge"))
    out = merge_net.getEdge("out")
    assert sorted(e.getID() for e in out.getIncoming() if not e.isSpecial()) == ["north_in", "south_in"]


# ----------------------------------------------------------------------------- single_lane_terminal (old terminal_a)

def test_terminal_counts_and_layout(terminal_points):
    cranes = sorted((p for p in terminal_points if p.kind == "crane"), key=lambda p: p.x_m)
    blocks = sorted((p for p in terminal_points if p.kind == "block"), key=lambda p: p.x_m)
    assert len(cranes) >= 4 and len(blocks) >= 6
    crane_gaps_m = [b.x_m - a.x_m for a, b in zip(cranes[:-1], cranes[1:])]
    assert crane_gaps_m == [pytest.approx(100.0)] * (len(cranes) - 1)
    # crane points on the quay lane, heading along the quay; block points heading inland
    assert {round(p.y_m, 3) for p in cranes} == {15.0}
    assert all(abs(p.heading_rad) < 1e-6 for p in cranes)
    assert all(p.heading_rad == pytest.approx(math.pi / 2) for p in blocks)
    # apron: landside crane rail (y = 35 m) to the block ends, 120-140 m
    apron_m = min(p.y_m for p in blocks) - 5.0 - 35.0
    assert 120.0 <= apron_m <= 140.0


def test_every_point_reaches_every_other(terminal_net, terminal_points):
    for a in terminal_points:
        # leave a's edge forward (a point behind a on the same edge needs a loop)
        starts = [e for e in terminal_net.getEdge(a.edge_id).getOutgoing() if not e.isSpecial()]
        for b in terminal_points:
            if b is a:
                continue
            if a.edge_id == b.edge_id and b.pos_m > a.pos_m:
                continue
            target = terminal_net.getEdge(b.edge_id)
            assert any(terminal_net.getShortestPath(s, target)[0] for s in starts), f"{a.point_id} -> {b.point_id}"


def test_straight_and_turning_approaches(terminal_net, terminal_points):
    straight, turning = set(), set()
    for target in terminal_points:
        for edges in approach_paths(terminal_net, target, TURN_WINDOW_M):
            def turn_rad(back_m: float) -> float:
                return max_turn_rad(approach_headings(terminal_net, edges, target.pos_m, back_m))

            if turn_rad(STRAIGHT_APPROACH_M) < math.radians(1):
                straight.add(target.point_id)
            elif turn_rad(TURN_WINDOW_M) == pytest.approx(math.pi / 2, abs=math.radians(5)):
                assert turn_rad(STRAIGHT_AFTER_TURN_M) < math.radians(1), target.point_id
                turning.add(target.point_id)
    # cranes: straight along the quay lane, two also by a turn off the bypass; blocks: all by a
    # turn off the yard road, three also straight up a cross lane.
    assert {"crane_0", "crane_1", "crane_2", "crane_3", "block_1", "block_3", "block_5"} <= straight
    assert {"crane_0", "crane_2", "block_0", "block_1", "block_2", "block_3", "block_4", "block_5"} <= turning
    assert straight == {"crane_0", "crane_1", "crane_2", "crane_3", "block_1", "block_3", "block_5"}


def test_turning_approach_distance(terminal_net, terminal_points):
    """The turn into a block lane ends 20-30 m before the point (room for the pair to align)."""
    block = next(p for p in terminal_points if p.point_id == "block_2")
    lane = terminal_net.getEdge(block.edge_id).getLane(0)
    start_x_m, start_y_m = lane.getShape()[0]
    # the block lane starts where the turn's internal lane ends
    assert block.y_m - start_y_m == pytest.approx(block.pos_m)
    assert 20.0 <= block.pos_m <= 30.0


def test_lane_widths(terminal_net):
    widths_m = [lane.getWidth() for edge in terminal_net.getEdges(withInternal=True) for lane in edge.getLanes()]
    assert len(widths_m) > 50
    assert min(widths_m) >= 3.5


def test_turn_radii(terminal_net):
    internal = [lane for edge in terminal_net.getEdges(withInternal=True) if edge.isSpecial() for lane in edge.getLanes()]
    assert len(internal) > 40
    radii_m = [min_radius_m(lane.getShape()) for lane in internal]
    assert min(radii_m) >= AGV_MIN_TURN_RADIUS_M
    # netconvert draws the 15 m corner radius as a Bezier: tightest point ~12.3 m
    assert min(radii_m) == pytest.approx(12.26, abs=0.5)
    # arcs drawn in edge shapes (loop corners, block U-turns): radius 20 m
    normal = [edge.getLane(0) for edge in terminal_net.getEdges(withInternal=False)]
    assert min(min_radius_m(lane.getShape()) for lane in normal) == pytest.approx(20.0, rel=0.07)


def test_one_way_no_head_on(terminal_net):
    """No edge has a reverse twin (same nodes, opposite direction)."""
    pairs = {(e.getFromNode().getID(), e.getToNode().getID()) for e in terminal_net.getEdges(withInternal=False)}
    assert not any((b, a) in pairs for a, b in pairs)
    assert len(terminal_net.getEdges(withInternal=False)) == 33


# ----------------------------------------------------------------------------- validation

def _copy_fixture(tmp_path: Path, name: str = "straight") -> Path:
    dst = tmp_path / name
    shutil.copytree(FIXTURE_NETWORKS_DIR / name, dst)
    return dst


def _write_point(net_dir: Path, body: str) -> Path:
    toml_file = net_dir / "handover_points.toml"
    toml_file.write_text("[[point]]\n" + body, encoding="utf-8")
    return toml_file


def test_point_on_missing_edge(tmp_path: Path):
    net_dir = _copy_fixture(tmp_path)
    toml_file = _write_point(net_dir, 'point_id = "p"\nkind = "crane"\nedge_id = "nowhere"\npos_m = 5.0\n')
    with pytest.raises(PortsimInputError) as info:
        load_handover_points(net_dir)
    msg = str(info.value)
    assert str(toml_file) in msg and "'edge_id'" in msg and "'nowhere'" in msg and "'p'" in msg
    assert "\n" not in msg


@pytest.mark.parametrize(
    "body, key",
    [
        ('point_id = "p"\nkind = "crane"\nedge_id = "road_1"\npos_m = 151.0\n', "'pos_m'"),
        ('point_id = "p"\nkind = "crane"\nedge_id = "road_1"\npos_m = -1.0\n', "'pos_m'"),
        ('point_id = "p"\nkind = "gate"\nedge_id = "road_1"\npos_m = 5.0\n', "'kind'"),
        ('point_id = "p"\nkind = "crane"\nedge_id = "road_1"\npos_m = 5.0\ncolour = 1\n', "'colour'"),
        ('point_id = "p"\nkind = "crane"\nedge_id = "road_1"\npos_m = 5.0\nlane_index = 1\n', "'lane_index'"),
        ('point_id = "p"\nkind = "crane"\nedge_id = "road_1"\n', "'pos_m'"),
    ],
)
def test_point_validation_messages(tmp_path: Path, body: str, key: str):
    net_dir = _copy_fixture(tmp_path)
    toml_file = _write_point(net_dir, body)
    with pytest.raises(PortsimInputError) as info:
        load_handover_points(net_dir)
    assert str(toml_file) in str(info.value) and key in str(info.value)


def test_parking_kind_loads_and_is_drawn(tmp_path: Path):
    """"parking" is a point kind: validated like the others, drawn with its own marker."""
    from portsim.network.netmap import POINT_STYLE, plot_network

    net_dir = _copy_fixture(tmp_path)
    _write_point(net_dir, 'point_id = "park_0"\nkind = "parking"\nedge_id = "road_1"\npos_m = 20.0\n')
    (spot,) = load_handover_points(net_dir)
    assert (spot.point_id, spot.kind, spot.pos_m) == ("park_0", "parking", 20.0)
    assert POINT_STYLE["parking"] not in (POINT_STYLE["crane"], POINT_STYLE["block"])
    out = plot_network(net_file_of(net_dir), iter([spot]), tmp_path / "park.png")
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_build_errors(tmp_path: Path):
    with pytest.raises(PortsimInputError, match="missing_dir"):
        build_network(tmp_path / "missing_dir")
    broken = _copy_fixture(tmp_path)
    (broken / "straight.edg.xml").write_text(
        '<edges><edge id="x" from="west" to="nowhere"/></edges>', encoding="utf-8")
    with pytest.raises(PortsimInputError, match="netconvert failed") as info:
        build_network(broken, tmp_path / "out.net.xml")
    assert str(broken) in str(info.value)
    with pytest.raises(PortsimInputError, match="not found"):
        load_net(tmp_path / "none.net.xml")


def test_map_and_cli(tmp_path: Path):
    from portsim.cli import main
    from portsim.network.netmap import plot_network

    net = load_net(net_file_of(TERMINAL_A))
    values = {lane.getID(): 0.1 * k for k, lane in enumerate(e.getLane(0) for e in net.getEdges(withInternal=False))}
    out = plot_network(net_file_of(TERMINAL_A), load_handover_points(TERMINAL_A, net=net), tmp_path / "occ.png",
                       lane_values=values, title="occupancy")
    assert out.stat().st_size > 20_000 and out.read_bytes()[:4] == b"\x89PNG"
    assert main(["net", "map", str(TERMINAL_A), "--out", str(tmp_path / "cli.png")]) == 0
    assert (tmp_path / "cli.png").stat().st_size > 20_000
    assert main(["net", "build", str(tmp_path / "no_such_network")]) == 2
