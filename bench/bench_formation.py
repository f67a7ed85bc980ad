"""Formation core timing: one S2a run (300 s at 100 Hz) and one vectorised step for 1..10,000 pairs.

    python bench/bench_formation.py

Prints wall times and per-pair cost; machines are noisy, so compare ratios within one run.
"""
from __future__ import annotations

import time

import numpy as np

from portsim.paper.simulation import PairSimulation, simulate_pair
from portsim.core.kinematics import AgvState
from portsim.paper.scenario import PAPER_SCENARIO_DIR, load_paper_scenario


def best_of(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    s2a = load_paper_scenario(PAPER_SCENARIO_DIR / "S2a.toml")
    cfg = s2a.config_for("smc")
    n_steps = int(round(cfg.duration_s / cfg.dt_s))
    wall = best_of(lambda: simulate_pair(cfg), 3)
    print(f"S2a run: {n_steps} steps, {wall:.2f} s wall, {wall / n_steps * 1e6:.1f} us/step, "
          f"{cfg.duration_s / wall:.0f}x real time")
    rng = np.random.default_rng(0)
    base = None
    for m in (1, 100, 10_000):
        lead = AgvState(rng.normal(0, 1, m), rng.normal(0, 1, m), rng.normal(0, 0.1, m))
        foll = AgvState(lead.x_m - 12.2 + rng.normal(0, 1, m), lead.y_m + rng.normal(0, 1, m), lead.theta_rad)
        sim = PairSimulation(cfg, n_pairs=m, leader0=lead, follower0=foll)
        sim.step()  # warm up
        reps = 200 if m < 10_000 else 20
        t0 = time.perf_counter()
        for _ in range(reps):
            sim.step()
        per_step = (time.perf_counter() - t0) / reps
        base = base or per_step
        print(f"one step, {m:>6} pairs: {per_step * 1e6:9.1f} us  ({per_step / m * 1e9:8.1f} ns/pair, "
              f"{per_step / base:6.1f}x the 1-pair step)")


if __name__ == "__main__":
    main()
