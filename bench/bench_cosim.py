"""Co-simulation cost on terminal_a for 8, 32 and 128 small AGVs (pairs), three runs each:

1. co-simulation: the formation controller at 100 Hz, SUMO at 0.1 s, moveToXY every step,
   yielding, docking bookkeeping (`portsim.cosim.loop`);
2. placement floor: the same network, vehicles and moveToXY calls, poses replayed from run 1,
   no control;
3. SUMO only: the same number of small-AGV vehicles driven by SUMO itself around the loop.

    python bench/bench_cosim.py [--duration 120] [--sizes 8 32 128]

Prints wall times, real-time factors and the ratios within one run (machines are noisy).
"""
from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from portsim.cosim.loop import Cosimulation, UnitSpec
from portsim.network.net import lane_pose_at
from portsim.core.vehicle import SMALL_AGV
from portsim.sumo.bridge import SumoBridge
from portsim.terminal.scenario import load_terminal_scenario, resolve_scenario

# terminal_a as rebuilt for issue 12: the bypass, up the east lane, the yard road west, down the west lane
LOOP = ["bypass_0", "bypass_1", "bypass_2", "bypass_3", "east_1"] + [f"yard_{i}" for i in range(11)] + ["west_0"]
START_EDGES = ["quay_road", "crane_road_0", "crane_road_2", "crane_road_4", "crane_road_6", "bypass_0", "bypass_1",
               "bypass_2", "west_0", "east_1"] + [f"block{i}_{ab}" for i in range(6) for ab in "ab"] + \
              [f"qc{c}_lane{k}" for c in range(4) for k in range(3)]


def start_slots(net, n_pairs: int, spacing_m: float, pitch_m: float = 18.0):
    """Pair start positions on straight stretches of the lanes, `pitch_m` apart."""
    slots = []
    for edge in START_EDGES:
        lane = net.getEdge(edge).getLane(0)
        pos = spacing_m + 1.0
        while pos < lane.getLength() - 2.0:
            h_front = lane_pose_at(lane, pos)[2]
            h_rear = lane_pose_at(lane, pos - spacing_m)[2]
            if abs(np.angle(np.exp(1j * (h_front - h_rear)))) < 0.02:
                slots.append((edge, pos))
                pos += pitch_m
            else:
                pos += 2.0
    if len(slots) < n_pairs:
        raise SystemExit(f"only {len(slots)} start slots for {n_pairs} pairs")
    # spread evenly over the slots, deterministic
    idx = np.linspace(0, len(slots) - 1, n_pairs).round().astype(int)
    return [slots[i] for i in idx]


def fleet_config(base, net, n_agvs: int, duration_s: float):
    points = sorted(base.points)
    rng = np.random.default_rng(7)
    units = []
    for k, (edge, pos) in enumerate(start_slots(net, n_agvs // 2, base.fleet.spacing_m)):
        missions = tuple(rng.permutation(points)[:4])
        units.append(UnitSpec(f"P{k}", True, edge, float(pos), missions))
    return replace(base, units=tuple(units), duration_s=duration_s)


def run_cosim(config, net):
    poses = []
    with SumoBridge(config.net_file, step_length_s=config.sumo_step_s, seed=config.seed) as bridge:
        sim = Cosimulation(config, net, bridge)
        t0 = time.perf_counter()
        result = sim.run(record_poses=poses)
        wall = time.perf_counter() - t0
        ids = list(sim.ids)
        starts = list(sim.start_edges)
    return wall, ids, starts, poses, result


def run_floor(config, ids, starts, poses):
    with SumoBridge(config.net_file, step_length_s=config.sumo_step_s, seed=config.seed) as bridge:
        for vid, edge in zip(ids, starts):
            bridge.add_vehicle(vid, SMALL_AGV.type_id, [edge], controlled=True)
        x, y, h, v = poses[0]
        bridge.place(ids, x, y, h, speed_mps=v)
        bridge.step()
        t0 = time.perf_counter()
        for x, y, h, v in poses:
            bridge.place(ids, x, y, h, speed_mps=v)
            bridge.step()
        return time.perf_counter() - t0


def run_sumo_only(config, net, n_agvs: int, n_steps: int):
    with SumoBridge(config.net_file, step_length_s=config.sumo_step_s, seed=config.seed) as bridge:
        loop_len = sum(net.getEdge(e).getLength() for e in LOOP)
        for k in range(n_agvs):
            # spread along the loop: start edge and offset from the k-th fraction of its length
            target = loop_len * k / n_agvs
            acc = 0.0
            for i, e in enumerate(LOOP):
                length = net.getEdge(e).getLength()
                if acc + length > target:
                    break
                acc += length
            route = (LOOP[i:] + LOOP * 4)
            bridge.add_vehicle(f"s{k}", SMALL_AGV.type_id, route, depart_pos_m=min(target - acc, length - 1.0), controlled=False)
        bridge.step()
        t0 = time.perf_counter()
        for _ in range(n_steps):
            bridge.step()
        wall = time.perf_counter() - t0
        return wall, len(bridge.vehicle_ids())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=120.0, help="simulated seconds per run")
    ap.add_argument("--sizes", type=int, nargs="+", default=[8, 32, 128], help="numbers of small AGVs (even)")
    args = ap.parse_args()
    base, net, _ = load_terminal_scenario(resolve_scenario("terminal_a"))
    print(f"terminal_a, {args.duration:g} s simulated, controller at {1 / base.fleet.dt_s:g} Hz, SUMO step {base.sumo_step_s:g} s")
    print(f"{'AGVs':>5} {'cosim s':>8} {'RTF':>6} {'floor s':>8} {'RTF':>6} {'sumo s':>7} {'RTF':>6} "
          f"{'cosim/floor':>11} {'floor/sumo':>10} {'us/AGV/step':>11} {'in SUMO':>7}")
    for n in args.sizes:
        config = fleet_config(base, net, n, args.duration)
        wall, ids, starts, poses, _ = run_cosim(config, net)
        floor = run_floor(config, ids, starts, poses)
        sumo_wall, n_in = run_sumo_only(config, net, n, len(poses))
        d = args.duration
        print(f"{n:>5} {wall:8.2f} {d / wall:6.0f} {floor:8.2f} {d / floor:6.0f} {sumo_wall:7.2f} {d / sumo_wall:6.0f} "
              f"{wall / floor:11.2f} {floor / sumo_wall:10.2f} {wall / len(poses) / n * 1e6:11.1f} {n_in:>7}")


if __name__ == "__main__":
    main()
