"""Per-step breakdown of `portsim run` on a terminal scenario, without a profiler's overhead: each
part of the loop is timed with perf_counter around it (a few 0.1 us per step of timer cost).

    python bench/profile_steps.py [--scenario terminal_a] [--duration 600] [--fleet dual|single]

Prints us per SUMO step and share for each part of the small-AGV loop (`Cosimulation`) or of the
15 m baseline (`Baseline`). Timings only: compare shares within one run; report the load.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from portsim.cosim import loop
from portsim.sumo.bridge import SumoBridge
from portsim.terminal import baseline, run
from portsim.terminal.scenario import load_terminal_scenario, resolve_scenario

TOTALS: dict[str, float] = defaultdict(float)


def _timed(owner, name: str, label: str) -> None:
    fn = getattr(owner, name)

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            TOTALS[label] += time.perf_counter() - t0

    setattr(owner, name, wrapper)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="terminal_a")
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--fleet", choices=("dual", "single"), default="dual")
    args = ap.parse_args()
    config, net, _ = load_terminal_scenario(resolve_scenario(args.scenario))
    from dataclasses import replace
    config = replace(config, duration_s=args.duration)
    if args.fleet == "dual":
        from portsim.cosim.fleet import AgvFleet
        from portsim.terminal.dual_fleet import OpsDirector
        parts = [(AgvFleet, "advance", "control kernel (fleet.advance)"), (loop.Cosimulation, "_place", "placement (bridge.place)"),
                 (SumoBridge, "step", "SUMO step"), (loop.Cosimulation, "_check_collisions", "collisions + outline overlap"),
                 (loop.Cosimulation, "_update_traffic", "traffic (gap, junctions)"),
                 (OpsDirector, "update", "director (ops, energy)"), (loop.Cosimulation, "front_bumpers", "front bumpers")]
        go = run.run_dual
    else:
        parts = [(SumoBridge, "step", "SUMO step"), (baseline.Baseline, "_read_safety", "collisions, e-stops"),
                 (baseline.Baseline, "_update_agvs", "AGV states"), (baseline.Baseline, "_dispatch", "dispatch"),
                 (baseline.EnergyMeter, "step", "energy meter")]
        go = run.run_single
    for owner, name, label in parts:
        _timed(owner, name, label)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        r = go(config, net, Path(tmp) / "sumo")
        wall = time.perf_counter() - t0
    steps = r.sim_time_s / config.sumo_step_s
    print(f"{args.scenario} {args.fleet}, {r.sim_time_s:g} s simulated in {wall:.1f} s wall "
          f"({r.sim_time_s / wall:.0f}x real time), load {os.getloadavg()[0]:.1f}")
    rest = wall - sum(TOTALS.values())
    for label, t in sorted(TOTALS.items(), key=lambda kv: -kv[1]) + [("the rest (loop, start-up)", rest)]:
        print(f"  {label:34s} {t / steps * 1e6:8.0f} us/step {100 * t / wall:5.1f}%")


if __name__ == "__main__":
    main()
