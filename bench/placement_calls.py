"""Placement and SUMO's step on the CPU clock, three ways of calling libsumo, alternated in one
process on the same poses (the bench fleet of `bench_kernel.py`, recorded once, replayed):

- wrappers: libsumo's Python wrappers (`libsumo.vehicle.moveToXY`, ...), moveToXY + setPreviousSpeed
  per vehicle, `libsumo.simulationStep` (main before issue 21's floor pass);
- direct: the C functions `SumoBridge` binds (`_bind_calls`), moveToXY + setPreviousSpeed;
- direct, no speed: the same without setPreviousSpeed (what dropping it would save).

    python bench/placement_calls.py [--agvs 24] [--duration 60] [--runs 3]

Prints the median us of CPU per SUMO step of `SumoBridge.place` and of the step, and each run's.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_cosim import fleet_config  # noqa: E402
from bench_kernel import run_cosim  # noqa: E402

from portsim.core.vehicle import SMALL_AGV  # noqa: E402
from portsim.sumo.bridge import SumoBridge  # noqa: E402
from portsim.terminal.scenario import load_terminal_scenario, resolve_scenario  # noqa: E402

MODES = ("wrappers", "direct", "direct, no speed")


def replay(config, ids, starts, poses, mode: str) -> tuple[float, float]:
    """(place, step) us of CPU per SUMO step."""
    import libsumo

    with SumoBridge(config.net_file, step_length_s=config.sumo_step_s, seed=config.seed,
                    extra_options={"device.fcd.period": config.fcd_period_s}) as bridge:
        if mode == "wrappers":
            bridge._move_xy, bridge._set_prev_speed = libsumo.vehicle.moveToXY, libsumo.vehicle.setPreviousSpeed
            bridge._sim_step = libsumo.simulationStep
        speed = (lambda v: None) if mode == "direct, no speed" else (lambda v: v)  # noqa: E731
        for vid, edge in zip(ids, starts):
            bridge.add_vehicle(vid, SMALL_AGV.type_id, [edge], controlled=True)
        x, y, h, v = poses[0]
        bridge.place(ids, x, y, h, speed_mps=speed(v))
        bridge.step()
        place_s = step_s = 0.0
        for x, y, h, v in poses:
            t0 = time.thread_time()
            bridge.place(ids, x, y, h, speed_mps=speed(v))
            t1 = time.thread_time()
            bridge.step()
            place_s += t1 - t0
            step_s += time.thread_time() - t1
    return place_s / len(poses) * 1e6, step_s / len(poses) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agvs", type=int, default=24)
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds")
    ap.add_argument("--runs", type=int, default=3, help="alternated runs of each mode")
    args = ap.parse_args()
    base, net, _ = load_terminal_scenario(resolve_scenario("terminal_a"))
    config = fleet_config(base, net, args.agvs, args.duration)
    _, ids, starts, poses = run_cosim(config, net, None)
    res = {m: [] for m in MODES}
    for _ in range(args.runs):
        for m in MODES:
            res[m].append(replay(config, ids, starts, poses, m))
    print(f"terminal_a, {args.agvs} small AGVs, {args.duration:g} s, {args.runs} alternated runs, us of CPU per SUMO step")
    for m, runs in res.items():
        a = np.array(runs)
        print(f"  {m:17s} place {np.median(a[:, 0]):5.0f} ({', '.join(f'{p:.0f}' for p in a[:, 0])})   "
              f"SUMO step {np.median(a[:, 1]):5.0f} ({', '.join(f'{p:.0f}' for p in a[:, 1])})")


if __name__ == "__main__":
    main()
