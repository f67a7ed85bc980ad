"""Where units wait for a junction: clear of the bodies turning through it
(`portsim.network.clearance`), and the co-simulation's reserved spans moved back to it."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fixture_paths import FIXTURE_NETWORKS_DIR
from portsim.core.geometry import segment_distance as segment_distance_m
from portsim.network.clearance import SAMPLE_STEP_M, entry_setbacks
from portsim.network.net import load_net, net_file_of
from portsim.network.routes import conflict_junctions

TEE = FIXTURE_NETWORKS_DIR / "tee"  # a from the west and b from the south merge at j into c, north


@pytest.fixture(scope="module")
def tee():
    net = load_net(net_file_of(TEE))
    return net, conflict_junctions(net)


@pytest.mark.parametrize("width_m", [3.0, 12.0, 14.0, 14.2, 16.0, 20.0])
def test_the_setback_on_a_tee_is_its_closed_form(tee, width_m):
    """a's lane ends at x = -10 (y = -2), b's movement runs straight up x = 2: a body waiting on a
    with its front d before the end is 12 + d from b's bodies' centre line, clear when that is at
    least the width plus the margin; the first such d on the 0.5 m grid from the stop line."""
    net, conflicts = tee
    margin_m, stop_line_m = 0.5, 1.0
    got = entry_setbacks(net, conflicts, [(7.5, 7.5)], width_m, margin_m, stop_line_m)[("j", "a")]
    need = max(width_m + margin_m - 12.0, stop_line_m)
    assert got == stop_line_m + SAMPLE_STEP_M * math.ceil((need - stop_line_m) / SAMPLE_STEP_M - 1e-9)


def test_a_junction_the_small_agvs_clear_at_the_stop_line(tee):
    net, conflicts = tee
    small = [(0.6, 5.6), (5.6, 0.6)]  # a driver (front axle) and a follower (rear axle) of a pair
    assert entry_setbacks(net, conflicts, small, 2.5, 0.5, 1.0) == {("j", "a"): 1.0, ("j", "b"): 1.0}


def test_terminal_a_setbacks_for_each_fleet():
    """The 15 m AGVs wait further back at 14 of terminal_a's 61 approaches (up to 5 m: the crane
    lanes' merges east of each crane, the blocks' exits); the small AGVs at none."""
    from fixture_paths import NETWORKS_DIR

    net = load_net(net_file_of(NETWORKS_DIR / "terminal_a"))
    conflicts = conflict_junctions(net)
    single = entry_setbacks(net, conflicts, [(7.5, 7.5)], 3.0, 0.5, 1.0)
    small = entry_setbacks(net, conflicts, [(0.6, 5.6), (5.6, 0.6)], 2.5, 0.5, 1.0)
    assert len(single) == len(small) == 61
    assert set(small.values()) == {1.0}
    back = {k: v for k, v in single.items() if v > 1.0}
    assert len(back) == 14 and max(back.values()) == 5.0
    assert single[("pe0", "qc0_lane0")] == 4.5


def _brute_distance(a0, a1, b0, b1, n=400):
    t = np.linspace(0.0, 1.0, n)
    pa = a0 + t[:, None] * (a1 - a0)
    pb = b0 + t[:, None] * (b1 - b0)
    return np.hypot(*(pa[:, None] - pb[None, :]).T).min()


coord = st.floats(-20, 20, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.lists(coord, min_size=8, max_size=8))
def test_segment_distance_against_dense_sampling(c):
    a0, a1, b0, b1 = (np.array(c[k:k + 2]) for k in range(0, 8, 2))
    got = float(segment_distance_m(a0, a1, b0, b1))
    brute = _brute_distance(a0, a1, b0, b1)
    span = max(np.hypot(*(a1 - a0)), np.hypot(*(b1 - b0)))
    assert got <= brute + 1e-9  # never more than a sample pair's distance
    assert brute - got <= 2.0 * span / 399 + 1e-9  # within the sampling's resolution


def test_crossing_segments_are_at_distance_zero():
    assert segment_distance_m(np.array([-1.0, 0.0]), np.array([1.0, 0.0]), np.array([0.0, -1.0]), np.array([0.0, 1.0])) == 0.0


def test_the_cosimulation_moves_a_junction_span_back_by_the_setback(tee):
    """A body 14 m wide (so that the tee needs a setback) holds j on its route a -> c from its
    2.5 m setback on, less the stop line; a small AGV from the junction's entry, as before."""
    from dataclasses import replace

    from fakes import FakeBridge
    from portsim.core.vehicle import SINGLE_AGV, SMALL_AGV
    from portsim.cosim.loop import CosimConfig, Cosimulation
    from portsim.network.routes import route_path

    net, conflicts = tee
    plain = route_path(net, ["a", "c"], conflicts=conflicts, extend_m=20.0)
    (j, s_in, s_out), = plain.junctions
    wide = replace(SINGLE_AGV, body=replace(SINGLE_AGV.body, width_m=14.0))
    for vehicle in (SMALL_AGV, wide):
        config = CosimConfig(net_file=net_file_of(TEE), points={}, vehicle=vehicle)
        sim = Cosimulation(config, net, FakeBridge(), agv_starts=[], couples=())
        g = vehicle.body
        setback = entry_setbacks(net, conflicts, [(g.front_overhang_m, g.wheelbase_m + g.rear_overhang_m)]
                                 + ([] if vehicle.carries_40ft else [(g.wheelbase_m + g.front_overhang_m, g.rear_overhang_m)]),
                                 g.width_m, 0.5, 1.0)[("j", "a")]
        (j2, s_in2, s_out2), = sim._route_path(["a", "c"])[0].junctions
        assert (j2, s_out2) == (j, s_out)
        assert s_in2 == pytest.approx(s_in - (setback - 1.0), abs=1e-9)
        assert setback == (2.5 if vehicle is wide else 1.0)


def test_a_trip_starting_inside_a_moved_back_span_asks_for_the_junction(tee):
    """Its front (docked, parked, placed) between the moved-back span's start and the junction:
    taken as already in it, the unit had no stop line and drove into the junction another unit
    held (inf below); now the span starts just ahead of it, and it stops where it is."""
    from dataclasses import replace

    from fakes import FakeBridge
    from portsim.core.vehicle import SINGLE_AGV
    from portsim.cosim.loop import CosimConfig, Cosimulation
    from portsim.cosim.traffic import JunctionReservations, YieldSettings

    net, _ = tee
    wide = replace(SINGLE_AGV, body=replace(SINGLE_AGV.body, width_m=14.0))  # a 2.5 m setback on a
    sim = Cosimulation(CosimConfig(net_file=net_file_of(TEE), points={}, vehicle=wide), net, FakeBridge(),
                       agv_starts=[], couples=())
    rp = sim._route_path(["a", "c"])[0]
    (j, s_in, s_out), = rp.junctions
    entry_m = s_in + 1.5  # the junction itself (setback 2.5 less the 1 m stop line)
    settings = YieldSettings()

    def stop_distance(route, s_front_m):
        res = JunctionReservations()
        res.holder[j] = 7  # another unit holds it
        return res.update(0, route.junctions, s_front_m, s_front_m - 15.0, settings)

    inside = s_in + 0.5
    assert stop_distance(rp, inside) == float("inf")  # what the shifted span alone gave
    started = sim._spans_ahead_of_start(rp, inside)
    assert started.junctions == ((j, inside + 1e-6, s_out),)
    assert stop_distance(started, inside) == pytest.approx(1e-6 - settings.stop_line_m)  # stop now
    for front_m in (s_in - 3.0, entry_m + 0.5):  # before the span, or in the junction itself: as it was
        assert sim._spans_ahead_of_start(rp, front_m) is rp
