"""runs.csv, summary.csv and the break-even points of a sweep (pure pandas / scipy).

* runs.csv: one row per run (point, seed, fleet): the axis values (empty where a [sizes] point
  does not set the key: the other fleet's size), seed, fleet, fleet size, status, error, every
  KPI of comparison.csv, the cranes' summed gross rate and their number, then wall time, worker
  and worker memory (the only columns that differ between two executions).
* summary.csv: per point, fleet run there and KPI, with the fleet's size (AGVs), over the runs
  that finished with a finite value: n, mean, std (ddof = 1) and the 95% confidence interval of
  the mean from Student's t,
  mean -+ t(0.975, n - 1) std / sqrt(n) (empty for n < 2), its low end clipped at 0: every KPI
  of comparison.csv is a count, rate, time, share, length, energy or cost, none below 0 (with 2
  seeds the t interval reached below 0 moves/h); n_failed counts the point's failed runs of that
  fleet.
* break-even: where the two fleets' mean curves of a KPI against the x axis cross, by linear
  interpolation between neighbouring points with opposite signs of dual - single; `separated`
  when at both those points the fleets' 95% intervals are disjoint (else the crossing may be
  noise: more seeds or longer runs decide it). Only where both fleets share the x axis: a
  [sizes] sweep puts each fleet on its own sizes, so its fleets meet at no common x.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import pandas as pd

from portsim.sweep import adapter
from portsim.sweep.spec import FLEET_SIZE_X, Sweep

TAIL_COLUMNS = ["wall_time_s", "worker", "rss_mb"]  # differ between executions of one sweep
SUMMARY_STATS = ["n", "n_failed", "mean", "std", "ci95_low", "ci95_high"]
BREAKEVEN_COLUMNS = ["metric", "x", "value", "ahead_below", "separated"]


def runs_frame(sweep: Sweep, records: dict[str, dict | None], kpis: Sequence[tuple[str, str]]) -> pd.DataFrame:
    """One row per run of `sweep` in plan order, from the stored records ({key: run.json})."""
    names = [m for m, _ in kpis]
    points = sweep.points()
    rows = []
    for run in sweep.runs():
        rec = records.get(run.key) or {"status": "missing", "error": "no result stored", "metrics": {}}
        metrics = rec.get("metrics") or {}
        row = {"point": run.point, **points[run.point], "seed": run.seed, "fleet": run.fleet,
               "fleet_size": rec.get("fleet_size"), "status": rec["status"], "error": rec.get("error", "")}
        row.update({m: metrics.get(m) for m in names})
        row["gross_rate_moves_per_h"] = rec.get("gross_rate_moves_per_h")
        row["cranes"] = rec.get("cranes")
        row.update({c: rec.get(c) for c in TAIL_COLUMNS})
        rows.append(row)
    cols = ["point", *sweep.axis_keys, "seed", "fleet", "fleet_size", "status", "error", *names, "gross_rate_moves_per_h",
            "cranes", *TAIL_COLUMNS]
    frame = pd.DataFrame(rows, columns=cols)
    for c in [*names, "gross_rate_moves_per_h", "wall_time_s", "rss_mb"]:
        frame[c] = pd.to_numeric(frame[c], errors="coerce").astype(float)
    for c in ["fleet_size", "cranes", *sweep.size_keys()]:  # counts; empty where not known (a failed run) or not set
        frame[c] = pd.to_numeric(frame[c], errors="coerce").astype("Int64")
    return frame


def mean_ci(values: np.ndarray, level: float = 0.95) -> tuple[int, float, float, float, float]:
    """(n, mean, std, low, high): Student's t interval of the mean; NaN where n is too small."""
    from scipy import stats

    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    n = int(v.size)
    if n == 0:
        return 0, math.nan, math.nan, math.nan, math.nan
    mean = float(v.mean())
    if n < 2:
        return n, mean, math.nan, math.nan, math.nan
    std = float(v.std(ddof=1))
    half = float(stats.t.ppf(0.5 + level / 2.0, n - 1)) * std / math.sqrt(n)
    return n, mean, std, mean - half, mean + half


def _fleet_size(point: dict, fleet: str, g: pd.DataFrame):
    """AGVs of `fleet` at a point: what its runs reported, else the point's override (all failed)."""
    sizes = g["fleet_size"].dropna()
    if len(sizes):
        return int(sizes.iloc[0])
    return point.get(adapter.SIZE_KEYS[fleet])


def summary_frame(sweep: Sweep, runs: pd.DataFrame, kpis: Sequence[tuple[str, str]]) -> pd.DataFrame:
    rows = []
    for point, (overrides, fleets) in enumerate(zip(sweep.points(), sweep.point_fleets())):
        for fleet in fleets:
            g = runs[(runs.point == point) & (runs.fleet == fleet)]
            ok = g[g.status == "ok"]
            n_failed = int((g.status != "ok").sum())
            size = _fleet_size(overrides, fleet, g)
            for metric, unit in kpis:
                n, mean, std, lo, hi = mean_ci(ok[metric].to_numpy())
                lo = max(lo, 0.0) if math.isfinite(lo) else lo  # no KPI is negative
                rows.append({"point": point, **overrides, "fleet": fleet, "fleet_size": size, "metric": metric,
                             "unit": unit, "n": n, "n_failed": n_failed, "mean": mean, "std": std, "ci95_low": lo,
                             "ci95_high": hi})
    frame = pd.DataFrame(rows, columns=["point", *sweep.axis_keys, "fleet", "fleet_size", "metric", "unit", *SUMMARY_STATS])
    for c in ["fleet_size", *sweep.size_keys()]:
        frame[c] = pd.to_numeric(frame[c], errors="coerce").astype("Int64")
    return frame


def other_keys(sweep: Sweep, x_key: str | None = None) -> list[str]:
    """The keys of the axes other than the x axis (keys moving with x are not others). Against
    `fleet_size` ([sizes], or the sizing answer of any sweep) the fleets' size axes are x."""
    x_key = sweep.x_key if x_key is None else x_key
    if x_key == FLEET_SIZE_X:
        sizes = set(sweep.size_keys())
        return [k for a in sweep.axes if a.fleet is None and not sizes & set(a.keys) for k in a.keys]
    return [k for a in sweep.axes if x_key not in a.keys for k in a.keys]


def curves(sweep: Sweep, summary: pd.DataFrame, metric: str, x_key: str | None = None) -> dict[tuple, pd.DataFrame]:
    """{other axes' values: rows of `metric` (x = `x_key`, default the sweep's), sorted by x, per fleet}."""
    x_key = sweep.x_key if x_key is None else x_key
    others = other_keys(sweep, x_key)
    s = summary[summary.metric == metric]
    if not others:
        return {(): s.sort_values([x_key, "fleet"], kind="stable")} if x_key else {(): s}
    out = {}
    for values, g in s.groupby(others, sort=False):
        out[values if isinstance(values, tuple) else (values,)] = g.sort_values([x_key, "fleet"], kind="stable")
    return out


def crossings(x: np.ndarray, dual: np.ndarray, single: np.ndarray) -> list[tuple[float, float, str, int, int]]:
    """(x, value, the fleet ahead below x, i, j) where dual - single changes sign between the
    points i and j (linear interpolation; a point with a missing mean in between breaks the curve)."""
    d = dual - single
    out = []
    # points where one fleet is strictly ahead; the curves cross between two of them with
    # opposite leaders (at a point in between where they are equal, or by interpolation)
    ahead = [i for i in range(len(x)) if np.isfinite(d[i]) and d[i] != 0.0]
    for i, j in zip(ahead, ahead[1:]):
        a, b = d[i], d[j]
        if a * b > 0:
            continue
        leader = "dual" if a > 0 else "single"
        equal = [k for k in range(i + 1, j) if d[k] == 0.0]
        if equal:
            out.append((float(x[equal[0]]), float(single[equal[0]]), leader, i, j))
        elif j == i + 1:
            f = a / (a - b)
            out.append((float(x[i] + f * (x[j] - x[i])), float(single[i] + f * (single[j] - single[i])), leader, i, j))
    return out


def breakeven_frame(sweep: Sweep, summary: pd.DataFrame, metric: str = "moves_per_hour") -> pd.DataFrame:
    """Where the dual and single mean curves of `metric` cross against the x axis."""
    others = other_keys(sweep)
    cols = [*others, *BREAKEVEN_COLUMNS]
    if sweep.x_key is None or sweep.sized or set(sweep.fleets) != {"dual", "single"}:
        return pd.DataFrame(columns=cols)
    rows = []
    for values, g in curves(sweep, summary, metric).items():
        wide = {c: g.pivot_table(index=sweep.x_key, columns="fleet", values=c, dropna=False, sort=True)
                for c in ("mean", "ci95_low", "ci95_high")}
        try:
            x = wide["mean"].index.to_numpy(dtype=float)
        except (TypeError, ValueError):
            return pd.DataFrame(columns=cols)  # a categorical x axis has no crossing point
        col = {c: {f: w[f].to_numpy(float) for f in ("dual", "single")} for c, w in wide.items()}

        def disjoint(k: int) -> bool:
            lo, hi = col["ci95_low"], col["ci95_high"]
            return bool(hi["dual"][k] < lo["single"][k] or hi["single"][k] < lo["dual"][k])

        for xs, value, ahead, i, j in crossings(x, col["mean"]["dual"], col["mean"]["single"]):
            rows.append({**dict(zip(others, values)), "metric": metric, "x": xs, "value": value, "ahead_below": ahead,
                         "separated": disjoint(i) and disjoint(j)})
    return pd.DataFrame(rows, columns=cols)
