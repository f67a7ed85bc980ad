"""Figures of a terminal-operations run (matplotlib, Agg): they read the frames, never the loop."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from portsim.util.output import PNG_METADATA  # noqa: E402
from portsim.util.plotstyle import FLEET_COLOURS, FLEET_NAMES  # noqa: E402

MAP_SCALE_MIN_LANE_M = 15.0  # [m] lanes shorter than the longest AGV read "touched", not "full": left out of the scale
BAR_METRICS = [("moves_per_hour", "quay crane moves/h"), ("teu_per_hour", "TEU/h"), ("qc_wait_per_move_s", "crane wait per move [s]"),
               ("agv_utilization", "AGV utilisation"), ("agv_cycle_time_s", "AGV cycle time [s]"),
               ("mean_occupied_length_share", "mean occupied length share"),
               ("p95_occupied_length_share", "p95 occupied length share"),
               ("road_area_m2s", "road area [m^2 s]")]


def kpi_bars(out_png: Path, comparison) -> None:
    fig, axes = plt.subplots(2, 4, figsize=(14, 6))
    table = comparison.set_index("metric")
    for ax, (metric, label) in zip(axes.ravel(), BAR_METRICS):
        vals = [table.loc[metric, "dual"], table.loc[metric, "single"]]
        ax.bar(["small AGVs", "15 m AGVs"], vals, color=[FLEET_COLOURS["dual"], FLEET_COLOURS["single"]])
        ax.set_title(label, fontsize=10)
        for k, v in enumerate(vals):
            if np.isfinite(v):
                ax.text(k, v, f"{v:.3g}", ha="center", va="bottom", fontsize=9)
    fig.suptitle("KPIs per fleet, same job list")
    fig.tight_layout()
    fig.savefig(out_png, dpi=90, metadata=PNG_METADATA)
    plt.close(fig)


def occupancy_over_time(out_png: Path, runs, net) -> None:
    """Occupied length share over time, overall and per zone of the network, both fleets."""
    from portsim.network.zones import network_lanes, zone_names
    from portsim.terminal.kpis import zone_series

    lane_lengths, lane_zone = network_lanes(net)
    zones = ["overall", *zone_names(lane_zone)]
    fig, axes = plt.subplots(1, len(zones), figsize=(3.6 * len(zones) + 1, 4), sharey=True, squeeze=False)
    series = {fleet: zone_series(run.lanes, lane_lengths, lane_zone) for fleet, run in runs.items()}  # once, not per zone
    for ax, zone in zip(axes[0], zones):
        for fleet, zs in series.items():
            z = zs[zs.zone == zone]
            ax.plot(z.time_s, z.occupancy, color=FLEET_COLOURS[fleet], label=FLEET_NAMES[fleet])
        ax.set(title=f"{zone}", xlabel="t [s]")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylim(bottom=0)  # once, after every curve: the shared top fits them all
    axes[0][0].set_ylabel("occupied m / lane m (length-weighted)")
    axes[0][0].legend(fontsize=8)
    fig.suptitle("lane occupancy by zone (each lane capped at full)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out_png, dpi=90, metadata=PNG_METADATA)
    plt.close(fig)


def map_value_range(lane_means: dict[str, dict[str, float]], lane_lengths: dict[str, float]) -> tuple[float, float]:
    """One colour scale for every fleet's map: 0 to the largest lane mean over all fleets among
    lanes at least `MAP_SCALE_MIN_LANE_M` long (shorter ones read above it take the top colour)."""
    top = max((v for means in lane_means.values() for lane, v in means.items()
               if lane_lengths.get(lane, 0.0) >= MAP_SCALE_MIN_LANE_M), default=0.0)
    return 0.0, (top if top > 0 else 1.0)


def docking_histograms(out_png: Path, runs) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, approach in zip(axes, ("straight", "turning")):
        for fleet, run in runs.items():
            d = run.dockings[run.dockings.approach == approach]
            if len(d):
                ax.hist(d.pos_err_m * 1000.0, bins=20, alpha=0.6, color=FLEET_COLOURS[fleet],
                        label=f"{FLEET_NAMES[fleet]} (n={len(d)})")
        ax.axvline(20.0, color="k", ls="--", lw=1, label="tolerance 20 mm")
        ax.set(title=f"docking position error, {approach} approach", xlabel="container centre error [mm]", ylabel="dockings")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out_png, dpi=90, metadata=PNG_METADATA)
    plt.close(fig)


LOST_CAUSES_EXCLUDED = ("idle", "handover")  # not lost: no work, and the handover a move costs


def place_xy(net, points, place: str, place_id: str) -> tuple[float, float]:
    """Where a wait's place is drawn [m]: a junction's node, a spot's point, a lane's (a buffer
    stretch's) middle."""
    if place == "junction":
        return net.getNode(place_id).getCoord()[:2]
    if place in ("crane_spot", "block_spot"):
        return points[place_id].x_m, points[place_id].y_m
    shape = net.getEdge(place_id).getLane(0).getShape()
    from sumolib import geomhelper

    return geomhelper.positionAtShapeOffset(shape, geomhelper.polyLength(shape) / 2.0)[:2]


def waits_map(out_png: Path, runs, config, net) -> None:
    """One panel per fleet: the terminal's lanes, and a dot per place where its AGVs stood or
    crawled (waits.csv, every cause but idle and the handover itself), coloured and sized by the
    seconds lost there on one colour scale for both fleets."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize

    per_fleet = {}
    for fleet, run in runs.items():
        w = run.waits[~run.waits.cause.isin(LOST_CAUSES_EXCLUDED)]
        per_fleet[fleet] = w.groupby(["place", "place_id"], sort=True).total_s.sum()
    vmax = max([float(v.max()) for v in per_fleet.values() if len(v)] + [1.0])
    norm = Normalize(0.0, vmax)
    lane_lines = [[p[:2] for p in lane.getShape()] for edge in net.getEdges(withInternal=False) for lane in edge.getLanes()]
    fig, axes = plt.subplots(len(runs), 1, figsize=(12, 5 * len(runs)), squeeze=False)
    sc = None
    for ax, (fleet, totals) in zip(axes[:, 0], per_fleet.items()):
        ax.add_collection(LineCollection(lane_lines, colors="0.8", linewidths=1.0, zorder=1, capstyle="projecting",
                                         joinstyle="round"))  # one artist, drawn as a Line2D per lane was
        if len(totals):
            xy = np.array([place_xy(net, config.points, pl, pid) for pl, pid in totals.index])
            v = totals.to_numpy()
            order = np.argsort(v)  # the largest drawn last, on top
            sc = ax.scatter(xy[order, 0], xy[order, 1], c=v[order], s=20.0 + 400.0 * np.sqrt(v[order] / vmax),
                            cmap="magma_r", norm=norm, edgecolors="k", linewidths=0.4, zorder=3)
            for k in order[-5:]:  # the five worst places named
                ax.annotate(totals.index[k][1], xy[k], xytext=(4, 4), textcoords="offset points", fontsize=7, zorder=4)
        ax.set_aspect("equal")
        ax.set(title=f"{fleet} fleet: {float(totals.sum()):.0f} AGV-s lost below 0.5 m/s (idle and handover left out)",
               xlabel="x [m]", ylabel="y [m]")
    if sc is not None:
        fig.colorbar(sc, ax=axes[:, 0].tolist(), label="AGV-seconds at the place (both fleets one scale)", shrink=0.8)
    fig.savefig(out_png, dpi=90, metadata=PNG_METADATA)
    plt.close(fig)


def terminal_figures(out_dir: Path, runs, config, net, comparison) -> list[Path]:
    """Every figure of a run into `out_dir`; returns their paths (the report shows them)."""
    return comparison_figures(out_dir, runs, net, comparison) + run_figures(out_dir, runs, config, net)


def comparison_figures(out_dir: Path, runs, net, comparison) -> list[Path]:
    """The KPI bars (from the comparison, when both fleets ran) and occupancy over time."""
    written = []
    if comparison is not None:
        kpi_bars(out_dir / "kpi_bars.png", comparison)
        written.append(out_dir / "kpi_bars.png")
    occupancy_over_time(out_dir / "occupancy_by_zone.png", runs, net)
    return written + [out_dir / "occupancy_by_zone.png"]


def run_figures(out_dir: Path, runs, config, net) -> list[Path]:
    """The figures that read the runs alone, not their KPIs: docking errors, the waits map and
    the occupancy maps (so they can be drawn while the KPIs are computed, `terminal.run`)."""
    from portsim.network.netmap import plot_networks
    from portsim.network.zones import network_lanes
    from portsim.terminal.kpis import mean_lane_occupancy

    docking_histograms(out_dir / "docking_errors.png", runs)
    written = [out_dir / "docking_errors.png"]
    if all(run.waits is not None for run in runs.values()):
        waits_map(out_dir / "waits_map.png", runs, config, net)
        written.append(out_dir / "waits_map.png")
    means = {fleet: mean_lane_occupancy(run.lanes) for fleet, run in runs.items()}
    scale = map_value_range(means, network_lanes(net)[0])
    maps = [(out_dir / f"occupancy_map_{fleet}.png", means[fleet],
             f"mean lane occupancy, {FLEET_NAMES[fleet]} (one scale for both fleets)") for fleet in runs]
    return written + plot_networks(config.net_file, list(config.points.values()), maps,
                                   value_label="mean occupied m / lane m", value_range=scale, net=net)
