"""A sweep's result files, rebuilt from the stored runs after every execution.

    <out>/sweep.json      the resolved plan: sweep file, scenario, axes, seeds, fleets, run keys
    <out>/runs.csv        one row per run (`summary.runs_frame`)
    <out>/summary.csv     per point, fleet and KPI: n, mean, std, 95% CI (`summary.summary_frame`)
    <out>/breakeven.csv   where the fleets' moves/h curves cross (header only if they do not)
    <out>/figures/        `figures.FIGURES`
    <out>/runs/<key>/     each run (`store`)

Everything is read back from runs/, so a resumed sweep and a fresh one write the same bytes;
each file is replaced whole (temp file, then rename), the figures folder all-or-nothing.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pandas as pd

from portsim.sweep import adapter
from portsim.sweep.figures import sweep_figures
from portsim.sweep.spec import Sweep
from portsim.sweep.store import RunStore, to_json
from portsim.sweep.summary import breakeven_frame, runs_frame, summary_frame
from portsim.util.output import atomic_output_dir, mark_output_dir, write_csv


SWEEP_FILE = "sweep.json"


def _replace(path: Path, write) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.tmp-", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def plan_json(sweep: Sweep) -> str:
    return to_json({"sweep_file": str(sweep.path.resolve()), "id": sweep.sweep_id, "description": sweep.description,
                    "scenario": str(sweep.scenario), "scenario_sha256": sweep.scenario_sha256,
                    "axes": [{"keys": list(a.keys), "values": [list(v) for v in a.values]} for a in sweep.axes],
                    "seeds": list(sweep.seeds), "fleets": list(sweep.fleets), "duration_s": sweep.duration_s,
                    "outputs": {"logs": sweep.logs, "fcd": sweep.fcd}, "runs": [r.to_dict() for r in sweep.runs()]})


def write_results(sweep: Sweep, out_dir: Path) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """runs.csv, summary.csv, breakeven.csv, sweep.json and figures/ from the stored runs."""
    out_dir = Path(out_dir)
    mark_output_dir(out_dir)
    store = RunStore(out_dir)
    kpis = adapter.kpi_columns()
    runs = runs_frame(sweep, {r.key: store.read(r.key) for r in sweep.runs()}, kpis)
    summary = summary_frame(sweep, runs, kpis)
    breakeven = breakeven_frame(sweep, summary)
    _replace(out_dir / SWEEP_FILE, lambda p: p.write_text(plan_json(sweep)))
    _replace(out_dir / "runs.csv", lambda p: write_csv(runs, p))
    _replace(out_dir / "summary.csv", lambda p: write_csv(summary, p))
    _replace(out_dir / "breakeven.csv", lambda p: write_csv(breakeven, p))
    with atomic_output_dir(out_dir / "figures") as tmp:
        sweep_figures(tmp, sweep, runs, summary)
    return runs, summary, breakeven
