"""Reference paths, speed profiles, routes on a fixture network, and the yielding rules."""
from __future__ import annotations

import numpy as np
import pytest

from fixture_paths import FIXTURE_NETWORKS_DIR
from portsim.network.net import load_net
from portsim.core.paths import Path, path_from_polyline, speed_profile
from portsim.network.routes import Router, conflict_junctions, route_path
from portsim.cosim.traffic import JunctionReservations, YieldSettings, body_samples, gap_ahead, speed_cap_from_gap


def arc_polyline(radius_m=20.0, n=200):
    th = np.linspace(0, np.pi / 2, n)
    arc = np.c_[radius_m * np.sin(th), radius_m - radius_m * np.cos(th)]
    return np.vstack([[[-50.0, 0.0]], arc, [[radius_m, radius_m + 50.0]]])


def test_arc_length_heading_and_curvature():
    p = path_from_polyline(arc_polyline())
    # arc length: 50 + 10 pi + 50; the 200-point chord polygon is shorter by ~R th^3/24 per chord
    assert p.length_m == pytest.approx(100 + 10 * np.pi, abs=1e-3)
    mid = np.searchsorted(p.s_m, 50 + 5 * np.pi)
    assert p.curvature_per_m[mid] == pytest.approx(1 / 20.0, rel=0.01)  # smoothing window well inside the arc
    assert p.heading_rad[-1] == pytest.approx(np.pi / 2, abs=1e-9)
    assert abs(p.curvature_per_m[10]) < 1e-9  # straight run before the arc


def test_project_returns_arc_length_and_signed_offset():
    p = path_from_polyline([[0, 0], [100, 0]])
    s, lat = p.project(np.array([30.0, 70.0]), np.array([2.0, -1.5]))
    np.testing.assert_allclose(s, [30.0, 70.0], atol=1e-9)
    np.testing.assert_allclose(lat, [2.0, -1.5], atol=1e-9)  # + = left of the direction of travel


def test_speed_profile_closed_forms_on_a_straight():
    p = path_from_polyline([[0, 0], [200, 0]], spacing_m=0.25)
    v = speed_profile(p, s_stop_m=150.0, speed_max_mps=6.0, accel_mps2=1.0, decel_mps2=0.5, lateral_accel_mps2=1.0)
    s = p.s_m
    # accelerating from rest: v = sqrt(2 a s) until cruise; braking: v = sqrt(2 b (s_stop - s)); 0 after
    acc = s < 18.0 - 1e-9
    np.testing.assert_allclose(v[acc], np.sqrt(2 * 1.0 * s[acc]), rtol=1e-12)
    brake = (s > 150 - 36.0 + 1e-9) & (s <= 150.0)
    np.testing.assert_allclose(v[brake], np.sqrt(2 * 0.5 * (150.0 - s[brake])), rtol=1e-12, atol=1e-12)
    assert np.all(v[(s >= 18.0) & (s <= 114.0)] == 6.0) and np.all(v[s >= 150.0] == 0.0)


def test_speed_profile_respects_lateral_acceleration_in_the_arc():
    p = path_from_polyline(arc_polyline())
    v = speed_profile(p, 140.0, 10.0, 1.0, 0.5, lateral_accel_mps2=1.0)
    inside = (p.s_m > 55) & (p.s_m < 60)
    assert np.all(v[inside] ** 2 * np.abs(p.curvature_per_m[inside]) <= 1.0 + 1e-9)
    assert v[inside].max() == pytest.approx(np.sqrt(20.0), rel=0.02)


@pytest.mark.parametrize("backend", ["numpy", "kernel"])
def test_speed_profile_bounds_the_yaw_acceleration_of_a_clothoid(backend):
    """On a clothoid (curvature rising linearly, dkappa/ds = c) a vehicle at v needs the yaw
    acceleration v^2 c: the profile holds v <= sqrt(a_yaw / c) there and reaches it where nothing else
    binds; without the bound (inf) it is the lateral bound alone."""
    s = np.arange(0.0, 200.0, 0.25)
    c = 1.0 / (12.0 * 20.0)  # [1/m^2] from straight to R = 12 m over 20 m
    kappa = np.clip((s - 60.0) * c, 0.0, 1.0 / 12.0)
    heading = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * np.diff(s))])
    x = np.concatenate([[0.0], np.cumsum(np.cos(heading[:-1]) * np.diff(s))])
    y = np.concatenate([[0.0], np.cumsum(np.sin(heading[:-1]) * np.diff(s))])
    p = Path(s, x, y, heading, kappa)
    a_yaw = 0.125
    v = speed_profile(p, 190.0, 6.0, 1.0, 0.5, lateral_accel_mps2=10.0, backend=backend, yaw_accel_radps2=a_yaw)
    ramp = (s > 61.0) & (s < 79.0)
    bound = np.sqrt(a_yaw / c)  # 5.48 m/s
    assert np.all(v[ramp] <= bound * (1 + 1e-9))
    assert v[ramp].max() == pytest.approx(bound, rel=1e-6)
    free = speed_profile(p, 190.0, 6.0, 1.0, 0.5, lateral_accel_mps2=10.0, backend=backend)
    assert free[ramp].min() == pytest.approx(6.0)


def test_speed_profile_holds_the_bound_over_the_trailing_pair():
    """A pair drives at one speed: where its leader has left a curve, its follower (trailing_m behind)
    is still in it, so the curve's bound holds until the follower is out too; for s < trailing_m the
    path's first bound stands for the road behind."""
    s = np.arange(0.0, 120.0, 0.25)
    kappa = np.where((s >= 40.0) & (s < 50.0), 1.0 / 16.0, 0.0)  # 10 m of R = 16 m
    heading = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * np.diff(s))])
    x = np.concatenate([[0.0], np.cumsum(np.cos(heading[:-1]) * np.diff(s))])
    y = np.concatenate([[0.0], np.cumsum(np.sin(heading[:-1]) * np.diff(s))])
    p = Path(s, x, y, heading, kappa)
    lone = speed_profile(p, 115.0, 6.0, 10.0, 10.0, lateral_accel_mps2=1.0, speed_start_mps=6.0)
    pair = speed_profile(p, 115.0, 6.0, 10.0, 10.0, lateral_accel_mps2=1.0, speed_start_mps=6.0, trailing_m=12.2)
    curve = 4.0  # [m/s] sqrt(a_lat R)
    assert lone[(s > 40.5) & (s < 49.5)].max() == pytest.approx(curve) and lone[(s > 53) & (s < 100)].min() > curve
    held = (s >= 40.0) & (s < 50.0 + 12.2 - 0.25)
    assert np.all(pair[held] <= curve + 1e-12) and pair[(s > 41.0) & (s < 61.0)].min() == pytest.approx(curve)
    assert pair[s > 50.0 + 12.2 + 3.0].max() > curve


def test_route_path_follows_the_junction_and_marks_conflicts():
    net = load_net(FIXTURE_NETWORKS_DIR / "merge" / "merge.net.xml")
    assert conflict_junctions(net) == {"join"}
    edges, _length_m = Router(net).route("north_in", 0.0, "out", 0.0)
    rp = route_path(net, edges)
    assert rp.edges == ("north_in", "out")
    assert len(rp.junctions) == 1 and rp.junctions[0][0] == "join"
    j, s_in, s_out = rp.junctions[0]
    assert s_in == pytest.approx(net.getEdge("north_in").getLength(), abs=0.5)  # netconvert's lengths vs polyline
    assert rp.edge_start_s_m[1] == pytest.approx(s_out, abs=1e-9)
    assert rp.path.length_m == pytest.approx(s_out + net.getEdge("out").getLength(), abs=0.5)


def straight_bank(n_units, length_m=200.0):
    p = path_from_polyline([[0, 0], [length_m, 0]])

    def lookup(s):
        s = np.asarray(s, dtype=float)
        return np.interp(s, p.s_m, p.x_m), np.interp(s, p.s_m, p.y_m)
    return lookup


def test_gap_ahead_sees_a_vehicle_on_the_path_not_one_beside_it():
    cfg = YieldSettings(sample_step_m=0.5)
    lookup = straight_bank(1)
    # an obstacle body from x = 40 (front) to 33.8 (rear) on the path; another one 5 m to the side
    xs, ys, owner = body_samples(np.array([40.0, 60.0]), np.array([0.0, 5.0]), np.array([0.0, 0.0]), 6.2)
    gap = gap_ahead(lookup, np.array([20.0]), np.array([1.25]), xs, ys, np.full(xs.size, 1.25), np.full(xs.size, -1), cfg)
    # the rear bumper is 13.8 m ahead; the look-ahead resolves to half a sample
    assert gap[0] == pytest.approx(13.8, abs=cfg.sample_step_m)
    cap = speed_cap_from_gap(gap, cfg)
    assert cap[0] == pytest.approx(np.sqrt(2 * cfg.brake_mps2 * (gap[0] - cfg.standstill_gap_m)))
    far = gap_ahead(lookup, np.array([20.0]), np.array([1.25]), xs[owner == 1], ys[owner == 1], np.full((owner == 1).sum(), 1.25),
                    np.full((owner == 1).sum(), -1), cfg)
    assert np.isinf(far[0])  # 5 m to the side: outside the 3 m corridor


@pytest.mark.parametrize("backend", ["numpy", "kernel"])
def test_traffic_caps_closed_form_and_the_kernel_bit_for_bit(backend):
    """`traffic_caps` on generated gaps and stop lines (clear, within the standstill gap, far):
    the caps are sqrt(2 b (d - standstill)) of each distance, the stop line binds where its cap is
    strictly the lower, the extra cap applies last; the kernel gives the numpy reference's bytes."""
    from portsim.cosim.traffic import traffic_caps

    cfg = YieldSettings(standstill_gap_m=3.0, brake_mps2=1.3)
    rng = np.random.default_rng(5)
    n = 400
    gap = np.where(rng.random(n) < 0.3, np.inf, rng.uniform(-1.0, 60.0, n))
    stops = np.where(rng.random(n) < 0.6, np.inf, rng.uniform(-2.0, 40.0, n))
    gap[:5], stops[:5] = 17.0, 14.0  # ties (the stop line at the gap less the standstill gap): the gap's cap holds
    extra = np.where(rng.random(n) < 0.7, np.inf, rng.uniform(0.0, 3.0, n))
    held, hold_cap, cap = traffic_caps(gap, stops, extra, cfg, backend)
    closed = lambda d: np.sqrt(2 * cfg.brake_mps2 * np.clip(d, 0.0, None))  # noqa: E731
    gap_cap, stop_cap = closed(gap - cfg.standstill_gap_m), closed(stops)  # a stop line is where the front stops
    # (stops + 3) - 3 rounds: a few ulps of 3 m, 1e-8 m/s in the cap where the line is 1e-7 m off
    np.testing.assert_allclose(hold_cap, np.minimum(gap_cap, stop_cap), rtol=1e-12, atol=1e-7)
    with np.errstate(invalid="ignore"):  # both inf: not near, and not held (checked below)
        near = np.abs(stop_cap - gap_cap) < 1e-6
    np.testing.assert_array_equal(held[~near], (stop_cap < gap_cap)[~near])
    assert not held[:5].any() and 0 < held.sum() < n
    np.testing.assert_array_equal(cap, np.minimum(hold_cap, extra))
    ref = traffic_caps(gap, stops, extra, cfg, "numpy")
    for got, want in zip((held, hold_cap, cap), ref):
        assert got.tobytes() == want.tobytes()


def test_own_body_is_not_an_obstacle():
    cfg = YieldSettings()
    xs, ys, _ = body_samples(np.array([30.0]), np.array([0.0]), np.array([0.0]), 6.2)
    gap = gap_ahead(straight_bank(1), np.array([25.0]), np.array([1.25]), xs, ys, np.full(xs.size, 1.25), np.zeros(xs.size, dtype=int), cfg)
    assert np.isinf(gap[0])


def test_junction_reservations_grant_deny_release():
    cfg = YieldSettings(request_distance_m=30.0, stop_line_m=1.0)
    r = JunctionReservations()
    spans_a = [("J", 100.0, 120.0)]
    spans_b = [("J", 50.0, 70.0)]
    assert np.isinf(r.update(0, spans_a, s_front_m=80.0, s_rear_m=66.6, settings=cfg))  # 20 m before: granted
    assert r.holder == {"J": 0}
    stop = r.update(1, spans_b, s_front_m=30.0, s_rear_m=16.6, settings=cfg)
    assert stop == pytest.approx(50.0 - 1.0 - 30.0)  # wait at the stop line
    # A's rear leaves the junction: released, B gets it
    assert np.isinf(r.update(0, spans_a, s_front_m=135.0, s_rear_m=121.6, settings=cfg))
    assert "J" not in r.holder
    assert np.isinf(r.update(1, spans_b, s_front_m=30.0, s_rear_m=16.6, settings=cfg)) and r.holder == {"J": 1}


def test_chained_junctions_are_taken_all_or_nothing():
    cfg = YieldSettings(request_distance_m=30.0)
    r = JunctionReservations(holder={"J2": 7})
    stop = r.update(0, [("J1", 100.0, 110.0), ("J2", 116.0, 126.0)], s_front_m=90.0, s_rear_m=76.6, settings=cfg)
    assert "J1" not in r.holder  # not taken while J2, which it must enter next, is held
    assert stop == pytest.approx(100.0 - cfg.stop_line_m - 90.0)  # waits before J1, not inside it


def test_rival_branches_of_merges_and_diverges():
    """The merge fixture's two branches into `out` are each other's rivals; on terminal_a the
    yard road's branches at block 2's entry (straight on, loop a, loop b) are rivals three ways,
    the east lane's merge with the bypass two ways."""
    from portsim.network.routes import junction_branches, rival_branches

    net = load_net(FIXTURE_NETWORKS_DIR / "merge" / "merge.net.xml")
    branches = junction_branches(net)
    assert sorted((b.source_lane, b.target_lane) for b in branches) == [("north_in_0", "out_0"), ("south_in_0", "out_0")]
    assert rival_branches(branches) == [[1], [0]]

    net = load_net(FIXTURE_NETWORKS_DIR.parents[2] / "networks" / "terminal_a" / "terminal_a.net.xml")
    branches = junction_branches(net)
    rivals = rival_branches(branches)
    by_pair = {(b.source_lane, b.target_lane): k for k, b in enumerate(branches)}
    entry = [k for k, b in enumerate(branches) if b.source_lane == "yard_5_0"]  # into :yin2
    assert sorted(branches[k].target_lane for k in entry) == ["block2_a_0", "block2_b_0", "yard_6_0"]
    for k in entry:
        assert set(rivals[k]) == set(entry) - {k}
    merge = [by_pair[("east_0_0", "east_1_0")], by_pair[("bypass_3_0", "east_1_0")]]
    assert rivals[merge[0]] == [merge[1]] and rivals[merge[1]] == [merge[0]]
    assert all(set(b.internal_lanes) and all(ln.startswith(":") for ln in b.internal_lanes) for b in branches)


@pytest.mark.parametrize("compiled", [False, True], ids=["python", "kernel"])
def test_a_unit_inside_a_junction_held_by_another_drives_on(compiled):
    """Unit 0 stands inside J (front at 91 m of 60-94 m) that unit 1, behind it, holds (it took J
    while unit 0 stood there in a fault whose reassignment released it: terminal_a_faults, the
    west lane): unit 0 is not stopped (it would wait for the one waiting behind it). Ahead of it, a
    held J2 still stops it before J2, and the free J it stands in becomes its own."""
    from portsim.cosim.traffic import CompiledJunctionReservations

    cfg = YieldSettings(request_distance_m=30.0, stop_line_m=1.0)
    r = CompiledJunctionReservations(3, ["J", "J2"]) if compiled else JunctionReservations()
    spans1 = [("J", 60.0, 94.0)]
    spans0 = [("J", 60.0, 94.0), ("J2", 110.0, 120.0)]
    fronts, rears = np.array([91.0, 70.0, 0.0]), np.array([84.8, 63.8, 0.0])
    gaps = np.full(3, np.inf)
    stops = r.update_all([1], [spans1], fronts, rears, gaps, cfg)  # unit 1 takes J
    assert np.isinf(stops[1]) and r.holder == {"J": 1}
    stops = r.update_all([0], [spans0[:1]], fronts, rears, gaps, cfg)
    assert np.isinf(stops[0]) and r.holder == {"J": 1}  # drives on; J stays unit 1's
    r2 = CompiledJunctionReservations(3, ["J", "J2"]) if compiled else JunctionReservations()
    r2.update_all([2], [[("J2", 0.0, 200.0)]], np.array([0.0, 0.0, 5.0]), np.zeros(3), gaps, cfg)  # unit 2 holds J2
    stops = r2.update_all([0], [spans0], fronts, rears, gaps, cfg)
    assert stops[0] == pytest.approx(110.0 - 1.0 - 91.0)  # before J2, not "before" the J it is in
    assert r2.holder == {"J": 0, "J2": 2}


def _merge_step(r, units, fronts, cfg):
    """One `update_all` of three units on one junction J (each route's own J at 100-120 m):
    6.2 m bodies, no gap ahead."""
    spans = {u: (("J", 100.0, 120.0),) for u in range(3)}
    fronts = np.asarray(fronts, dtype=float)
    return r.update_all(units, [spans[u] for u in units], fronts, fronts - 6.2, np.full(3, np.inf), cfg)


@pytest.mark.parametrize("compiled", [False, True], ids=["python", "kernel"])
def test_a_junction_released_goes_to_the_unit_waiting_before_the_holder(compiled):
    """Unit 0 waits at J's stop line, unit 1 (after it in the trips' order) holds J, unit 2
    (after both) comes within its request distance. At the step unit 1's rear leaves J, unit 0
    gets it: releases are made before anyone asks (with release and grant in one pass in the
    trips' order, unit 0 asked while J was still held and unit 2 took it: terminal_a_doubled's
    east-lane merge)."""
    from portsim.cosim.traffic import CompiledJunctionReservations

    cfg = YieldSettings(request_distance_m=30.0, stop_line_m=1.0)
    r = CompiledJunctionReservations(3, ["J"]) if compiled else JunctionReservations()
    stops = _merge_step(r, [1], [110.0, 110.0, 0.0], cfg)  # unit 1 in J takes it
    assert np.isinf(stops[1]) and r.holder == {"J": 1}
    stops = _merge_step(r, [0, 1, 2], [99.0, 125.0, 75.0], cfg)  # 0 at its stop line, 2 25 m out
    assert stops[0] == pytest.approx(0.0) and stops[2] == pytest.approx(24.0) and r.holder == {"J": 1}
    stops = _merge_step(r, [0, 1, 2], [99.0, 127.0, 77.0], cfg)  # 1's rear at 120.8: out of J
    assert np.isinf(stops[0]) and stops[2] == pytest.approx(100.0 - 1.0 - 77.0) and r.holder == {"J": 0}


@pytest.mark.parametrize("compiled", [False, True], ids=["python", "kernel"])
def test_a_free_junction_goes_to_the_unit_refused_first(compiled):
    """Unit 2 is refused J (held by unit 1) two steps before unit 0; when J comes free, unit 2
    gets it though unit 0 comes first in the trips' order; unit 0 asks again and is refused,
    and unit 2, once through, is no longer in the queue (`RequestQueue`)."""
    from portsim.cosim.traffic import CompiledJunctionReservations

    cfg = YieldSettings(request_distance_m=30.0, stop_line_m=1.0)
    r = CompiledJunctionReservations(3, ["J"]) if compiled else JunctionReservations()
    _merge_step(r, [1], [110.0, 110.0, 0.0], cfg)
    stops = _merge_step(r, [0, 1, 2], [60.0, 112.0, 99.0], cfg)  # 0 beyond reach, 2 refused
    assert np.isinf(stops[0]) and stops[2] == pytest.approx(0.0)
    stops = _merge_step(r, [0, 1, 2], [80.0, 114.0, 99.0], cfg)  # 0 refused now too
    assert stops[0] == pytest.approx(19.0) and stops[2] == pytest.approx(0.0)
    assert r.queue.refused_since == {2: 1, 0: 2}
    stops = _merge_step(r, [0, 1, 2], [99.0, 127.0, 99.0], cfg)  # 1 out: J free
    assert r.holder == {"J": 2} and np.isinf(stops[2]) and stops[0] == pytest.approx(0.0)
    assert r.queue.refused_since == {0: 2}
