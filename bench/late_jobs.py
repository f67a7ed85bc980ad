"""The jobs of a run dispatched before its last 10 minutes and not finished by its end, each with
its timeline and the yard crane's queue at its block (the issue-22 must-show "every job
dispatched in the first 50 minutes finished").

    python bench/late_jobs.py RUN_DIR [RUN_DIR ...] [--scenario NAME] [--seed N]

RUN_DIR is a `portsim run` folder (its jobs.csv). The yard crane's service time of each job is
drawn again from the scenario and seed (`workload.yard_service_s`, the run's own draw); without
`--scenario` the queue is shown without service times. A lab script: it only reads.

Per late job: assigned, its pick-up (docked, done), the crane's ready and start, the drop-off
(docked, done); and the block's yard crane from 300 s before the job's block leg docked (or
before the run's end, when it never docked): each container's docking, handover start and end
and service time, and how many carriers stood docked unserved when the late one docked.
"""
from __future__ import annotations

import portsim  # noqa: F401  (first: the CPU baseline, docs/reproducibility.md)

import argparse
import json
import math
from pathlib import Path

import pandas as pd

from portsim.terminal.kpis import EARLY_MARGIN_S, unfinished_early_jobs
from portsim.terminal.workload import DEFAULT_BLOCK_HANDOVER_S

LOOKBACK_S = 300.0  # [s] the yard crane's queue shown from this long before the late job docked


def block_visits(jobs: pd.DataFrame, handover_s: float) -> pd.DataFrame:
    """One row per job's block handover: block, docked, start (`handover_s` before its end), end [s]."""
    pick = jobs[jobs.kind == "load"].assign(docked_s=lambda d: d.pickup_docked_s, end_s=lambda d: d.pickup_done_s)
    drop = jobs[jobs.kind == "discharge"].assign(docked_s=lambda d: d.dropoff_docked_s, end_s=lambda d: d.dropoff_done_s)
    cols = ["job_id", "kind", "size_ft", "carrier_ids", "block_id", "docked_s", "end_s"]
    out = pd.concat([pick[cols], drop[cols]]).dropna(subset=["docked_s"]).sort_values("docked_s")
    out.insert(6, "start_s", out.end_s - handover_s)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--scenario")
    ap.add_argument("--seed", type=int)
    args = ap.parse_args()
    service, handover_s = None, DEFAULT_BLOCK_HANDOVER_S
    if args.scenario:
        from portsim.terminal.scenario import load_terminal_scenario, resolve_scenario
        from portsim.terminal.workload import yard_service_s

        config, _, _ = load_terminal_scenario(resolve_scenario(args.scenario), seed=args.seed)
        service = yard_service_s(config.workload.jobs, config.workload.yard_crane, config.seed)
        handover_s = {b.handover_s for b in config.workload.blocks}.pop()  # terminal_a: one for all blocks
    pd.set_option("display.width", 200)
    for run in args.runs:
        jobs = pd.read_csv(run / "jobs.csv")
        end_s = float(json.loads((run / "kpis.json").read_text())["duration_s"])
        for fleet, fj in jobs.groupby("fleet", sort=False):
            late = unfinished_early_jobs(fj, end_s)
            print(f"{run} {fleet}: {len(late)} job(s) dispatched by {end_s - EARLY_MARGIN_S:g} s unfinished at {end_s:g} s")
            visits = block_visits(fj, handover_s)
            if service is not None:
                visits["service_s"] = visits.job_id.map(service).round(1)
            for r in late.itertuples():
                print(f"  {r.job_id} {r.kind} {r.size_ft} ft {r.crane_id} <-> {r.block_id}, carriers {r.carrier_ids}: "
                      f"assigned {r.assigned_s:.1f}, pick-up docked {r.pickup_docked_s:.1f} done {r.pickup_done_s:.1f}, "
                      f"crane ready {r.crane_ready_s:.1f} start {r.crane_start_s:.1f}, "
                      f"drop-off docked {r.dropoff_docked_s:.1f} done {r.dropoff_done_s:.1f}")
                docked = r.dropoff_docked_s if r.kind == "discharge" else r.pickup_docked_s
                at = end_s if pd.isna(docked) else docked
                q = visits[(visits.block_id == r.block_id) & (visits.docked_s >= at - LOOKBACK_S)]
                unserved = q[(q.docked_s <= at) & ~(q.start_s <= at) & (q.job_id != r.job_id)]
                busy = ""
                if service is not None:
                    served = q[q.start_s <= at]
                    free_s = (served.start_s + served.service_s).max() if len(served) else math.nan
                    busy = f", the crane busy until {free_s:.1f} s" if free_s > at else ", the crane free"
                print(f"    yard crane at {r.block_id}: {len(unserved)} carrier(s) docked unserved at {at:.1f} s "
                      f"({'its docking' if at == docked else 'the end'}){busy}")
                print("      " + q.to_string(index=False).replace("\n", "\n      "))


if __name__ == "__main__":
    main()
