"""Cost of the compiled control step on terminal_a: 8 to 128 small AGVs (pairs cycling through
handover points, `bench_cosim.fleet_config`), 100 Hz control, SUMO at 0.1 s, FCD on as in a
normal run. For every size, in the same process and one after the other:

1. co-simulation with the kernel (`FleetSettings.backend = "kernel"`, the default);
2. the SUMO-side floor: the same bridge calls (vehicles, moveToXY, FCD) replayed from run 1
   without control or traffic;
3. the numpy reference path (`backend = "numpy"`), shorter (`--numpy-duration`).

Then the compile time: a fresh process with an empty numba cache (first run) and one with the
cache filled (cached start-up), each timing import + the first fleet call.

    python bench/bench_kernel.py [--duration 120] [--numpy-duration 30] [--sizes 8 16 24 32 64 128]

us/AGV-step: wall time per SUMO step per AGV (all of it, and above the floor). "CPU ratio": the
same co-simulation / floor ratio on the process's CPU clock (`time.thread_time`), which on a
shared machine does not count the time other processes hold the core. Timings only, no
assertions: machines are noisy, compare the ratios within one run.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_cosim import fleet_config  # noqa: E402

from portsim.cosim.loop import Cosimulation  # noqa: E402
from portsim.core.vehicle import SMALL_AGV
from portsim.sumo.bridge import SumoBridge  # noqa: E402
from portsim.terminal.scenario import load_terminal_scenario, resolve_scenario  # noqa: E402


def _bridge(config, out_dir):
    return SumoBridge(config.net_file, step_length_s=config.sumo_step_s, seed=config.seed, out_dir=out_dir,
                      extra_options={"device.fcd.period": config.fcd_period_s})


def run_cosim(config, net, out_dir):
    poses = []
    with _bridge(config, out_dir) as bridge:
        sim = Cosimulation(config, net, bridge)
        t0, c0 = time.perf_counter(), time.thread_time()
        sim.run(record_poses=poses)
        wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
        return (wall, cpu), list(sim.ids), list(sim.start_edges), poses


def run_floor(config, ids, starts, poses, out_dir):
    with _bridge(config, out_dir) as bridge:
        for vid, edge in zip(ids, starts):
            bridge.add_vehicle(vid, SMALL_AGV.type_id, [edge], controlled=True)
        x, y, h, v = poses[0]
        bridge.place(ids, x, y, h, speed_mps=v)
        bridge.step()
        t0, c0 = time.perf_counter(), time.thread_time()
        for x, y, h, v in poses:
            bridge.place(ids, x, y, h, speed_mps=v)
            bridge.step()
        return time.perf_counter() - t0, time.thread_time() - c0


STARTUP = """
import time
t0 = time.perf_counter()
import numpy as np
from portsim.core.kinematics import AgvState
from portsim.cosim.fleet import AgvFleet, FleetSettings
f = AgvFleet(FleetSettings(formation_mode="path"), AgvState(np.zeros(4), np.zeros(4), np.zeros(4)))
f.couple(0, 1)
f.advance(10)
print(time.perf_counter() - t0)
"""


def startup_times() -> tuple[float, float]:
    """(first run with an empty cache, cached start-up) [s], fresh processes."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = [float(subprocess.run([sys.executable, "-c", STARTUP], env=env, check=True, capture_output=True,
                                    text=True).stdout) for _ in range(2)]
    return out[0], out[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=120.0, help="simulated seconds per kernel run")
    ap.add_argument("--numpy-duration", type=float, default=30.0, help="simulated seconds per numpy-reference run")
    ap.add_argument("--sizes", type=int, nargs="+", default=[8, 16, 24, 32, 64, 128], help="numbers of small AGVs (even)")
    args = ap.parse_args()
    first, cached = startup_times()
    base, net, _ = load_terminal_scenario(resolve_scenario("terminal_a"))
    print(f"terminal_a, {args.duration:g} s simulated ({args.numpy_duration:g} s for numpy), control at "
          f"{1 / base.fleet.dt_s:g} Hz, SUMO step {base.sumo_step_s:g} s, FCD every {base.fcd_period_s:g} s")
    print(f"kernel compile (first run, empty cache): {first:.1f} s; cached start-up: {cached:.2f} s")
    print(f"load average at the start {os.getloadavg()[0]:.1f}")
    print(f"{'AGVs':>5} {'RTF':>6} {'floor RTF':>9} {'cosim/floor':>11} {'us/AGV-step':>11} {'above floor':>11} "
          f"{'CPU ratio':>9} {'numpy RTF':>9} {'numpy us/AGV-step':>17}")
    # warm the kernel (compiled or loaded from the cache) before timing
    run_cosim(fleet_config(base, net, 8, 1.0), net, None)
    for n in args.sizes:
        with tempfile.TemporaryDirectory() as tmp:
            config = fleet_config(base, net, n, args.duration)
            (wall, cpu), ids, starts, poses = run_cosim(config, net, Path(tmp) / "cosim")
            floor, floor_cpu = run_floor(config, ids, starts, poses, Path(tmp) / "floor")
            np_config = fleet_config(base, net, n, args.numpy_duration)
            np_config = replace(np_config, fleet=replace(np_config.fleet, backend="numpy"))
            (np_wall, _), _, _, np_poses = run_cosim(np_config, net, Path(tmp) / "numpy")
        steps = len(poses)
        d = args.duration
        print(f"{n:>5} {d / wall:6.0f} {d / floor:9.0f} {wall / floor:11.2f} {wall / steps / n * 1e6:11.1f} "
              f"{(wall - floor) / steps / n * 1e6:11.1f} {cpu / floor_cpu:9.2f} {args.numpy_duration / np_wall:9.0f} "
              f"{np_wall / len(np_poses) / n * 1e6:17.1f}", flush=True)
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
