"""Figures of a terminal-operations run (matplotlib, Agg): they read the frames, never the loop."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from portsim.util.output import PNG_METADATA  # noqa: E402

COLOURS = {"dual": "C0", "single": "C1"}
BAR_METRICS = [("moves_per_hour", "quay crane moves/h"), ("teu_per_hour", "TEU/h"), ("qc_wait_per_move_s", "crane wait per move [s]"),
               ("agv_utilization", "AGV utilisation"), ("agv_cycle_time_s", "AGV cycle time [s]"),
               ("mean_lane_occupancy", "mean lane occupancy"), ("p95_lane_occupancy", "p95 lane occupancy"),
               ("road_area_m2s", "road area [m^2 s]")]


def kpi_bars(out_png: Path, comparison) -> None:
    fig, axes = plt.subplots(2, 4, figsize=(14, 6))
    table = comparison.set_index("metric")
    for ax, (metric, label) in zip(axes.ravel(), BAR_METRICS):
        vals = [table.loc[metric, "dual"], table.loc[metric, "single"]]
        ax.bar(["dual\n(small AGVs)", "single\n(15 m AGVs)"], vals, color=[COLOURS["dual"], COLOURS["single"]])
        ax.set_title(label, fontsize=10)
        for k, v in enumerate(vals):
            if np.isfinite(v):
                ax.text(k, v, f"{v:.3g}", ha="center", va="bottom", fontsize=9)
    fig.suptitle("KPIs per fleet, same job list")
    fig.tight_layout()
    fig.savefig(out_png, dpi=90, metadata=PNG_METADATA)
    plt.close(fig)


def occupancy_over_time(out_png: Path, runs, lane_lengths) -> None:
    from portsim.terminal.kpis import zone_series

    zones = ["overall", "apron", "yard"]
    fig, axes = plt.subplots(1, len(zones), figsize=(14, 4), sharey=True)
    for ax, zone in zip(axes, zones):
        for fleet, run in runs.items():
            zs = zone_series(run.lanes, lane_lengths)
            z = zs[zs.zone == zone]
            ax.plot(z.time_s, z.occupancy, color=COLOURS[fleet], label=fleet)
        ax.set(title=f"lane occupancy: {zone}", xlabel="t [s]")
        ax.legend()
    axes[0].set_ylabel("occupied length / lane length")
    fig.tight_layout()
    fig.savefig(out_png, dpi=90, metadata=PNG_METADATA)
    plt.close(fig)


def docking_histograms(out_png: Path, runs) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, approach in zip(axes, ("straight", "turning")):
        for fleet, run in runs.items():
            d = run.dockings[run.dockings.approach == approach]
            if len(d):
                ax.hist(d.pos_err_m * 1000.0, bins=20, alpha=0.6, color=COLOURS[fleet], label=f"{fleet} (n={len(d)})")
        ax.axvline(20.0, color="k", ls="--", lw=1, label="tolerance 20 mm")
        ax.set(title=f"docking position error, {approach} approach", xlabel="container centre error [mm]", ylabel="dockings")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out_png, dpi=90, metadata=PNG_METADATA)
    plt.close(fig)


def terminal_figures(out_dir: Path, runs, config, lane_lengths, comparison) -> None:
    from portsim.network.netmap import plot_network
    from portsim.terminal.kpis import mean_lane_occupancy

    if comparison is not None:
        kpi_bars(out_dir / "kpi_bars.png", comparison)
    occupancy_over_time(out_dir / "occupancy_by_zone.png", runs, lane_lengths)
    docking_histograms(out_dir / "docking_errors.png", runs)
    for fleet, run in runs.items():
        plot_network(config.net_file, list(config.points.values()), out_dir / f"occupancy_map_{fleet}.png",
                     lane_values=mean_lane_occupancy(run.lanes), title=f"mean lane occupancy, {fleet} fleet",
                     value_label="mean occupancy")
