"""A sweep's result files, rebuilt from the stored runs after every execution.

    <out>/sweep.json      the resolved plan: sweep file, scenario, axes, seeds, fleets, run keys
    <out>/runs.csv        one row per run (`summary.runs_frame`)
    <out>/summary.csv     per point, fleet and KPI: n, mean, std, 95% CI (`summary.summary_frame`)
    <out>/breakeven.csv   where the fleets' moves/h curves cross (header only if they do not)
    <out>/sizing.csv      per fleet, the smallest fleet reaching 90% / 95% of the cranes' gross rate (`sizing`)
    <out>/sizing.md       the sizing table and each fleet's curve as Markdown, for the README
    <out>/figures/        `figures.FIGURES`
    <out>/report.html     one page: the sweep's curves (mean and 95% CI per point and fleet) and figures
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
from portsim.sweep.sizing import sizing_frame, sizing_markdown
from portsim.sweep.spec import Sweep
from portsim.sweep.store import RunStore, to_json
from portsim.sweep.summary import breakeven_frame, other_keys, runs_frame, summary_frame
from portsim.util import report as rp
from portsim.util.output import atomic_output_dir, mark_output_dir, write_csv
from portsim.util.plotstyle import FLEET_NAMES


SWEEP_FILE = "sweep.json"
REPORT_METRICS = [("moves_per_hour", "crane moves per hour"), ("qc_wait_per_move_s", "crane wait per move [s]"),
                  ("energy_kwh_per_move", "energy per move [kWh]"), ("cost_per_move_eur_low", "cost per move, low [EUR]"),
                  ("cost_per_move_eur_high", "cost per move, high [EUR]"),
                  ("mean_occupied_length_share", "lane occupancy [occupied m / lane m]")]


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


def write_results(sweep: Sweep, out_dir: Path) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """runs.csv, summary.csv, breakeven.csv, sizing.csv / .md, sweep.json, figures/ and report.html
    from the stored runs. Returns (runs, summary, breakeven, sizing)."""
    out_dir = Path(out_dir)
    mark_output_dir(out_dir)
    store = RunStore(out_dir)
    kpis = adapter.kpi_columns()
    runs = runs_frame(sweep, {r.key: store.read(r.key) for r in sweep.runs()}, kpis)
    summary = summary_frame(sweep, runs, kpis)
    breakeven = breakeven_frame(sweep, summary)
    sizing = sizing_frame(sweep, runs, summary)
    _replace(out_dir / SWEEP_FILE, lambda p: p.write_text(plan_json(sweep)))
    _replace(out_dir / "runs.csv", lambda p: write_csv(runs, p))
    _replace(out_dir / "summary.csv", lambda p: write_csv(summary, p))
    _replace(out_dir / "breakeven.csv", lambda p: write_csv(breakeven, p))
    _replace(out_dir / "sizing.csv", lambda p: write_csv(sizing, p))
    _replace(out_dir / "sizing.md", lambda p: p.write_text(sizing_markdown(sweep, sizing, summary), encoding="utf-8"))
    with atomic_output_dir(out_dir / "figures") as tmp:
        names = [p.name for p in sweep_figures(tmp, sweep, runs, summary, sizing)]
    html = sweep_report_html(sweep, summary, breakeven, [out_dir / "figures" / n for n in names], sizing)
    _replace(out_dir / "report.html", lambda p: p.write_text(html, encoding="utf-8"))
    return runs, summary, breakeven, sizing


def curve_table(sweep: Sweep, summary: pd.DataFrame, metric: str) -> pd.DataFrame:
    """One row per point: the axis values, then per fleet the mean and its 95% interval (with
    [sizes]: the fleet, its AGVs and the other axes' values, then the mean and interval)."""
    s = summary[summary.metric == metric]
    rows = []
    if sweep.sized:
        for r in s.itertuples(index=False):
            d = dict(zip(s.columns, r))
            rows.append({"fleet": FLEET_NAMES[d["fleet"]], "AGVs": d["fleet_size"],
                         **{k: d[k] for k in other_keys(sweep)}, "mean": float(d["mean"]),
                         "95% CI": f"{rp.fmt(float(d['ci95_low']))} - {rp.fmt(float(d['ci95_high']))}"
                         if pd.notna(d["ci95_low"]) else "", "n": int(d["n"])})
        return pd.DataFrame(rows)
    for point, g in s.groupby("point", sort=True):
        row = {k: g[k].iloc[0] for k in sweep.axis_keys}
        for fleet in sweep.fleets:
            f = g[g.fleet == fleet]
            if len(f):
                r = f.iloc[0]
                row[f"{FLEET_NAMES[fleet]}: mean"] = float(r["mean"])
                row[f"{FLEET_NAMES[fleet]}: 95% CI"] = (f"{rp.fmt(float(r.ci95_low))} - {rp.fmt(float(r.ci95_high))}"
                                                       if pd.notna(r.ci95_low) else "")
                row[f"{FLEET_NAMES[fleet]}: n"] = int(r.n)
        rows.append(row)
    return pd.DataFrame(rows)


def sizing_table(sizing: pd.DataFrame) -> pd.DataFrame:
    """sizing.csv as a page reads it: one row per fleet and target."""
    rows = []
    for r in sizing.itertuples(index=False):
        d = dict(zip(sizing.columns, r))
        rows.append({**{k: d[k] for k in sizing.columns[:list(sizing.columns).index("fleet")]},
                     "fleet": FLEET_NAMES[d["fleet"]], "target": f"{d['share']:.0%} of {rp.fmt(d['gross_rate_moves_per_h'])}",
                     "target [moves/h]": d["target_moves_per_h"], "AGVs": d["agvs"], "AGVs, band low": d["agvs_ci_low"],
                     "AGVs, band high": d["agvs_ci_high"], "AGVs per crane": d["agvs_per_crane"],
                     "energy per move [kWh]": d["energy_kwh_per_move"], "cost per move, low [EUR]": d["cost_per_move_eur_low"],
                     "cost per move, high [EUR]": d["cost_per_move_eur_high"], "note": d["note"]})
    return pd.DataFrame(rows)


def sweep_report_html(sweep: Sweep, summary: pd.DataFrame, breakeven: pd.DataFrame, figures: list[Path],
                      sizing: pd.DataFrame | None = None) -> str:
    blocks = [rp.paragraph(f"{sweep.description} ({len(sweep.seeds)} seeds, {sweep.duration_s:g} s per run; "
                           "95% t intervals of the mean, clipped at 0).")]
    if sizing is not None and len(sizing):
        blocks += [rp.heading("sizing: the smallest fleet reaching 90% / 95% of the cranes' gross rate"),
                   rp.paragraph("The cranes' gross rate is what they would do if they never waited for an AGV. AGVs "
                                "are interpolated between swept sizes where the mean curve first reaches the target; "
                                "the band's ends where its upper and lower edges do; energy and cost per move are "
                                "the mean curves there (low / high: the [cost] ranges)."),
                   rp.table(sizing_table(sizing))]
    for metric, label in REPORT_METRICS:
        blocks += [rp.heading(label), rp.table(curve_table(sweep, summary, metric))]
    if len(breakeven):
        blocks += [rp.heading("break-even points"), rp.table(breakeven)]
    blocks += [rp.heading("Figures"), *[rp.figure(p, p.stem.replace("_", " ")) for p in figures]]
    return rp.page(f"portsim sweep {sweep.sweep_id}", blocks)
