"""The dispatcher's tables against the way they replace: the router's distance table against
`Router.route` for every pair of stops, the round's distance matrix and the kept units against
computing every entry and every unit again in every round of a real run (terminal_a)."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fixture_paths import FIXTURE_NETWORKS_DIR
from portsim.network.net import load_handover_points, load_net, net_file_of
from portsim.network.routes import Router
from portsim.terminal.dispatch import Assignment, NearestFirst, Request, StationDistances, TravelTime, distance_matrix
from fixture_paths import NETWORKS_DIR


@pytest.mark.parametrize("name", ["terminal_a", "own_terminal", "loop"])
def test_distance_table_equals_route_for_every_pair_of_stops(name):
    folder = NETWORKS_DIR / "terminal_a" if name == "terminal_a" else FIXTURE_NETWORKS_DIR / name
    net = load_net(net_file_of(folder))
    points = load_handover_points(folder, net)
    router, ref = Router.for_points(net, points), Router.for_points(net, points)  # ref: never asked for a table
    # every handover point, and each shifted along its lane (resting front axles are not on the point)
    stops = [(p.edge_id, p.pos_m) for p in points] + [(p.edge_id, max(p.pos_m - 3.7, 0.0)) for p in points]
    for min_ahead_m in (1.0, 8.0):
        table = router.distance_table(stops, min_ahead_m=min_ahead_m)
        assert table.shape == (len(stops), len(stops))
        for i, (ea, pa) in enumerate(stops):
            for j, (eb, pb) in enumerate(stops):
                routed = ref.route(ea, pa, eb, pb, min_ahead_m=min_ahead_m)
                assert table[i, j] == (math.inf if routed is None else routed[1]), (name, stops[i], stops[j])
        assert router.distance_table(stops, min_ahead_m=min_ahead_m) is table  # once per set of stops
    assert np.isfinite(table).sum() > len(stops)  # the networks are connected enough to route


def _family(seed: int):
    """A generated round: 4-30 carriers (some soon-free), 1-6 requests of 1 or 2 carriers at 1-5
    points, distances 0-900 m with ties, leads -60-600 s."""
    rng = np.random.default_rng(seed)
    n_c, n_p = int(rng.integers(4, 31)), int(rng.integers(1, 6))
    carriers = [f"C{k:02d}" for k in range(n_c)]
    points = [f"P{k}" for k in range(n_p)]
    d = np.round(rng.uniform(0.0, 900.0, (n_c, n_p)), int(rng.integers(0, 2)))  # rounded: ties happen
    idle = [c for c in carriers if rng.random() < 0.8] or carriers[:1]
    soon = {c: float(rng.uniform(0.0, 300.0)) for c in carriers if c not in idle}
    requests, budget = [], len(idle)
    while len(requests) < int(rng.integers(1, 7)):
        n = int(rng.integers(1, 3))
        if n > budget:
            break
        budget -= n
        requests.append(Request(points[int(rng.integers(n_p))], n, float(rng.uniform(-60.0, 600.0))))
    one = lambda c, p: float(d[carriers.index(c), points.index(p)])  # noqa: E731
    table = StationDistances(one, lambda cs, ps: d[np.ix_([carriers.index(c) for c in cs], [points.index(p) for p in ps])])
    return requests or [Request(points[0], 1, 0.0)], idle, soon, one, table


@pytest.mark.parametrize("seed", range(200))
def test_round_matrix_and_assignment_equal_entry_by_entry(seed):
    """A policy given the matrix at once chooses what it chooses asking entry by entry (the
    cost matrix bit for bit, the same carriers and leaders)."""
    requests, idle, soon, one, table = _family(seed)
    carriers = list(idle) + list(soon)
    points = sorted({r.point_id for r in requests})
    assert np.array_equal(distance_matrix(table, carriers, points), np.array([[one(c, p) for p in points] for c in carriers]))
    policy = Assignment(TravelTime(6.0, 1.0, 0.5))
    travel = policy.travel(np.array([[one(c, r.point_id) for r in requests for _ in range(r.n)] for c in carriers]))
    eta = np.array([soon.get(c, 0.0) for c in carriers])[:, None] + travel
    lead = np.array([r.lead_s for r in requests for _ in range(r.n)])
    by_entry = eta + np.maximum(0.0, eta - lead)  # the docstring's cost, element by element
    assert np.array_equal(policy.cost_matrix(requests, carriers, table, soon), by_entry)
    assert policy.assign(requests, idle, table, soon) == policy.assign(requests, idle, one, soon)
    assert NearestFirst().assign(requests, idle, table) == NearestFirst().assign(requests, idle, one)


@pytest.fixture(scope="module")
def checked_run():
    """terminal_a's small-AGV fleet for 150 s, every dispatch round checked against the second
    method: each entry of the round's matrix by `_distance_m` (one route at a time), each kept
    unit by `_unit_now` (computed again)."""
    from portsim.terminal import run
    from portsim.terminal.dual_fleet import OpsDirector
    from portsim.terminal.scenario import load_terminal_scenario, resolve_scenario

    config, net, _ = load_terminal_scenario(resolve_scenario("terminal_a"))
    config = replace(config, duration_s=150.0).of_fleet("dual")
    seen = {"rounds": 0, "entries": 0, "units": 0, "kept": 0, "soon_rows": 0, "multi_spot": 0}
    bad = []
    matrix, unit = OpsDirector._distance_matrix, OpsDirector._unit

    def checked_matrix(self, sim, carriers, stations):
        out = matrix(self, sim, carriers, stations)
        seen["rounds"] += 1
        seen["soon_rows"] += sum(self.ops.carrier_task(c) is not None for c in carriers)
        seen["multi_spot"] += sum(len(self._spots(sim).least_used(st)) > 1 for st in stations)
        for i, c in enumerate(carriers):
            for j, st in enumerate(stations):
                seen["entries"] += 1
                if out[i, j] != self._distance_m(sim, c, st):
                    bad.append(("distance", c, st, out[i, j], self._distance_m(sim, c, st)))
        return out

    def checked_unit(self, sim, chosen, station):
        kept = (chosen, station) in self._units
        got = unit(self, sim, chosen, station)
        seen["units"] += 1
        seen["kept"] += kept
        if got != self._unit_now(sim, chosen, station):
            bad.append(("unit", chosen, station, got))
        return got

    from portsim.terminal.ops import TerminalOps

    mp = pytest.MonkeyPatch()
    # a round every step, as before rounds on events (tests/test_dispatch_events.py): the more
    # rounds, the more of the tables and kept units the check compares
    mp.setattr(TerminalOps, "round_needed", lambda self, t, idle_ids: True)
    mp.setattr(OpsDirector, "_distance_matrix", checked_matrix)
    mp.setattr(OpsDirector, "_unit", checked_unit)
    try:
        import tempfile
        from pathlib import Path

        with tempfile.TemporaryDirectory() as tmp:
            r = run.run_fleet(config, net, Path(tmp) / "sumo")
    finally:
        mp.undo()
    return seen, bad, r


def test_every_round_equals_asking_entry_by_entry_and_unit_by_unit(checked_run):
    seen, bad, r = checked_run
    assert bad == []
    # the check saw what it is about: many rounds, soon-free rows, stations with several free
    # spots, and units kept from round to round
    assert seen["rounds"] > 500 and seen["entries"] > 50_000
    assert seen["soon_rows"] > 0 and seen["multi_spot"] > 0
    assert 0 < seen["kept"] < seen["units"]
    assert len(r.ops.tasks) >= 10
