"""Does our outline check (`portsim.core.geometry.body_overlaps`) find every collision SUMO's own
check finds? Generated pairs of small and 15 m AGVs placed by moveToXY on terminal_a, on normal and
junction lanes: nose to tail (gap -1.5..1 m), side by side (1.5..4 m apart) and crossing (0.3 rad
to pi - 0.3 apart, centres within 8 m); K pairs per SUMO step, sites 60 m apart. Per kind: how many
pairs each check reports, the pairs only SUMO reports with their rigid-outline clearance, the
pairs only ours reports with their overlap depth.

    python bench/collision_cover.py [--seed 1] [--steps 200]

Decides whether SUMO's collision checks may be switched off (issue 21: only if SUMO's set is a
subset of ours). Measurements only, no assertions.
"""
from __future__ import annotations

import argparse
import math

import numpy as np

from portsim.core.geometry import body_corners, body_overlaps, polygon_clearance
from portsim.core.vehicle import SINGLE_AGV, SMALL_AGV
from portsim.network.net import load_net
from portsim.sumo.bridge import SumoBridge
from portsim.util.resources import shipped_dir

KINDS = ("nose to tail", "side by side", "crossing")
SITE_SPACING_M = 60.0  # [m] between the pairs of one step: no pair reaches another


def pair_pose(rng, kind: int, x: float, y: float, h: float, length_a_m: float, length_b_m: float):
    """Front bumper (x, y, heading) of the second AGV of a pair whose first stands at (x, y, h)."""
    if kind == 0:  # b's front bumper a gap behind a's rear, a little off its line
        gap_m = rng.uniform(-1.5, 1.0)
        hb, side = h + rng.normal(0, 0.1), rng.normal(0, 0.3)
        return (x - (length_a_m + gap_m) * math.cos(h) - side * math.sin(h),
                y - (length_a_m + gap_m) * math.sin(h) + side * math.cos(h), hb)
    if kind == 1:
        off_m = rng.uniform(1.5, 4.0) * rng.choice([-1, 1])
        along_m = rng.uniform(-max(length_a_m, length_b_m), max(length_a_m, length_b_m))
        return (x + along_m * math.cos(h) - off_m * math.sin(h), y + along_m * math.sin(h) + off_m * math.cos(h),
                h + rng.normal(0, 0.1))
    r_m, p = rng.uniform(0, 8.0), rng.uniform(-math.pi, math.pi)
    return x + r_m * math.cos(p), y + r_m * math.sin(p), h + rng.uniform(0.3, math.pi - 0.3) * rng.choice([-1, 1])


def main() -> None:
    from sumolib import geomhelper

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--pairs", type=int, default=8, help="pairs per SUMO step")
    args = ap.parse_args()
    net_file = shipped_dir("networks") / "terminal_a" / "terminal_a.net.xml"
    net = load_net(net_file)
    types = {t.type_id: t for t in (SMALL_AGV, SINGLE_AGV)}
    combos = [(a, b) for a in types for b in types]
    lanes = [lane for e in net.getEdges(withInternal=True) for lane in e.getLanes() if lane.getLength() > 3.0]
    rng = np.random.default_rng(args.seed)
    ids = [(f"a{k}", f"b{k}") for k in range(args.pairs)]
    ctype = [combos[k % len(combos)] for k in range(args.pairs)]
    rows = []  # kind, sumo found, ours found, rigid clearance [m]
    with SumoBridge(net_file, vehicle_types=tuple(types.values())) as bridge:
        start = net.getEdges(withInternal=False)[0].getID()
        for (ia, ib), (ta, tb) in zip(ids, ctype):
            bridge.add_vehicle(ia, ta, [start])
            bridge.add_vehicle(ib, tb, [start])
        for step in range(args.steps):
            sites = []
            while len(sites) < args.pairs:
                lane = lanes[rng.integers(len(lanes))]
                s_m = rng.uniform(0, lane.getLength())
                x, y = geomhelper.positionAtShapeOffset(lane.getShape(), s_m)
                if all(math.hypot(x - u, y - v) > SITE_SPACING_M for u, v, _ in sites):
                    sites.append((x, y, geomhelper.rotationAtShapeOffset(lane.getShape(), s_m)))
            vids, poses, dims, kinds = [], [], [], []
            for (ia, ib), (ta, tb), (x, y, h) in zip(ids, ctype, sites):
                h = h + rng.normal(0, 0.05)
                kind = int(rng.integers(len(KINDS)))
                kinds.append(kind)
                vids += [ia, ib]
                poses += [(x, y, h), pair_pose(rng, kind, x, y, h, types[ta].length_m, types[tb].length_m)]
                dims += [(types[ta].length_m, types[ta].width_m), (types[tb].length_m, types[tb].width_m)]
            (xs, ys, hs), (ls, ws) = np.array(poses).T, np.array(dims).T
            bridge.place(vids, xs, ys, hs, speed_mps=np.zeros(len(vids)))
            bridge.step()
            if step < 2:  # the first placements insert the vehicles
                continue
            sumo = {frozenset(c[1:3]) for c in bridge.collisions()}
            ours = {frozenset((vids[i], vids[j])) for i, j, _ in body_overlaps(xs, ys, hs, ls, ws)}
            corners = body_corners(xs, ys, hs, ls, 0.0, ws)
            for k, kind in enumerate(kinds):
                pair = frozenset(vids[2 * k:2 * k + 2])
                clearance_m = float(polygon_clearance(corners[2 * k][None], corners[2 * k + 1][None])[0])
                rows.append((kind, pair in sumo, pair in ours, clearance_m))
    r = np.array(rows)
    print(f"terminal_a, seed {args.seed}, {args.steps} steps x {args.pairs} pairs")
    print(f"{'kind':14s} {'pairs':>6s} {'SUMO':>6s} {'ours':>6s} {'SUMO only':>9s} {'clearance med/max [m]':>22s} "
          f"{'ours only':>9s} {'deepest [m]':>11s}")
    for k, name in enumerate(KINDS):
        m = r[:, 0] == k
        sumo, ours, c = r[m, 1].astype(bool), r[m, 2].astype(bool), r[m, 3]
        so, oo = sumo & ~ours, ours & ~sumo
        med = f"{np.median(c[so]):.2f} / {c[so].max():.2f}" if so.any() else "-"
        print(f"{name:14s} {m.sum():6d} {sumo.sum():6d} {ours.sum():6d} {so.sum():9d} {med:>22s} {oo.sum():9d} "
              f"{(c[oo].min() if oo.any() else math.nan):11.2f}")


if __name__ == "__main__":
    main()
