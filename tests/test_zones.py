"""Zones from the network's own description (edge param "zone"): every lane in exactly one zone on
every shipped network and fixture, the param survives netconvert, `net check` names a lane
without a zone, a zone name the KPIs cannot carry stops the run before it starts."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fixture_paths import FIXTURE_NETWORKS_DIR, NETWORKS_DIR
from hostile import assert_one_line, run_main, scenario_copy
from portsim.network.net import build_network, load_net, net_file_of
from portsim.network.zones import UNZONED, lane_zones, network_lanes, unzoned_lanes, zone_names

NETWORKS = sorted([*NETWORKS_DIR.iterdir(), *FIXTURE_NETWORKS_DIR.iterdir()])
NETWORKS = [d for d in NETWORKS if net_file_of(d).is_file()]
PARAM = re.compile(r'\s*<param key="zone" value="[^"]*"/>')


@pytest.mark.parametrize("network", NETWORKS, ids=lambda d: d.name)
def test_every_lane_in_exactly_one_zone(network):
    net = load_net(net_file_of(network))
    lengths, zones = network_lanes(net, str(network))
    lane_ids = [lane.getID() for e in net.getEdges(withInternal=True) for lane in e.getLanes()]  # junctions' too
    assert sorted(zones) == sorted(lane_ids) and len(lane_ids) == len(set(lane_ids))  # one zone per lane, each lane once
    assert unzoned_lanes(zones) == [] and UNZONED not in zone_names(zones)
    by_zone = {z: sum(lengths[l] for l in zones if zones[l] == z) for z in zone_names(zones)}
    assert sum(by_zone.values()) == pytest.approx(sum(lengths.values()), rel=1e-12)  # the zones add up


def test_terminal_a_zones():
    """The crane interchange, the apron's roads and the yard, by the edges make_sources.py draws."""
    _, zones = network_lanes(load_net(net_file_of(NETWORKS_DIR / "terminal_a")))
    assert zone_names(zones) == ["apron", "quay", "yard"]
    assert {zones[f"qc{c}_lane{k}_0"] for c in range(4) for k in range(3)} == {"quay"}
    assert {zones[f"block{i}_{s}_0"] for i in range(6) for s in "ab"} == {"yard"}  # the loops prefixes missed
    assert zones["quay_road_0"] == zones["feed_1_0"] == zones["exit_3_0"] == "quay"
    assert zones["crane_road_0_0"] == zones["bypass_2_0"] == zones["cross_1_0"] == zones["west_1_0"] == "apron"


def test_a_junction_lane_is_in_the_zone_it_leaves_from():
    net = load_net(net_file_of(NETWORKS_DIR / "terminal_a"))
    _, zones = network_lanes(net)
    internal = [lane for e in net.getEdges(withInternal=True) if e.getFunction() == "internal" for lane in e.getLanes()]
    assert len(internal) == 97 and all(zones[lane.getID()] != UNZONED for lane in internal)
    checked = 0
    for e in net.getEdges(withInternal=False):
        for lane in e.getLanes():
            for conn in lane.getOutgoing():
                if conn.getViaLaneID():
                    assert zones[conn.getViaLaneID()] == zones[lane.getID()]
                    checked += 1
    assert checked >= 92  # every connection's junction lane; the other 5 follow a junction lane before them
    assert zones[":pe0_3_0"] == zones[":pe0_1_0"] and zones[":e_bypass_2_0"] == zones[":e_bypass_1_0"]


def test_zone_param_survives_netconvert(tmp_path):
    """Rebuilt from the sources, the net carries each edge's zone and nothing else changed."""
    work = tmp_path / "loop"
    shutil.copytree(FIXTURE_NETWORKS_DIR / "loop", work)
    net_file_of(work).unlink()
    build_network(work)
    built = lane_zones(load_net(net_file_of(work)))
    assert built == lane_zones(load_net(net_file_of(FIXTURE_NETWORKS_DIR / "loop")))
    assert set(built.values()) == {"quay", "apron", "yard"}


def _unzoned_copy(tmp_path: Path) -> Path:
    """own_terminal with the zone of edge "yard" taken out of the sources, rebuilt."""
    work = tmp_path / "own_terminal"
    shutil.copytree(FIXTURE_NETWORKS_DIR / "own_terminal", work)
    edg = work / "own_terminal.edg.xml"
    text = edg.read_text()
    head, rest = text.split('<edge id="yard"', 1)
    rest = PARAM.sub("", rest, count=1)
    edg.write_text(head + '<edge id="yard"' + rest)
    build_network(work)
    return work


def test_net_check_names_a_lane_without_a_zone(tmp_path):
    work = _unzoned_copy(tmp_path)
    assert unzoned_lanes(lane_zones(load_net(net_file_of(work)))) == ["yard_0"]
    proc = subprocess.run([sys.executable, "-m", "portsim", "net", "check", str(work), "--small-agvs", "6",
                           "--single-agvs", "2"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "lanes without a zone: yard_0" in proc.stdout
    line = assert_one_line(proc.stderr)
    assert "lane yard_0 has no zone" in line and 'param key="zone"' in line


def test_a_bad_zone_name_stops_the_run_naming_the_edge(tmp_path, capsys):
    work = tmp_path / "loop"
    shutil.copytree(FIXTURE_NETWORKS_DIR / "loop", work)
    net = net_file_of(work)
    net.write_text(net.read_text().replace('<param key="zone" value="yard"/>', '<param key="zone" value="Yard Area"/>', 1))
    out = tmp_path / "out"
    rc, err = run_main(capsys, "run", scenario_copy(tmp_path, network=work), "--out", out, "--quiet")
    assert rc == 2 and not out.exists()
    line = assert_one_line(err, str(net))
    assert "edge yard" in line and "'Yard Area'" in line
