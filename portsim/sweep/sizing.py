"""The sizing answer: per fleet, the smallest fleet reaching a share of the cranes' rate (pure pandas).

The cranes' rate is their summed gross rate (runs.csv's `gross_rate_moves_per_h`): what the
cranes would do if they never waited for an AGV. Per fleet (and per combination of the axes
other than the fleets' sizes) and per share in `SHARES`, with target = share x gross rate:

* `agvs`: where the mean moves/h curve against the fleet's size first reaches the target, linear
  between neighbouring swept sizes; the smallest swept size when the curve starts there (note
  `BELOW`); empty when it never gets there (`NOT_REACHED`, with the curve's best);
* `agvs_ci_low`, `agvs_ci_high`: the same for the 95% band's upper and lower edge (the upper
  edge reaches the target first): between them the band holds the target; an edge that never
  reaches it leaves its end empty; one seed gives no band (`NO_BAND`);
* `agvs_per_crane`: `agvs` over the number of cranes;
* `energy_kwh_per_move`, `cost_per_move_eur_low` / `_high`: those KPIs' mean curves at `agvs`,
  linear between the same neighbours; low / high bracket what the `[cost]` ranges allow (not a
  confidence interval).

Sizes whose value is not finite (every run failed; fewer than 2 runs for an edge) are left out
of a curve. A sweep that moves no fleet size (`mix`) has no sizing answer (header only).
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from portsim.sweep.spec import FLEET_SIZE_X, Sweep
from portsim.sweep.summary import curves, other_keys
from portsim.util.plotstyle import FLEET_NAMES

SHARES = (0.90, 0.95)  # of the cranes' summed gross rate
BELOW = "reached at the smallest swept size (smaller not swept)"
NOT_REACHED = "not reached in the swept range"
NO_BAND = "one seed: no band"
AT_SIZING = ("energy_kwh_per_move", "cost_per_move_eur_low", "cost_per_move_eur_high")
SIZING_COLUMNS = ["fleet", "share", "gross_rate_moves_per_h", "target_moves_per_h", "agvs", "agvs_ci_low",
                  "agvs_ci_high", "agvs_per_crane", *AT_SIZING, "note"]


def _sorted_finite(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    keep = np.isfinite(x) & np.isfinite(y)
    order = np.argsort(x[keep], kind="stable")
    return x[keep][order], y[keep][order]


def first_reach(x: np.ndarray, y: np.ndarray, target: float) -> tuple[float, str]:
    """(x, how): the smallest x at which the curve y(x), linear between its points, reaches
    `target`; how is "" (interpolated), `BELOW` (its first point is there: x[0]) or
    `NOT_REACHED` (x is NaN)."""
    x, y = _sorted_finite(x, y)
    above = np.flatnonzero(y >= target)
    if not above.size:
        return math.nan, NOT_REACHED
    i = int(above[0])
    if i == 0:
        return float(x[0]), BELOW
    return float(x[i - 1] + (target - y[i - 1]) / (y[i] - y[i - 1]) * (x[i] - x[i - 1])), ""


def value_at(x: np.ndarray, y: np.ndarray, at: float) -> float:
    """y(at), linear between the curve's points; NaN outside them."""
    x, y = _sorted_finite(x, y)
    if not (x.size and math.isfinite(at) and x[0] <= at <= x[-1]):
        return math.nan
    return float(np.interp(at, x, y))


def _one(x: np.ndarray, rows: pd.DataFrame, target: float, at_curves: dict[str, tuple[np.ndarray, np.ndarray]]) -> dict:
    mean, lo, hi = (rows[c].to_numpy(float) for c in ("mean", "ci95_low", "ci95_high"))
    agvs, how = first_reach(x, mean, target)
    notes = [how] if how else []
    if how == NOT_REACHED:
        xs, ys = _sorted_finite(x, mean)
        if ys.size:
            k = int(np.argmax(ys))
            notes[-1] += f" (best mean {ys[k]:.1f} moves/h at {xs[k]:g} AGVs)"
    if np.isfinite(lo).any():
        ci_low, how_up = first_reach(x, hi, target)
        ci_high, how_down = first_reach(x, lo, target)
        if how_down == NOT_REACHED and how != NOT_REACHED:
            notes.append("the band's lower edge " + NOT_REACHED)
        if how_up == BELOW and how != BELOW:
            notes.append("the band's upper edge " + BELOW)
    else:
        ci_low = ci_high = math.nan
        notes.append(NO_BAND)
    out = {"agvs": agvs, "agvs_ci_low": ci_low, "agvs_ci_high": ci_high, "note": "; ".join(notes)}
    out.update({m: value_at(*xy, agvs) for m, xy in at_curves.items()})
    return out


def sizing_frame(sweep: Sweep, runs: pd.DataFrame, summary: pd.DataFrame, shares=SHARES) -> pd.DataFrame:
    """One row per combination of the other axes, fleet and share (`SIZING_COLUMNS`)."""
    others = other_keys(sweep, FLEET_SIZE_X)
    cols = [*others, *SIZING_COLUMNS]
    if not sweep.size_keys():
        return pd.DataFrame(columns=cols)
    ok = runs[runs.status == "ok"]
    by_metric = {m: summary[summary.metric == m] for m in AT_SIZING}
    rows = []
    for values, g in curves(sweep, summary, "moves_per_hour", FLEET_SIZE_X).items():
        for fleet in sweep.fleets:
            f = g[g.fleet == fleet]
            r = ok[ok.point.isin(set(f.point)) & (ok.fleet == fleet)]
            if f.empty or r.empty:
                continue
            x = f.fleet_size.astype(float).to_numpy()  # a size no run reported (all failed, not set): NaN
            at = {}
            for m, s in by_metric.items():
                s = s[s.point.isin(set(f.point)) & (s.fleet == fleet)]
                at[m] = (s.fleet_size.astype(float).to_numpy(), s["mean"].to_numpy(float))
            gross = float(r.gross_rate_moves_per_h.mean())
            cranes = r.cranes.dropna().unique()
            for share in shares:
                one = _one(x, f, share * gross, at)
                rows.append({**dict(zip(others, values)), "fleet": fleet, "share": share, "gross_rate_moves_per_h": gross,
                             "target_moves_per_h": share * gross, **one,
                             "agvs_per_crane": one["agvs"] / float(cranes[0]) if len(cranes) == 1 else math.nan})
    return pd.DataFrame(rows, columns=cols)


def _num(v: float, digits: int) -> str:
    return f"{v:.{digits}f}" if isinstance(v, (int, float)) and math.isfinite(v) else "-"


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def _range(lo: float, hi: float, digits: int) -> str:
    return f"{_num(lo, digits)} - {_num(hi, digits)}" if _finite(lo) or _finite(hi) else "-"


def _agvs_cell(d: dict) -> str:
    """"2.4 (2.1 - 2.7)"; an edge that never reaches the target: "not reached"."""
    lo, hi = d["agvs_ci_low"], d["agvs_ci_high"]
    band = "" if not _finite(lo) else f" ({_num(lo, 1)} - {_num(hi, 1) if _finite(hi) else 'not reached'})"
    if not _finite(d["agvs"]):
        return "not reached" + (f" (band from {_num(lo, 1)})" if _finite(lo) else "")
    return _num(d["agvs"], 1) + band


def sizing_markdown(sweep: Sweep, sizing: pd.DataFrame, summary: pd.DataFrame) -> str:
    """The README's tables from a sweep's output: the sizing answer and each fleet's curve."""
    others = other_keys(sweep, FLEET_SIZE_X)
    lines = [f"{sweep.sweep_id}: {len(sweep.seeds)} seeds, {sweep.duration_s or 0:g} s per run; "
             "AGVs interpolated between swept sizes, 95% band of the mean in brackets.", ""]
    head = [*others, "fleet", "target", "AGVs (95% band)", "AGVs per crane", "energy per move [kWh]",
            "cost per move [EUR], low - high", "note"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in sizing.itertuples(index=False):
        d = dict(zip(sizing.columns, r))
        cells = [*(str(d[k]) for k in others), FLEET_NAMES[d["fleet"]],
                 f"{d['share']:.0%} of {d['gross_rate_moves_per_h']:.0f} = {d['target_moves_per_h']:.0f} moves/h",
                 _agvs_cell(d), _num(d["agvs_per_crane"], 1), _num(d["energy_kwh_per_move"], 2),
                 _range(d["cost_per_move_eur_low"], d["cost_per_move_eur_high"], 2), d["note"] or ""]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "| " + " | ".join([*others, "fleet", "AGVs", "moves/h (95% CI)", "energy per move [kWh]",
                                      "cost per move [EUR], low - high"]) + " |", "|" + "---|" * (len(others) + 5)]
    s = summary.set_index(["point", "fleet", "metric"])
    mph = summary[summary.metric == "moves_per_hour"].sort_values(["fleet", *others, "fleet_size"], kind="stable")
    for r in mph.itertuples(index=False):
        d = dict(zip(mph.columns, r))
        key = (d["point"], d["fleet"])
        cells = [*(str(d[k]) for k in others), FLEET_NAMES[d["fleet"]], str(d["fleet_size"]),
                 _num(d["mean"], 1) + (f" ({_range(d['ci95_low'], d['ci95_high'], 1)})" if _finite(d["ci95_low"]) else ""),
                 _num(s.loc[(*key, "energy_kwh_per_move"), "mean"], 2),
                 _range(s.loc[(*key, "cost_per_move_eur_low"), "mean"], s.loc[(*key, "cost_per_move_eur_high"), "mean"], 2)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
