"""Per-step breakdown of `portsim run` on a terminal scenario, without a profiler's overhead: each
part of the loop is timed around it with the thread's CPU clock (`time.thread_time`: on a shared
machine the wall clock also counts the time other processes hold the core; about 1 us of timer
cost per part and step).

    python bench/profile_steps.py [--scenario terminal_a] [--duration 600] [--fleet dual|single] [--director]
    python bench/profile_steps.py --agvs 24 [--duration 120]

Prints us per SUMO step and share for each part of the fleet loop (`Cosimulation`, either fleet). `--agvs N`: the benchmark's fleet instead (`bench_kernel.py`: N small
AGVs in pairs cycling through handover points, the mission director), followed by the SUMO-side
floor of the same run (its placements replayed without control). `--director`: the director's
own methods too (energy and standstill meters, waits, runs, ETA revisions, dispatch rounds), each
with its nested calls. Timings only: compare shares within one run; report the load.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

from portsim.cosim import loop
from portsim.cosim.fleet import AgvFleet
from portsim.sumo.bridge import SumoBridge
from portsim.terminal import run
from portsim.terminal.scenario import load_terminal_scenario, resolve_scenario

TOTALS: dict[str, float] = defaultdict(float)
INSIDE: dict[str, float] = defaultdict(float)  # `--director`: the director's methods (inside its part)


def _timed(owner, name: str, label: str, totals: dict[str, float] = TOTALS) -> None:
    fn = getattr(owner, name)

    def wrapper(*args, **kwargs):
        t0 = time.thread_time()
        try:
            return fn(*args, **kwargs)
        finally:
            totals[label] += time.thread_time() - t0

    setattr(owner, name, wrapper)


def _director_methods():
    """(owner, method, label) inside `OpsDirector.update`, for `--director`."""
    from portsim.terminal import ops
    from portsim.terminal.dual_fleet import OpsDirector
    from portsim.terminal.energy import EnergyMeter
    from portsim.terminal.spots import StandstillMeter

    return ([(OpsDirector, n, f"OpsDirector.{n}") for n in ("_meter_waits", "_advance", "_idle", "_units_valid",
                                                          "_soon_free", "_reassign_faulty", "_send_to_buffer", "_start")]
            + [(ops.TerminalOps, n, f"TerminalOps.{n}") for n in ("step", "revise_eta", "round_needed", "dispatch")]
            + [(EnergyMeter, "advance", "EnergyMeter.advance"), (StandstillMeter, "step", "StandstillMeter.step")])


COSIM_PARTS = [(AgvFleet, "advance", "control kernel (fleet.advance)"), (loop.Cosimulation, "_place", "placement (bridge.place)"),
               (SumoBridge, "step", "SUMO step"), (loop.Cosimulation, "_check_collisions", "collisions + outline overlap"),
               (loop.Cosimulation, "_update_traffic", "traffic (gap, junctions)"),
               (loop.Cosimulation, "front_bumpers", "front bumpers")]


def _report(title: str, wall: float, cpu: float, steps: float) -> None:
    print(f"{title} in {wall:.1f} s wall, {cpu:.1f} s CPU, load {os.getloadavg()[0]:.1f}; CPU time per part:")
    rest = cpu - sum(TOTALS.values())
    for label, t in sorted(TOTALS.items(), key=lambda kv: -kv[1]) + [("the rest (loop, recorder)", rest)]:
        print(f"  {label:34s} {t / steps * 1e6:8.0f} us/step {100 * t / cpu:5.1f}%")


def bench_fleet(n_agvs: int, duration_s: float) -> None:
    """The benchmark's fleet: the loop's parts, then the floor of the same placements."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_kernel import run_cosim, run_floor
    from bench_cosim import fleet_config

    base, net, _ = load_terminal_scenario(resolve_scenario("terminal_a"))
    run_cosim(fleet_config(base, net, 8, 1.0), net, None)  # the kernel loaded before timing
    for owner, name, label in COSIM_PARTS + [(loop.MissionDirector, "update", "director (missions)")]:
        _timed(owner, name, label)
    with tempfile.TemporaryDirectory() as tmp:
        config = fleet_config(base, net, n_agvs, duration_s)
        TOTALS.clear()
        (wall, cpu), ids, starts, poses = run_cosim(config, net, Path(tmp) / "cosim")
        steps = len(poses)
        _report(f"terminal_a, {n_agvs} AGVs (bench fleet), {duration_s:g} s simulated ({duration_s / wall:.0f}x real time)",
                wall, cpu, steps)
        TOTALS.clear()
        floor, floor_cpu = run_floor(config, ids, starts, poses, Path(tmp) / "floor")
    print(f"  floor (placements replayed, SUMO step): {floor / steps * 1e6:.0f} us/step wall, cosim/floor {wall / floor:.2f}, "
          f"above the floor {(wall - floor) / steps * 1e6:.0f} us/step; CPU: floor {floor_cpu / steps * 1e6:.0f} us/step, "
          f"cosim/floor {cpu / floor_cpu:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="terminal_a")
    ap.add_argument("--duration", type=float, default=None, help="simulated seconds [default: 600, 120 with --agvs]")
    ap.add_argument("--fleet", choices=("dual", "single"), default="dual")
    ap.add_argument("--agvs", type=int, default=None, help="the benchmark's fleet of this many small AGVs instead")
    ap.add_argument("--director", action="store_true", help="also the director's own methods (inside its part)")
    args = ap.parse_args()
    if args.agvs is not None:
        bench_fleet(args.agvs, 120.0 if args.duration is None else args.duration)
        return
    config, net, _ = load_terminal_scenario(resolve_scenario(args.scenario))
    config = replace(config, duration_s=600.0 if args.duration is None else args.duration)
    from portsim.terminal.dual_fleet import OpsDirector
    parts = COSIM_PARTS + [(OpsDirector, "update", "director (ops, energy)")]
    config = config.of_fleet(args.fleet)
    go = run.run_fleet
    directors = []  # the run's director, for its count of dispatch rounds
    init = OpsDirector.__init__

    def keep(self, *a, **k):
        init(self, *a, **k)
        directors.append(self)

    OpsDirector.__init__ = keep
    for owner, name, label in parts:
        _timed(owner, name, label)
    for owner, name, label in (_director_methods() if args.director else []):
        _timed(owner, name, label, INSIDE)
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), time.thread_time()
        r = go(config, net, Path(tmp) / "sumo")
        wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
    steps = r.sim_time_s / config.sumo_step_s
    _report(f"{args.scenario} {args.fleet}, {r.sim_time_s:g} s simulated ({r.sim_time_s / wall:.0f}x real time)", wall, cpu,
            steps)
    print(f"  dispatch rounds: {sum(d.rounds for d in directors)} in {steps:.0f} SUMO steps")
    if INSIDE:
        print("  inside the director (nested calls counted in each method that runs them):")
        for label, t in sorted(INSIDE.items(), key=lambda kv: -kv[1]):
            print(f"    {label:32s} {t / steps * 1e6:8.1f} us/step")


if __name__ == "__main__":
    main()
