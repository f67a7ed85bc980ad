"""Network maps with matplotlib (Agg, files only): lanes as lane-width polygons, junction
shapes, handover points, optional per-lane values (e.g. mean occupancy) as colours."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

from portsim.network.net import HandoverPoint, load_net
from portsim.util.output import PNG_METADATA

POINT_STYLE = {"crane": ("s", "tab:blue"), "block": ("^", "tab:green"), "parking": ("o", "tab:orange")}
# legend label per kind; crane and block entries are always drawn, others only when present
POINT_LABEL = {"crane": "crane handover point", "block": "block handover point", "parking": "parking spot"}


def lane_polygon(shape: list[tuple[float, float]], width_m: float) -> list[tuple[float, float]]:
    """Outline of a lane: its centre polyline offset by +-width/2 (mitred at the vertices)."""
    half_m = 0.5 * width_m
    normals = []
    for (x0, y0), (x1, y1) in zip(shape[:-1], shape[1:]):
        seg_m = math.hypot(x1 - x0, y1 - y0) or 1.0
        normals.append((-(y1 - y0) / seg_m, (x1 - x0) / seg_m))
    if not normals:
        return []
    left, right = [], []
    for k, (x, y) in enumerate(shape):
        n_prev = normals[max(k - 1, 0)]
        n_next = normals[min(k, len(normals) - 1)]
        nx, ny = n_prev[0] + n_next[0], n_prev[1] + n_next[1]
        norm = math.hypot(nx, ny)
        if norm < 1e-9:  # reversal: use the incoming normal
            nx, ny, scale = n_prev[0], n_prev[1], half_m
        else:
            nx, ny = nx / norm, ny / norm
            cos_half = max(nx * n_next[0] + ny * n_next[1], 0.25)  # cap the mitre at sharp corners
            scale = half_m / cos_half
        left.append((x + nx * scale, y + ny * scale))
        right.append((x - nx * scale, y - ny * scale))
    return left + right[::-1]


def station_labels(points: Iterable[HandoverPoint]) -> list[tuple[str, float, float]]:
    """(label, x, y) once per station, at the mean of its points: a crane's three lanes and a
    block's two loops lie metres apart, and one label per point ran into the next."""
    groups: dict[str, list[HandoverPoint]] = {}
    for p in points:
        groups.setdefault(p.station_id, []).append(p)
    return [(sid, float(np.mean([p.x_m for p in ps])), float(np.max([p.y_m for p in ps]))) for sid, ps in groups.items()]


def plot_network(
    net_file: Path | str,
    handover_points: Iterable[HandoverPoint] = (),
    out_png: Path | str = "network.png",
    lane_values: Mapping[str, float] | None = None,
    title: str | None = None,
    value_label: str = "value",
    buffers: Iterable = (),
    value_range: tuple[float, float] | None = None,
) -> Path:
    """Draw `net_file` to `out_png` and return its path. With `lane_values` ({lane_id: value})
    lanes are coloured by value (viridis, colour bar over `value_range`, default the values'
    own; values above it take the top colour); lanes without a value stay grey."""
    return plot_networks(net_file, handover_points, [(out_png, lane_values, title)], value_label, buffers,
                         value_range)[0]


def plot_networks(net_file, handover_points, maps, value_label: str = "value", buffers: Iterable = (),
                  value_range: tuple[float, float] | None = None, net=None) -> list[Path]:
    """`plot_network` for each (out_png, lane_values, title) of `maps` (a run's fleets on one
    scale). The network is drawn once: a later map whose values name the same lanes and need the
    same colour-bar end as the one before is that figure with its lane colours and title
    changed, the same pixels as drawn anew for a fraction of the cost (the lanes, junctions,
    arrows and labels are most of a map's artists); any other map is drawn anew. `net`: the
    sumolib net of `net_file` when the caller has it loaded already."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    handover_points, buffers = list(handover_points), list(buffers)
    written, fig, drawn = [], None, None  # drawn: (lane ids, colour-bar end) of the open figure
    try:
        for out_png, lane_values, title in maps:
            out_png = Path(out_png)
            out_png.parent.mkdir(parents=True, exist_ok=True)
            if (drawn is not None and lane_values is not None and set(lane_values) == drawn[0]
                    and _extend([lane_values[i] for i in lane_ids], value_range) == drawn[1]):
                coll.set_array([float(lane_values[i]) for i in lane_ids])
                ax.set_title(title if title is not None else Path(net_file).name)
                fig.tight_layout()
            else:
                if fig is not None:
                    plt.close(fig)
                fig, ax = plt.subplots(figsize=(12, 6), dpi=150)
                coll, lane_ids = draw_network(fig, ax, net_file, handover_points, lane_values, title, value_label,
                                              buffers, value_range, lanes_out=True, net=net)
                drawn = None if coll is None or value_range is None else \
                    (set(lane_values), _extend([lane_values[i] for i in lane_ids], value_range))
            fig.savefig(out_png, metadata=PNG_METADATA)
            written.append(out_png)
    finally:
        if fig is not None:
            plt.close(fig)
    return written


def _extend(values, value_range) -> str:
    """The colour bar's end: an arrow when a drawn value lies above the scale."""
    return "max" if value_range is not None and max(float(v) for v in values) > value_range[1] else "neither"


def draw_network(fig, ax, net_file, handover_points=(), lane_values=None, title=None, value_label="value", buffers=(),
                 value_range=None, lanes_out=False, net=None):
    """`plot_network` onto `ax`; returns the station labels (matplotlib Text) it placed, or with
    `lanes_out` the coloured lanes' collection (None without values) and their lane ids in its order.
    `net`: `net_file` loaded (`load_net`), when the caller has it."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Polygon

    handover_points = list(handover_points)  # drawn, then read again for the legend
    net = load_net(net_file) if net is None else net
    junction_patches = []
    for node in net.getNodes():
        shape = node.getShape()
        if len(shape) >= 3:
            junction_patches.append(Polygon([(x, y) for x, y, *_ in shape], closed=True))
    ax.add_collection(PatchCollection(junction_patches, facecolor="0.75", edgecolor="0.55", linewidth=0.3, zorder=1))

    xs: list[float] = []
    ys: list[float] = []
    lane_patches = []
    plain_patches = []
    arrows = []
    for edge in net.getEdges(withInternal=True):
        for lane in edge.getLanes():
            shape = [(x, y) for x, y, *_ in lane.getShape()]
            poly = lane_polygon(shape, lane.getWidth())
            if len(poly) < 3:
                continue
            xs += [x for x, _ in poly]
            ys += [y for _, y in poly]
            patch = Polygon(poly, closed=True)
            if lane_values is not None and lane.getID() in lane_values:
                lane_patches.append((lane.getID(), patch))
            else:
                plain_patches.append(patch)
            if not edge.isSpecial() and lane.getLength() > 20.0:
                arrows.append(shape)
    ax.add_collection(PatchCollection(plain_patches, facecolor="0.85", edgecolor="0.4", linewidth=0.3, zorder=2))
    coll = None
    if lane_patches:
        coll = PatchCollection([p for _, p in lane_patches], cmap="viridis", edgecolor="0.3", linewidth=0.3, zorder=3)
        coll.set_array([float(lane_values[lane_id]) for lane_id, _ in lane_patches])
        extend = "neither"
        if value_range is not None:
            coll.set_clim(*value_range)
            extend = _extend([lane_values[lane_id] for lane_id, _ in lane_patches], value_range)
        ax.add_collection(coll)
        fig.colorbar(coll, ax=ax, label=value_label, shrink=0.8, extend=extend)

    # Direction arrows at the middle of each normal lane (one-way lanes matter here).
    from sumolib import geomhelper

    for shape in arrows:
        length_m = geomhelper.polyLength(shape)
        x0, y0 = geomhelper.positionAtShapeOffset(shape, 0.5 * length_m - 2.0)
        x1, y1 = geomhelper.positionAtShapeOffset(shape, 0.5 * length_m + 2.0)
        ax.annotate("", xy=(x1, y1), xytext=(x0, y0), zorder=4,
                    arrowprops=dict(arrowstyle="-|>", color="0.2", lw=0.8, mutation_scale=8))

    buffers = list(buffers)  # BufferStretch: bays beside the lane, drawn as a band on each side
    for b in buffers:
        shape = [(x, y) for x, y, *_ in net.getEdge(b.edge_id).getLane(b.lane_index).getShape()]
        piece = [geomhelper.positionAtShapeOffset(shape, s) for s in np.linspace(b.start_m, b.end_m, 20)]
        width_m = net.getEdge(b.edge_id).getLane(b.lane_index).getWidth()
        for side in ((1.0, -1.0) if b.sides == 2 else (-1.0,)):
            band = lane_polygon([(x, y) for x, y in piece], 3.0)
            offs = side * (0.5 * width_m + 1.5)
            (dx, dy) = (piece[-1][0] - piece[0][0], piece[-1][1] - piece[0][1])
            norm = math.hypot(dx, dy) or 1.0
            nx, ny = -dy / norm * offs, dx / norm * offs
            ax.add_patch(Polygon([(x + nx, y + ny) for x, y in band], closed=True, facecolor="tab:orange",
                                 alpha=0.35, edgecolor="tab:orange", linewidth=0.5, zorder=2))
    if buffers:
        ax.plot([], [], marker="s", color="tab:orange", alpha=0.5, linestyle="none", label="buffer bays")

    by_style: dict[tuple[str, str], list[HandoverPoint]] = {}  # one artist per marker style, not per point
    for point in handover_points:
        by_style.setdefault(POINT_STYLE.get(point.kind, ("o", "tab:red")), []).append(point)
    for (marker, colour), group in by_style.items():
        ax.plot([p.x_m for p in group], [p.y_m for p in group], marker=marker, color=colour, markersize=7, zorder=5,
                markeredgecolor="black", linestyle="none")
    labels = [ax.annotate(name, (x, y), xytext=(0, 6), textcoords="offset points", ha="center", va="bottom", fontsize=7,
                          zorder=6, bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8))
              for name, x, y in station_labels(handover_points)]
    kinds_drawn = {point.kind for point in handover_points}
    for kind, (marker, colour) in POINT_STYLE.items():
        if kind in ("crane", "block") or kind in kinds_drawn:
            ax.plot([], [], marker=marker, color=colour, markeredgecolor="black", linestyle="none",
                    label=POINT_LABEL.get(kind, f"{kind} point"))

    margin_m = 10.0  # [m]; extent from the drawn lanes (the net's boundary may be stale)
    if xs:
        ax.set_xlim(min(xs) - margin_m, max(xs) + margin_m)
        ax.set_ylim(min(ys) - margin_m, max(ys) + margin_m)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(title if title is not None else Path(net_file).name)
    fig.tight_layout()
    return (coll, [lane_id for lane_id, _ in lane_patches]) if lanes_out else labels
