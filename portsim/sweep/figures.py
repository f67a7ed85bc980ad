"""Sweep figures from summary.csv (and runs.csv for the cranes' gross rate): never in the loop.

* moves_per_hour.png: terminal moves/h against the x axis for each fleet, mean with the 95%
  band, the cranes' summed gross rate as a line, and the break-even points (hollow, with "?",
  where the fleets' intervals overlap next to the crossing);
* crane_waiting.png: crane waiting per move (s) and in total (h);
* lane_occupancy.png: length-weighted lane occupancy, mean and p95, overall;
* sizing.png (a sweep that moves a fleet's size): moves/h against each fleet's own AGVs with
  95% bands, the 90% / 95% targets of the cranes' gross rate as lines and each fleet's sizing
  point on them (its band's crossing as a bar); below, cost per move (the `[cost]` range from
  low to high) with the sizing points' costs.
With more axes than the x axis, one line per combination of the others.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from portsim.sweep.spec import FLEET_SIZE_X, Sweep
from portsim.sweep.summary import breakeven_frame, curves, other_keys
from portsim.util.output import PNG_METADATA
from portsim.util.plotstyle import FLEET_COLOURS, FLEET_NAMES

FLEET_STYLE = {f: (FLEET_COLOURS[f], FLEET_NAMES[f]) for f in FLEET_COLOURS}  # the same as `portsim run`'s figures
# readable names of sweep keys for an x axis without [figures] x_label
KEY_LABELS = {"fleets.single_agvs": "single 15 m AGVs", "fleets.small_agvs": "small AGVs",
              FLEET_SIZE_X: "AGVs in the fleet (each fleet its own sizes)",
              "workload.mix.40": "40 ft share of the jobs", "workload.mix.20": "20 ft share of the jobs",
              "workload.n_jobs": "jobs"}
LINESTYLES = ["-", "--", ":", "-."]
FIGURES = ("moves_per_hour.png", "crane_waiting.png", "lane_occupancy.png")
SIZING_FIGURE = "sizing.png"
SHARE_STYLES = {0.90: ":", 0.95: "-."}  # target lines; another share: dashed


def key_label(key: str) -> str:
    """`KEY_LABELS`, else the key's last part in words ("gross_rate_moves_per_h" -> "gross rate moves per h")."""
    return KEY_LABELS.get(key, key.rsplit(".", 1)[-1].replace("_", " "))


def x_label(sweep: Sweep) -> str:
    if sweep.x_label:
        return sweep.x_label
    if sweep.x_key == FLEET_SIZE_X:
        return key_label(FLEET_SIZE_X)
    axis = next(a for a in sweep.axes if sweep.x_key in a.keys)
    moving = [key_label(k) for k in axis.keys if k != sweep.x_key]
    return key_label(sweep.x_key) + (f" (with {', '.join(moving)})" if moving else "")


MAX_VALUE_TICKS = 12  # up to this many whole-number x values are ticked as they are


def integer_ticks(ax, x: np.ndarray) -> None:
    """Whole-number ticks on an axis of whole numbers (fleet sizes): no 12.5 AGVs; the sweep's
    own values when there are few of them."""
    from matplotlib.ticker import FixedLocator, MaxNLocator

    if x.size and np.all(np.isfinite(x)) and np.all(x == np.round(x)):
        values = sorted(set(x.tolist()))
        ax.xaxis.set_major_locator(FixedLocator(values) if len(values) <= MAX_VALUE_TICKS else MaxNLocator(integer=True))


def _x(values: pd.Series) -> tuple[np.ndarray, list | None]:
    """Numeric x, or positions and tick labels for a categorical axis."""
    try:
        return values.astype(float).to_numpy(), None  # (a nullable count's missing value: NaN)
    except (TypeError, ValueError):
        labels = list(dict.fromkeys(values.tolist()))
        return np.array([labels.index(v) for v in values], dtype=float), labels


def _plot_metric(ax, sweep: Sweep, summary: pd.DataFrame, metric: str, scale: float = 1.0, band: bool = True,
                 linestyle_offset: int = 0, label_suffix: str = "", x_key: str | None = None) -> None:
    x_key = sweep.x_key if x_key is None else x_key
    for gi, (values, g) in enumerate(curves(sweep, summary, metric, x_key).items()):
        group = ", ".join(f"{k} = {v}" for k, v in zip(other_keys(sweep, x_key), values))
        ls = LINESTYLES[(gi + linestyle_offset) % len(LINESTYLES)]
        for fleet in sweep.fleets:
            f = g[g.fleet == fleet]
            if f.empty:
                continue
            x, ticks = _x(f[x_key])
            color, name = FLEET_STYLE[fleet]
            label = name + label_suffix + (f" ({group})" if group else "")
            ax.plot(x, f["mean"].to_numpy(float) * scale, ls, marker="o", ms=4, color=color, label=label)
            if band:
                lo, hi = f["ci95_low"].to_numpy(float) * scale, f["ci95_high"].to_numpy(float) * scale
                ax.fill_between(x, lo, hi, color=color, alpha=0.2, linewidth=0)
            if ticks is not None:
                ax.set_xticks(range(len(ticks)), [str(t) for t in ticks])
    x_all, labels = _x(summary[summary.metric == metric][x_key])
    if labels is None:
        integer_ticks(ax, x_all)


def sweep_figures(out_dir: Path, sweep: Sweep, runs: pd.DataFrame, summary: pd.DataFrame,
                  sizing: pd.DataFrame | None = None) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    if sweep.x_key is None:
        return []
    xl = x_label(sweep)
    n_seeds = len(sweep.seeds)
    written = []

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    _plot_metric(ax, sweep, summary, "moves_per_hour")
    ok = runs[runs.status == "ok"]
    gross = ok.groupby(sweep.x_key, sort=True).gross_rate_moves_per_h.mean()
    if len(gross):
        gx, ticks = _x(pd.Series(gross.index))
        ax.plot(gx, gross.to_numpy(float), color="0.3", lw=1.2, ls="--", label="cranes' gross rate (never waiting)")
    for r in breakeven_frame(sweep, summary).itertuples():
        # filled: the intervals are apart on both sides of the crossing; hollow: within the noise
        ax.plot([r.x], [r.value], marker="X", ms=10, color="black", mfc="black" if r.separated else "none", zorder=5)
        ax.annotate(f"break-even {r.x:.3g}" + ("" if r.separated else "?"), (r.x, r.value), textcoords="offset points",
                    xytext=(6, -14), fontsize=8)
    ax.set_xlabel(xl)
    ax.set_ylabel("terminal moves per hour")
    ax.set_title(f"{sweep.sweep_id}: crane productivity, mean and 95% CI over {n_seeds} seed(s)", fontsize=10)
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    written.append(out_dir / FIGURES[0])
    fig.savefig(written[-1], dpi=120, metadata=PNG_METADATA)
    plt.close(fig)

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.2))
    _plot_metric(a1, sweep, summary, "qc_wait_per_move_s")
    a1.set_ylabel("crane waiting per move [s]")
    _plot_metric(a2, sweep, summary, "qc_wait_s", scale=1.0 / 3600.0)
    a2.set_ylabel("crane waiting, all cranes [h]")
    for a in (a1, a2):
        a.set_xlabel(xl)
        a.set_ylim(bottom=0)
        a.grid(alpha=0.3)
    a1.legend(fontsize=8)
    fig.suptitle(f"{sweep.sweep_id}: crane waiting (no carrier docked), mean and 95% CI", fontsize=10)
    fig.tight_layout()
    written.append(out_dir / FIGURES[1])
    fig.savefig(written[-1], dpi=120, metadata=PNG_METADATA)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    _plot_metric(ax, sweep, summary, "mean_occupied_length_share", label_suffix=", mean")
    _plot_metric(ax, sweep, summary, "p95_occupied_length_share", band=False, linestyle_offset=1, label_suffix=", p95")
    ax.set_xlabel(xl)
    ax.set_ylabel("occupied m / lane m (length-weighted)")
    ax.set_title(f"{sweep.sweep_id}: lane occupancy over the network (mean with 95% CI; p95 dashed)", fontsize=10)
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    written.append(out_dir / FIGURES[2])
    fig.savefig(written[-1], dpi=120, metadata=PNG_METADATA)
    plt.close(fig)
    if sizing is not None:
        path = sizing_figure(out_dir, sweep, runs, summary, sizing)
        if path is not None:
            written.insert(0, path)  # the figure a planner reads first
    return written


def _per_crane_axis(ax, runs: pd.DataFrame) -> None:
    """A top axis in AGVs per crane, when every run had the same number of cranes."""
    cranes = runs.cranes.dropna().unique()
    if len(cranes) == 1 and cranes[0] > 0:
        c = float(cranes[0])
        top = ax.secondary_xaxis("top", functions=(lambda v: v / c, lambda v: v * c))
        top.set_xlabel(f"AGVs per crane ({c:g} crane{'s' if c != 1 else ''})", fontsize=9)
        from matplotlib.ticker import MaxNLocator

        top.xaxis.set_major_locator(MaxNLocator(integer=True))


def sizing_figure(out_dir: Path, sweep: Sweep, runs: pd.DataFrame, summary: pd.DataFrame,
                  sizing: pd.DataFrame) -> Path | None:
    """sizing.png: what a planner reads (module docstring); None for a sweep that moves no fleet size."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not sweep.size_keys() or sizing.empty:
        return None
    fig = sizing_plot(sweep, runs, summary, sizing)
    path = Path(out_dir) / SIZING_FIGURE
    fig.savefig(path, dpi=120, metadata=PNG_METADATA)
    plt.close(fig)
    return path


def sizing_plot(sweep: Sweep, runs: pd.DataFrame, summary: pd.DataFrame, sizing: pd.DataFrame):
    """The figure of sizing.png (moves/h above, cost per move below), not yet saved."""
    import matplotlib.pyplot as plt

    ok = runs[runs.status == "ok"]
    fig, (ax, ac) = plt.subplots(2, 1, figsize=(8.0, 8.4), sharex=True, gridspec_kw={"height_ratios": [3, 2]})
    _plot_metric(ax, sweep, summary, "moves_per_hour", x_key=FLEET_SIZE_X)
    x_max = float(summary.fleet_size.max())
    for gross in sorted(set(np.round(ok.gross_rate_moves_per_h.dropna().to_numpy(float), 9))):
        ax.axhline(gross, color="0.3", lw=1.2, ls="--", label=f"cranes' gross rate {gross:g} moves/h (never waiting)")
        for share in sorted(set(sizing.share)):
            ax.axhline(share * gross, color="0.45", lw=1.0, ls=SHARE_STYLES.get(share, "--"),
                       label=f"{share:.0%} of it: {share * gross:.0f} moves/h")
    for r in sizing.itertuples(index=False):
        if not np.isfinite(r.agvs):  # not reached: no point to mark (sizing.csv says so)
            continue
        color = FLEET_STYLE[r.fleet][0]
        lo, hi = r.agvs_ci_low, r.agvs_ci_high
        if np.isfinite(lo):  # the band's crossing; open to the right when its lower edge never gets there
            ax.plot([lo, hi if np.isfinite(hi) else x_max], [r.target_moves_per_h] * 2, color=color, lw=4, alpha=0.45,
                    solid_capstyle="butt")
            if not np.isfinite(hi):
                ax.plot([x_max], [r.target_moves_per_h], marker=">", color=color, ms=7)
        if np.isfinite(r.agvs):
            ax.plot([r.agvs], [r.target_moves_per_h], marker="D", ms=7, color=color, mec="black", zorder=5)
            ax.annotate(f"{r.agvs:.1f}", (r.agvs, r.target_moves_per_h), textcoords="offset points", xytext=(4, 5),
                        fontsize=8, color=color)
    missed = [f"{FLEET_NAMES[f]} {', '.join(f'{v:.0%}' for v in g.share)}"
              for f, g in sizing[~np.isfinite(sizing.agvs.astype(float))].groupby("fleet", sort=False)]
    if missed:  # no diamond to look for: say so on the figure
        ax.text(0.01, 0.985, "not reached in the swept range: " + "; ".join(missed), transform=ax.transAxes,
                fontsize=8, va="top", bbox={"facecolor": "white", "edgecolor": "0.7", "alpha": 0.9})
    ax.set_ylabel("terminal moves per hour")
    mph = summary[summary.metric == "moves_per_hour"]
    top = np.nanmax([ok.gross_rate_moves_per_h.max(), mph["mean"].max()])
    ax.set_ylim(0, 1.15 * top if np.isfinite(top) else None)  # the curves and targets, not a 2-seed band's reach
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7.5, loc="lower right")
    ax.set_title(f"{sweep.sweep_id}: moves/h, mean and 95% band over {len(sweep.seeds)} seed(s); "
                 "diamonds: smallest fleet at the target (bar: its band)", fontsize=9)
    _per_crane_axis(ax, ok)

    for values, g in curves(sweep, summary, "cost_per_move_eur_low", FLEET_SIZE_X).items():
        high = curves(sweep, summary, "cost_per_move_eur_high", FLEET_SIZE_X)[values]
        for fleet in sweep.fleets:
            lo_f, hi_f = g[g.fleet == fleet], high[high.fleet == fleet]
            if lo_f.empty:
                continue
            color, name = FLEET_STYLE[fleet]
            x = lo_f.fleet_size.astype(float).to_numpy()
            ac.fill_between(x, lo_f["mean"].to_numpy(float), hi_f["mean"].to_numpy(float), color=color, alpha=0.15, lw=0)
            ac.plot(x, lo_f["mean"].to_numpy(float), "-", marker="o", ms=3, color=color, label=f"{name}: low - high")
            ac.plot(x, hi_f["mean"].to_numpy(float), "-", marker="o", ms=3, color=color)
    for r in sizing.itertuples(index=False):
        if np.isfinite(r.agvs):
            color = FLEET_STYLE[r.fleet][0]
            ac.plot([r.agvs, r.agvs], [r.cost_per_move_eur_low, r.cost_per_move_eur_high], color=color, lw=2)
            ac.plot([r.agvs] * 2, [r.cost_per_move_eur_low, r.cost_per_move_eur_high], "D", ms=5, color=color, mec="black")
    ac.set_ylabel("cost per move [EUR] ([cost] ranges)")
    ac.set_ylim(bottom=0)
    ac.set_xlabel(x_label(sweep) if sweep.x_key == FLEET_SIZE_X else key_label(FLEET_SIZE_X))
    ac.grid(alpha=0.3)
    ac.legend(fontsize=7.5)
    integer_ticks(ac, summary.fleet_size.dropna().to_numpy(float))
    fig.tight_layout()
    return fig
