"""How controller-driven units yield: a gap along their own path, and reserved junctions.

1. **Gap ahead.** Every other vehicle's body is sampled along its centre line; a sample inside
   the unit's corridor (half its width + half the other's + a margin) ahead of its front on its
   own path is an obstacle. The unit's speed is capped at sqrt(2 b (gap - standstill gap)), so it
   can always stop behind the obstacle at deceleration b.
2. **Reserved junctions.** Where lanes merge or cross (`routes.conflict_junctions`) a unit must
   hold the junction before its front enters it. It asks for every conflict junction it will
   enter within `request_distance_m`, all at once (chained junctions a pair spans are taken
   together), gets them only if none is held by another unit, and releases each once its rear has
   left it. Until granted, the junction entry acts as a stop line. Each step every unit first
   releases what it has left, then the units ask, those refused before first, in the order of
   their first refusal (`RequestQueue`): first refused, first served.
3. **Swept path.** A body is not its path: on a curve the body's ends swing out of it. The
   unit's bodies are predicted along its window as the vehicle layer moves them: each control
   point (a driver's front axle, a follower's rear axle `spacing_m` behind on the path) on the
   path, driven as a unicycle, so the body lies along the path's tangent there. The first
   step at which the centre line of a predicted body comes within the corridor of the centre line
   of a body whose unit has no trip (docked, in service, waiting) is a stop, as an obstacle ahead
   is; a body within it already stops the unit only where a predicted body comes closer to it than
   now (the unit may drive away from it). Only units without a trip: they wait for nothing the
   unit does, so two units can never wait on each other's swing (with every body in the rule the
   default hour gridlocked the 15 m fleet: two AGVs at a merge each in the other's swept path,
   one of them holding the junction the other waited for).
4. **Where to wait.** So a unit waiting for a junction is never in the way of the bodies turning
   through it (which the rule above leaves out), each junction's span on a route starts where
   the fleet's body waits clear of them (`network.clearance.entry_setbacks`, applied by
   `Cosimulation._spans_from_setbacks`), less `stop_line_m`: the stop line moves back with it.

Pure numpy and Python, each with a compiled twin in `portsim.core.kernel`; positions come in as arrays.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from portsim.core import geometry


@dataclass(frozen=True)
class YieldSettings:
    lookahead_m: float = 45.0  # [m] how far ahead on its path a unit looks
    sample_step_m: float = 1.0  # [m] resolution of the look-ahead
    standstill_gap_m: float = 3.0  # [m] kept to an obstacle when stopped
    brake_mps2: float = 1.0  # [m/s^2] deceleration the cap is built on
    corridor_margin_m: float = 0.5  # [m] lateral margin added to the half widths
    request_distance_m: float = 30.0  # [m] ask for a junction this far before its entry
    stop_line_m: float = 1.0  # [m] wait this far before an unreserved junction's entry


def body_sample_segments(length_max_m: float, spacing_m: float = 1.5) -> int:
    """Segments per body in `body_samples`: the longest body cut into pieces at most `spacing_m` long."""
    return max(int(np.ceil(length_max_m / spacing_m)), 1)


def body_samples(x_front_m, y_front_m, heading_rad, length_m, spacing_m: float = 1.5, backend: str = "numpy"):
    """Points along each body's centre line from front bumper to rear bumper, at most
    `spacing_m` apart: flat arrays (x, y, owner index). `backend` "kernel": the compiled twin
    (`portsim.core.kernel.body_samples`), same numbers."""
    x = np.asarray(x_front_m, dtype=float)
    if x.size == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0, dtype=int)
    length = np.broadcast_to(np.asarray(length_m, dtype=float), x.shape)
    n = body_sample_segments(float(length.max()), spacing_m)
    if backend == "kernel":
        from portsim.core import kernel

        c = np.ascontiguousarray
        return kernel.body_samples(c(x), c(y_front_m, dtype=float), c(heading_rad, dtype=float), c(length), n)
    d = length[:, None] * (np.arange(n + 1) / n)[None, :]  # (V, n+1) distances behind the front
    h = np.asarray(heading_rad, dtype=float)[:, None]
    xs = x[:, None] - d * np.cos(h)
    ys = np.asarray(y_front_m, dtype=float)[:, None] - d * np.sin(h)
    owner = np.repeat(np.arange(x.size), n + 1)
    return xs.ravel(), ys.ravel(), owner


def body_overlaps(x_front_m, y_front_m, heading_rad, length_m, width_m, pairs_exempt=(), backend: str = "numpy"):
    """`portsim.core.geometry.body_overlaps` (every overlapping pair (i, j, clearance_m), i < j);
    `backend` "kernel": its compiled twin (`portsim.core.kernel.body_overlaps`, bounding circles
    swept along x), same pairs and clearances."""
    if backend != "kernel":
        return geometry.body_overlaps(x_front_m, y_front_m, heading_rad, length_m, width_m, pairs_exempt)
    from portsim.core import kernel

    x = np.ascontiguousarray(x_front_m, dtype=float)
    if x.size < 2:
        return []
    c = lambda a: _f64_like(a, x.shape)  # noqa: E731
    i, j, sep = kernel.body_overlaps(x, c(y_front_m), c(heading_rad), c(length_m), c(width_m))
    if not i.size:  # the usual step: no overlap
        return []
    exempt = {(min(int(a), int(b)), max(int(a), int(b))) for a, b in pairs_exempt}
    return [(a, b, d) for a, b, d in zip(i.tolist(), j.tolist(), sep.tolist()) if (a, b) not in exempt]


def _f64_like(a, shape) -> np.ndarray:
    """`a` as a contiguous float64 array of `shape` (a scalar broadcast); no copy when it is one."""
    if isinstance(a, np.ndarray) and a.dtype == np.float64 and a.shape == shape and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=float), shape))


def gap_ahead(bank_lookup, s_front_m, half_width_m, obstacle_x, obstacle_y, obstacle_half_width_m,
              obstacle_owner_unit, settings: YieldSettings, active=None, row_owner=None):
    """Free distance [m] ahead of each unit's front along its path (inf when clear).

    bank_lookup(s) -> (x, y, ...) for all units at once, s of shape (N, W); s_front_m (N,); obstacles (K,) with the
    unit index that owns each (-1 for vehicles of no unit); a unit ignores samples of its own owner
    (`row_owner[i]`, default i: a pair's two bodies share one owner).
    """
    n = len(s_front_m)
    steps = np.arange(1, int(settings.lookahead_m / settings.sample_step_m) + 1) * settings.sample_step_m
    if obstacle_x.size == 0:
        return np.full(n, np.inf)
    ahead = np.asarray(s_front_m)[:, None] + steps[None, :]  # (N, W)
    wx, wy = bank_lookup(ahead)[:2]  # (N, W) each
    me = np.arange(n) if row_owner is None else np.asarray(row_owner)
    # only (unit, sample) pairs within reach of the look-ahead window: all units against all
    # samples at once would grow with the square of the fleet
    reach = settings.lookahead_m + 2.0 * settings.sample_step_m
    near = (wx[:, :1] - obstacle_x[None, :]) ** 2 + (wy[:, :1] - obstacle_y[None, :]) ** 2 < reach ** 2
    near &= obstacle_owner_unit[None, :] != me[:, None]
    if active is not None:
        near &= np.asarray(active)[:, None]
    rows, cols = np.nonzero(near)
    gap = np.full(n, np.inf)
    if rows.size == 0:
        return gap
    # each obstacle sample sits where the path passes closest to it; it blocks when that is
    # within the corridor (the half widths plus a margin)
    d2 = (wx[rows] - obstacle_x[cols, None]) ** 2 + (wy[rows] - obstacle_y[cols, None]) ** 2  # (P, W)
    j_near = np.argmin(d2, axis=1)
    d2_near = d2[np.arange(rows.size), j_near]
    corridor = np.asarray(half_width_m)[rows] + obstacle_half_width_m[cols] + settings.corridor_margin_m
    hit = d2_near < corridor ** 2
    np.minimum.at(gap, rows[hit], steps[j_near[hit]] - 0.5 * settings.sample_step_m)  # half a sample: resolution
    return gap


def body_segments(x_m, y_m, heading_rad, behind_m, ahead_m):
    """Body centre lines (rear bumper a -> front bumper b) of bodies whose control point is at
    (x_m, y_m) with the body along `heading_rad`, reaching `behind_m` behind it and `ahead_m` ahead
    (broadcast): (ax, ay, bx, by)."""
    ux, uy = np.cos(heading_rad), np.sin(heading_rad)
    return x_m - behind_m * ux, y_m - behind_m * uy, x_m + ahead_m * ux, y_m + ahead_m * uy


def _segment_d2(px, py, ax, ay, bx, by):
    """Squared distance of points (px, py) to segments a-b (broadcast)."""
    ex, ey = bx - ax, by - ay
    t = np.minimum(np.maximum(((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey), 0.0), 1.0)
    qx, qy = ax + t * ex - px, ay + t * ey - py
    return qx * qx + qy * qy


def segment_pair_d2(ax, ay, bx, by, cx, cy, dx, dy):
    """Squared distance between segments a-b and c-d (broadcast): 0 where they cross, else the
    nearest of the four end points to the other segment."""
    d2 = np.minimum(np.minimum(_segment_d2(cx, cy, ax, ay, bx, by), _segment_d2(dx, dy, ax, ay, bx, by)),
                    np.minimum(_segment_d2(ax, ay, cx, cy, dx, dy), _segment_d2(bx, by, cx, cy, dx, dy)))
    o1 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    o2 = (bx - ax) * (dy - ay) - (by - ay) * (dx - ax)
    o3 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
    o4 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
    return np.where((o1 * o2 < 0.0) & (o3 * o4 < 0.0), 0.0, d2)


SWEPT_CLOSER_M = 0.01  # [m] a body already within the corridor blocks only if a predicted body comes this much closer


def swept_gap(segments, has_segments, half_width_m, body_ax, body_ay, body_bx, body_by, body_half_width_m, body_owner,
              row_owner, active, settings: YieldSettings, reach_m: float):
    """Free distance [m] each unit's front axle may advance along its window before a predicted body
    of it (`segments`: a list of (ax, ay, bx, by), each (U, K+1), one per body of the unit, column k
    after k sample steps; `has_segments` (U,) per entry, False where the unit has no such body)
    comes within the corridor (half widths + margin) of another owner's body (centre line
    `body_a` -> `body_b`, (B,) each), or, for a body within it already (column 0: where the unit is
    now), closer than now by `SWEPT_CLOSER_M`; inf when none. Distances are between centre lines, so
    a body's outline (within its half width of its centre line) is kept the margin clear of every
    predicted outline up to the stop. Only bodies whose centre is within `reach_m`
    (`swept_reach_m`) of the unit's first body's front bumper now are looked at."""
    n = len(active)
    gap = np.full(n, np.inf)
    if body_ax.size == 0 or not segments:
        return gap
    bx0, by0 = segments[0][2][:, :1], segments[0][3][:, :1]
    mx, my = 0.5 * (body_ax + body_bx), 0.5 * (body_ay + body_by)
    near = (bx0 - mx[None, :]) ** 2 + (by0 - my[None, :]) ** 2 < reach_m ** 2
    near &= body_owner[None, :] != np.asarray(row_owner)[:, None]
    near &= np.asarray(active)[:, None]
    rows, cols = np.nonzero(near)
    if rows.size == 0:
        return gap
    d2 = np.full((rows.size, segments[0][0].shape[1]), np.inf)
    c = lambda a: a[cols, None]  # noqa: E731
    for (ax, ay, bx, by), has in zip(segments, has_segments):
        dk = segment_pair_d2(ax[rows], ay[rows], bx[rows], by[rows], c(body_ax), c(body_ay), c(body_bx), c(body_by))
        d2 = np.minimum(d2, np.where(np.asarray(has)[rows, None], dk, np.inf))
    corridor = np.asarray(half_width_m)[rows] + body_half_width_m[cols] + settings.corridor_margin_m
    # within the corridor now: only coming closer than now is a stop (driving away from it is not)
    threshold = np.minimum(corridor, np.sqrt(d2[:, 0]) - SWEPT_CLOSER_M)
    inside = d2[:, 1:] < np.where(threshold > 0.0, threshold * threshold, -1.0)[:, None]
    hit = inside.any(axis=1)
    k_hit = np.argmax(inside, axis=1) + 1
    np.minimum.at(gap, rows[hit], k_hit[hit] * settings.sample_step_m - 0.5 * settings.sample_step_m)
    return gap


def swept_reach_m(settings: YieldSettings, unit_extent_m: float) -> float:
    """How far from a unit's front bumper another body's centre can matter to its swept path: the
    window ahead, or `unit_extent_m` behind (its bodies' length, the other's half length, the
    widths and the margin)."""
    return settings.lookahead_m + 2.0 * settings.sample_step_m + unit_extent_m


def braking_cap_mps(distance_m, decel_mps2):
    """Speed [m/s] from which braking at `decel_mps2` stops within `distance_m` (0 at or past it)."""
    return np.sqrt(2.0 * np.asarray(decel_mps2, dtype=float) * np.maximum(np.asarray(distance_m, dtype=float), 0.0))


def speed_cap_from_gap(gap_m, settings: YieldSettings):
    """Speed [m/s] from which the unit can stop `standstill_gap_m` short of the obstacle."""
    return braking_cap_mps(np.asarray(gap_m, dtype=float) - settings.standstill_gap_m, settings.brake_mps2)


def traffic_caps(gap_m, stops_m, extra_cap_mps, settings: YieldSettings, backend: str = "numpy"):
    """Each unit's speed caps [m/s] from its gap ahead and its stop line (`stops_m`, front to the
    stop line, inf: none) apart, as `speed_cap_from_gap`: (stop line the tighter (N,) bool, the
    tighter cap, that under `extra_cap_mps`). The minimum of the two caps is the cap of the
    tighter gap, bit for bit. `backend` "kernel": one compiled call (`kernel.traffic_caps`)."""
    if backend == "kernel":
        from portsim.core import kernel

        return kernel.traffic_caps(gap_m, stops_m, extra_cap_mps, settings.standstill_gap_m, settings.brake_mps2)
    gap_cap = speed_cap_from_gap(gap_m, settings)
    stop_cap = speed_cap_from_gap(stops_m + settings.standstill_gap_m, settings)
    hold_cap = np.minimum(gap_cap, stop_cap)
    return stop_cap < gap_cap, hold_cap, np.minimum(hold_cap, extra_cap_mps)


class RequestQueue:
    """The order units ask for junctions in, step by step: first refused, first served. A unit
    refused (a stop line ahead) keeps the step of its first refusal until it gets through or
    its trip ends; those refused go first, earliest first, then the rest in the order given
    (the trips' order). Without it the order was the trips' alone, and with releases made in
    that same pass a unit waiting at a stop line lost a junction, at the step it came free, to
    one arriving later behind the releasing unit in the order (terminal_a_doubled: A29 stood
    23 s at the east-lane merge while a pair 40 m back on the bypass went through)."""

    def __init__(self):
        self.refused_since: dict[int, int] = {}  # unit -> step of its first refusal in the current spell
        self.step = 0

    def order(self, units, spans_of):
        """`units` and `spans_of` with the refused units first, earliest refusal first (stable)."""
        units, spans_of = list(units), list(spans_of)
        if not self.refused_since:
            return units, spans_of
        never = self.step + 1
        k = sorted(range(len(units)), key=lambda i: self.refused_since.get(units[i], never))
        return [units[i] for i in k], [spans_of[i] for i in k]

    def note(self, units, stops) -> None:
        """After a step's requests: a unit with a stop line is refused (since its first
        refusal), one without is not."""
        for u in units:
            if stops[u] < math.inf:
                self.refused_since.setdefault(u, self.step)
            else:
                self.refused_since.pop(u, None)
        self.step += 1

    def forget(self, unit: int) -> None:
        self.refused_since.pop(unit, None)


@dataclass
class JunctionReservations:
    """Which unit holds which conflict junction."""

    holder: dict[str, int] = field(default_factory=dict)
    queue: RequestQueue = field(default_factory=RequestQueue)
    # per unit: [its spans, their order by entry, the first one its rear has not left, its rear at
    # the last update, that first span's entry (inf: none left)]: each update visits only the
    # spans between the unit's rear and its request distance
    _cursor: dict[int, list] = field(default_factory=dict)

    def _near(self, unit: int, spans, s_rear_m: float, s_reach_m: float):
        cur = self._cursor.get(unit)
        if cur is None or cur[0] is not spans or s_rear_m < cur[3]:  # a new route, or a longer unit (coupled)
            cur = self._cursor[unit] = [spans, sorted(range(len(spans)), key=lambda k: spans[k][1]), 0, s_rear_m, 0.0]
        order, start = cur[1], cur[2]
        while start < len(order) and spans[order[start]][2] < s_rear_m and self.holder.get(spans[order[start]][0]) != unit:
            start += 1  # left behind and not held: never wanted again while s_rear only grows
        cur[2], cur[3] = start, s_rear_m
        cur[4] = spans[order[start]][1] if start < len(order) else math.inf
        out = []
        for k in order[start:]:
            if spans[k][1] > s_reach_m:
                break
            out.append(spans[k])
        return out

    def update(self, unit: int, spans, s_front_m: float, s_rear_m: float, settings: YieldSettings,
               gap_m: float = np.inf) -> float:
        """Release what the unit has left, request what it approaches; return the stop distance
        from its front to the first junction it may not enter (inf if none). `gap_m`: free
        distance ahead; a junction with a vehicle before its entry is not requested (first in
        line asks first: otherwise the one behind could hold it while the one ahead waits)."""
        s_reach_m = s_front_m + settings.request_distance_m + 1.0  # 1 m: no rounding edge
        cur = self._cursor.get(unit)
        if cur is not None and cur[0] is spans and s_rear_m >= cur[3] and cur[4] > s_reach_m:
            # the next span starts beyond reach: nothing near and nothing held (a held span's entry
            # was within reach when requested), so there is nothing to release or to ask for
            cur[3] = s_rear_m
            return math.inf
        spans = self._near(unit, spans, s_rear_m, s_reach_m)
        if not spans:
            return np.inf
        for junction, _s_in, s_out in spans:
            if self.holder.get(junction) == unit and s_rear_m > s_out:
                del self.holder[junction]
        wanted = [(j, s_in) for j, s_in, s_out in spans
                  if s_out > s_rear_m and s_in - s_front_m <= min(settings.request_distance_m, gap_m)
                  and s_in > s_front_m - 1e-9 or (s_in <= s_front_m < s_out)]
        if not wanted:
            return np.inf
        # a junction its front is already in is no stop line: held by another (one that took it
        # while this unit stood in it, released by a fault's reassignment), stopping there would
        # wait for one that waits behind it
        blocked = [(j, s_in) for j, s_in in wanted if s_in > s_front_m and self.holder.get(j, unit) != unit]
        if not blocked:
            for j, _ in wanted:
                if self.holder.get(j, unit) == unit:
                    self.holder[j] = unit
            return np.inf
        for j, s_in in wanted:  # the free ones it stands in are its own
            if s_in <= s_front_m and j not in self.holder:
                self.holder[j] = unit
        # wait before the first junction ahead not already ours: entering a free one and stopping
        # in it for the next, held one would block the free one too
        first_in = min(s_in for j, s_in in wanted if s_in > s_front_m and self.holder.get(j) != unit)
        return first_in - settings.stop_line_m - s_front_m

    def release(self, unit: int, spans, s_front_m: float, s_rear_m: float, settings: YieldSettings) -> None:
        """Release the junctions the unit's rear has left (what `update` does first)."""
        s_reach_m = s_front_m + settings.request_distance_m + 1.0
        cur = self._cursor.get(unit)
        if cur is not None and cur[0] is spans and s_rear_m >= cur[3] and cur[4] > s_reach_m:
            return  # nothing near, nothing held (`update`)
        for junction, _s_in, s_out in self._near(unit, spans, s_rear_m, s_reach_m):
            if self.holder.get(junction) == unit and s_rear_m > s_out:
                del self.holder[junction]

    def update_all(self, units, spans_of, s_front_m, s_rear_m, gap_m, settings: YieldSettings) -> np.ndarray:
        """Every unit of `units` first releases what its rear has left, then each asks in the
        order of `RequestQueue.order` (the order matters: the first to ask gets a junction);
        `spans_of` their spans; s_front_m, s_rear_m, gap_m (N,) by unit. Returns the stop
        distances (N,), inf where none."""
        fronts, rears, gaps = np.asarray(s_front_m).tolist(), np.asarray(s_rear_m).tolist(), np.asarray(gap_m).tolist()
        for u, spans in zip(units, spans_of):
            self.release(u, spans, fronts[u], rears[u], settings)
        stops = np.full(len(s_front_m), np.inf)
        units, spans_of = self.queue.order(units, spans_of)
        for u, spans in zip(units, spans_of):
            stops[u] = self.update(u, spans, fronts[u], rears[u], settings, gaps[u])
        self.queue.note(units, stops)
        return stops

    def release_all(self, unit: int) -> None:
        for j in [j for j, u in self.holder.items() if u == unit]:
            del self.holder[j]
        self._cursor.pop(unit, None)
        self.queue.forget(unit)


class CompiledJunctionReservations:
    """`JunctionReservations` with its state in arrays and `update_all` in one compiled call
    (`portsim.core.kernel.reserve_junctions`): the same grants, stops and cursor. `n_units`
    units; `junction_ids` every conflict junction a route may name."""

    def __init__(self, n_units: int, junction_ids):
        self.junction_ids = sorted(junction_ids)
        self._index = {j: k for k, j in enumerate(self.junction_ids)}
        self.holder_of = np.full(len(self.junction_ids), -1, dtype=np.int64)  # unit per junction, -1 none
        self.cur_valid = np.zeros(n_units, dtype=bool)
        self.cur_start = np.zeros(n_units, dtype=np.int64)
        self.cur_rear = np.zeros(n_units)  # [m]
        self.cur_next = np.zeros(n_units)  # [m]
        self._spans: list = [None] * n_units  # the spans object each unit's table was built from
        self._tables = None
        self.refused_since = np.full(n_units, -1, dtype=np.int64)  # `RequestQueue.refused_since` by unit, -1 none
        self.step = 0  # `RequestQueue.step`

    @property
    def queue(self) -> RequestQueue:
        """The request queue's state as a `RequestQueue` (a copy)."""
        q = RequestQueue()
        q.refused_since = {int(u): int(self.refused_since[u]) for u in np.flatnonzero(self.refused_since >= 0)}
        q.step = self.step
        return q

    @property
    def holder(self) -> dict[str, int]:
        """Junction id -> the unit holding it (as `JunctionReservations.holder`)."""
        return {self.junction_ids[k]: int(u) for k, u in enumerate(self.holder_of) if u >= 0}

    def _set_spans(self, unit: int, spans) -> None:
        self._spans[unit] = spans
        self.cur_valid[unit] = False  # a new route: the cursor starts over
        self._tables = None

    def _build(self):
        lo, hi, junction, s_in, s_out = [], [], [], [], []
        for spans in self._spans:
            lo.append(len(junction))
            for k in sorted(range(len(spans or ())), key=lambda k: spans[k][1]):  # by entry, as the cursor orders them
                j, a, b = spans[k]
                junction.append(self._index[j])
                s_in.append(a)
                s_out.append(b)
            hi.append(len(junction))
        i64 = lambda a: np.array(a, dtype=np.int64)  # noqa: E731
        self._tables = (i64(lo), i64(hi), i64(junction), np.array(s_in, dtype=float), np.array(s_out, dtype=float))

    def update_all(self, units, spans_of, s_front_m, s_rear_m, gap_m, settings: YieldSettings) -> np.ndarray:
        for u, spans in zip(units, spans_of):
            if spans is not self._spans[u]:
                self._set_spans(u, spans)
        if self._tables is None:
            self._build()
        from portsim.core import kernel

        f64 = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
        stops = kernel.reserve_junctions(np.asarray(units, dtype=np.int64), f64(s_front_m), f64(s_rear_m), f64(gap_m),
                                         *self._tables, self.holder_of, self.cur_valid, self.cur_start, self.cur_rear,
                                         self.cur_next, self.refused_since, self.step, settings.request_distance_m,
                                         settings.stop_line_m)
        self.step += 1
        return stops

    def release_all(self, unit: int) -> None:
        self.holder_of[self.holder_of == unit] = -1
        self.cur_valid[unit] = False
        self.refused_since[unit] = -1  # `RequestQueue.forget`
