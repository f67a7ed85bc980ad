"""Dispatch: the task a carrier is sent on, the travel-time estimate, and the policies that choose
carriers for a round's tasks (pure, no SUMO; `TerminalOps.dispatch` calls them; the rules are in
`portsim.terminal.ops`'s docstring, "Dispatch").

- `Leg`, `Task`: what a carrier (or a pair) is sent to do; `Request`: one task of a round to fill.
- `TravelTime`: the trapezoid estimate from a fleet's driving envelope.
- `NearestFirst`, `Assignment`, `FirstIdle` (`DispatchPolicy`), `make_policy` for `[dispatch] policy`.
- `StationDistances`, `distance_matrix`: a round's carrier-to-point distances as one matrix.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Callable, Mapping, Protocol, Sequence

if TYPE_CHECKING:  # numpy is imported where it is used (the CLI's start-up does not need it)
    import numpy as np

DistanceFn = Callable[[str, str], float]  # (carrier_id, point_id) -> route length [m]
PointDistanceFn = Callable[[str, str], float]  # (from point_id, to point_id) -> route length [m]
UnitFn = Callable[[tuple, str], tuple]  # (carrier ids, point_id) -> (carrier ids leader first, ETA at the point [s])


@dataclass(frozen=True)
class Leg:
    point_id: str
    action: str  # "pickup" | "dropoff"
    job_ids: tuple[str, ...]


@dataclass(frozen=True)
class Task:
    task_id: str
    carrier_ids: tuple[str, ...]  # leader first
    leader_id: str
    legs: tuple[Leg, ...]

    @property
    def follower_id(self) -> str | None:
        return self.carrier_ids[1] if len(self.carrier_ids) > 1 else None

    @cached_property  # a frozen task: its jobs are worked out once
    def job_ids(self) -> tuple[str, ...]:
        seen: list[str] = []
        for leg in self.legs:
            seen += [j for j in leg.job_ids if j not in seen]
        return tuple(seen)


@dataclass(frozen=True)
class Request:
    """One task the dispatcher is about to start: `n` carriers to the pick-up `point_id`, needed
    there in `lead_s` [s] (a discharge: its crane's estimated ready time; a load: the time that
    leaves for the block handover and the loaded run to the crane before the crane is ready)."""

    point_id: str
    n: int
    lead_s: float


@dataclass(frozen=True)
class TravelTime:
    """Seconds a carrier needs for a route of `d` metres from rest to rest: a trapezoidal speed
    profile at `speed_mps` (accelerating at `accel_mps2`, braking at `decel_mps2`; inf: at once),
    triangular when the route is too short to reach the speed. The dispatcher's ETA."""

    speed_mps: float
    accel_mps2: float = math.inf
    decel_mps2: float = math.inf

    def __post_init__(self):
        if not (self.speed_mps > 0 and self.accel_mps2 > 0 and self.decel_mps2 > 0):
            raise ValueError(f"speed, acceleration and deceleration must be > 0, got {self}")

    @cached_property  # a frozen profile: worked out once, not at each of the loop's ETAs per step
    def _ramps(self) -> tuple[float, float, float]:
        """(k [s^2/m]: time lost per m/s of speed gained and shed, [m] to reach the speed and stop
        again, [s] the ramps' time over a run at the speed all the way)."""
        v = self.speed_mps
        k = 1.0 / self.accel_mps2 + 1.0 / self.decel_mps2
        return k, 0.5 * v * v * k, 0.5 * v * k

    def __call__(self, d_m):
        v = self.speed_mps
        k, ramp_m, ramps_s = self._ramps
        if isinstance(d_m, (float, int)):  # one run: the same IEEE operations without numpy's overhead
            d = float(d_m)
            return d / v + ramps_s if d >= ramp_m else math.sqrt(2.0 * max(d, 0.0) * k)
        import numpy as np

        d = np.asarray(d_m, dtype=float)
        out = np.where(d >= ramp_m, d / v + ramps_s, np.sqrt(2.0 * np.maximum(d, 0.0) * k))
        return float(out) if out.ndim == 0 else out


class DispatchPolicy(Protocol):
    name: str
    uses_soon_free: bool  # also offered carriers that finish their task soon (`soon` below)

    def assign(self, requests: Sequence[Request], idle: Sequence[str], distance_fn: DistanceFn,
               soon: Mapping[str, float] | None = None, unit_fn: UnitFn | None = None) -> list[tuple[str, ...]]:
        """Distinct carriers for every request (sum of n <= len(idle)), in request order; within
        a request the first is the leader. Out of `idle`, and, for a policy that uses them, out
        of `soon` (carrier -> seconds until it is free; `distance_fn` then measures from where
        it will be free): a request given a soon-free carrier waits for it. `unit_fn` (the
        loop's ETA of a unit, a new pair's formation included): pairs are chosen by it
        (`_soonest_pair`)."""


class StationDistances:
    """A `DistanceFn` that also gives a whole matrix at once (`matrix(carriers, point_ids)` ->
    [m], one row per carrier): the loop's route table gathered, not one call per entry. Both
    must give the same figures (`distance_matrix`)."""

    def __init__(self, one: DistanceFn, matrix: Callable[[Sequence[str], Sequence[str]], "np.ndarray"]):
        self.one, self.matrix = one, matrix

    def __call__(self, carrier_id: str, point_id: str) -> float:
        return self.one(carrier_id, point_id)


def distance_matrix(distance_fn: DistanceFn, carriers: Sequence[str], points: Sequence[str]):
    """[m] `distance_fn(carrier, point)` for every carrier (rows) and point (columns): the
    function's own `matrix` when it has one (`StationDistances`), else entry by entry."""
    import numpy as np

    matrix = getattr(distance_fn, "matrix", None)
    if matrix is not None:
        return np.asarray(matrix(carriers, points), dtype=float).reshape(len(carriers), len(points))
    return np.array([[float(distance_fn(c, p)) for p in points] for c in carriers], dtype=float).reshape(
        len(carriers), len(points))


PAIR_CANDIDATES = 8  # a new pair is chosen among this many carriers (28 pairs)


def _soonest_pair(point_id: str, candidates: Sequence[str], unit_fn: UnitFn | None) -> tuple[str, ...]:
    """Of `candidates` (the policy's own choice first), the two that as a pair reach the pick-up
    soonest by `unit_fn` (formation included; ties: the earlier candidates). Two carriers each
    near the pick-up may be a loop apart (one in a bay behind the other's road): the pair
    formed of them arrives last."""
    if unit_fn is None or len(candidates) <= 2:
        return tuple(candidates[:2])
    best_key, best = None, None
    for i in range(len(candidates)):
        for j in range(i + 1, len(candidates)):
            key = (float(unit_fn((candidates[i], candidates[j]), point_id)[1]), i, j)
            if best_key is None or key < best_key:
                best_key, best = key, (candidates[i], candidates[j])
    return best


def _leader_first(point_id: str, chosen: Sequence[str], distance_fn: DistanceFn) -> tuple[str, ...]:
    """A pair's leader is the carrier nearer to the pick-up (ties: the order given)."""
    order = sorted(range(len(chosen)), key=lambda i: (float(distance_fn(chosen[i], point_id)), i))
    return tuple(chosen[i] for i in order)


class _Sequential:
    """Requests served one after the other, each by `choose` out of the carriers still free."""

    uses_soon_free = False

    def assign(self, requests, idle, distance_fn, soon=None, unit_fn=None):
        free, out = list(idle), []
        for r in requests:
            chosen = self.choose(r.point_id, r.n, free, distance_fn, unit_fn)
            free = [c for c in free if c not in chosen]
            out.append(chosen)
        return out


class NearestFirst(_Sequential):
    """Greedy in urgency order: each task takes the n free carriers with the shortest route to
    its pick-up point, nearest first (ties: the order of the idle list). For a pair, the nearer
    one leads; with `unit_fn`, the pair is the one of the `PAIR_CANDIDATES` nearest that reaches
    the pick-up soonest as a pair (`_soonest_pair`)."""

    name = "nearest"

    def choose(self, point_id, n, idle, distance_fn, unit_fn=None):
        d = distance_matrix(distance_fn, idle, [point_id])[:, 0]
        order = sorted(range(len(idle)), key=lambda i: (float(d[i]), i))
        if n == 2:
            return _soonest_pair(point_id, [idle[i] for i in order[:PAIR_CANDIDATES]], unit_fn)
        return tuple(idle[i] for i in order[:n])


class FirstIdle(_Sequential):
    """The first n carriers of the idle list as the loop gives it (e.g. longest idle first)."""

    name = "first_idle"

    def choose(self, point_id, n, idle, distance_fn, unit_fn=None):
        return tuple(idle[:n])


class Assignment:
    """All requests of one dispatch round at once (`scipy.optimize.linear_sum_assignment`).

    A request for n carriers is n columns; carrier i in column j costs

        eta_ij + max(0, eta_ij - lead_j),   eta_ij = free_i + travel(distance_fn(i, point_j))

    [s]: the carrier's arrival (`TravelTime` of its empty drive, after `free_i`, the seconds
    until it finishes its task: 0 for an idle carrier, `soon` for one about to finish) plus the
    wait it would cost the crane. While every carrier can be there in time this minimises the
    fleet's total empty driving (greedy nearest-first, job by job, does not); a carrier that
    would make a crane wait counts that wait on top. A request given a soon-free carrier waits
    for it (the dispatcher holds it this round). A pair's leader is its carrier nearer to the
    pick-up. With `unit_fn`, a new pair of idle carriers is then re-chosen out of its two and the
    carriers left over, by `_soonest_pair` (the two columns are priced apart above: two carriers
    a loop apart would arrive as a pair much later than either alone)."""

    name = "assignment"
    uses_soon_free = True

    def __init__(self, travel: TravelTime):
        self.travel = travel

    def cost_matrix(self, requests: Sequence[Request], carriers: Sequence[str], distance_fn: DistanceFn,
                    soon: Mapping[str, float] | None = None):
        """[s], one row per carrier, one column per carrier slot (request r repeated r.n times)."""
        points = list(dict.fromkeys(r.point_id for r in requests))
        return self._cost(requests, carriers, points, distance_matrix(distance_fn, carriers, points), soon)

    def _cost(self, requests, carriers, points, d_points, soon):
        """`cost_matrix` from the distances to the requests' points (`d_points`, [m], one column per point)."""
        import numpy as np

        cols = [r for r in requests for _ in range(r.n)]
        col_point = np.array([points.index(r.point_id) for r in cols], dtype=np.int64)
        d = d_points[:, col_point]
        free = np.array([float((soon or {}).get(c, 0.0)) for c in carriers])[:, None]
        eta = free + self.travel(d)
        lead = np.array([r.lead_s for r in cols], dtype=float)
        return eta + np.maximum(0.0, eta - lead)

    def assign(self, requests, idle, distance_fn, soon=None, unit_fn=None):
        from scipy.optimize import linear_sum_assignment

        carriers = list(idle) + [c for c in (soon or {}) if c not in idle]
        points = list(dict.fromkeys(r.point_id for r in requests))
        d_points = distance_matrix(distance_fn, carriers, points)  # [m] every figure the round needs
        row = {c: i for i, c in enumerate(carriers)}
        dist = lambda c, p: float(d_points[row[c], points.index(p)])  # noqa: E731
        cost = self._cost(requests, carriers, points, d_points, soon)
        rows, cols = linear_sum_assignment(cost)
        carrier_of_col = dict(zip(cols.tolist(), rows.tolist()))
        chosen_all = []
        k = 0
        for r in requests:
            chosen_all.append([carriers[carrier_of_col[k + i]] for i in range(r.n)])
            k += r.n
        left = [c for c in idle if not any(c in ch for ch in chosen_all)]
        out = []
        for r, chosen in zip(requests, chosen_all):
            if r.n == 2 and unit_fn is not None and all(c in idle for c in chosen) and left:
                by_d = sorted(left, key=lambda c: dist(c, r.point_id))
                pair = _soonest_pair(r.point_id, chosen + by_d[:PAIR_CANDIDATES - 2], unit_fn)
                left = [c for c in left if c not in pair] + [c for c in chosen if c not in pair]
                chosen = list(pair)
            out.append(_leader_first(r.point_id, chosen, dist))
        return out


POLICY_NAMES = ("nearest", "assignment")  # the scenario's [dispatch] policy


def make_policy(name: str, travel: TravelTime) -> DispatchPolicy:
    """The policy a scenario names; `travel`: the fleet's travel times (assignment's ETAs)."""
    if name == "nearest":
        return NearestFirst()
    if name == "assignment":
        return Assignment(travel)
    raise ValueError(f"dispatch policy must be one of {POLICY_NAMES}, got {name!r}")
