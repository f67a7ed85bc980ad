"""`portsim replay`: an animation of a finished run, from its SUMO FCD output over the network map.

What is drawn, and from which file of the run folder:
- the network: the copy of the net next to `portsim.sumocfg` (its `net-file`), lanes and junctions
  as `portsim.network.netmap` draws them; crane / block points from `handover_points.csv`;
- each AGV: an oriented rectangle of its SUMO type's true size (`portsim.sumo.bridge`: small AGV
  6.2 m x 2.5 m, single AGV 15 m x 3 m) at the FCD pose (front-bumper centre, SUMO angle);
- its colour: the carrier's state at the frame's time from `carriers.csv` (the state intervals
  the terminal operations logged: idle, empty, loaded, docking = final approach, waiting = at
  the point for the crane or block, handover); a run without it (a mission run) draws every
  AGV in one colour, "no state log";
- containers: from `jobs.csv`, a container is on its carriers from `pickup_done_s` to
  `dropoff_done_s`; a pair's container is one box spanning both AGVs (centred between their
  bodies, along the line follower -> leader), a lone carrier's sits on it;
- the clock: simulated time of the FCD timestep.

Frames are written one by one while the FCD is read incrementally (`iterparse`, each timestep
dropped once drawn), so memory stays flat in the run's length. GIF is written by a small
streaming writer on Pillow's frame encoder (one global palette fixed from the first frame,
only the changed rectangle of each frame stored); MP4 needs an imageio ffmpeg writer.
"""
from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from portsim.util.errors import PortsimInputError

STATE_COLOURS = {  # carrier state -> face colour (legend order); none equals a point marker's colour
    "idle": "#b5b5b5",
    "empty": "#8fd3ff",
    "loaded": "#e8590c",
    "docking": "#9467bd",
    "waiting": "#d62728",
    "handover": "#ffd43b",
}
NO_STATE_COLOUR = "#17becf"  # runs without carriers.csv
CONTAINER_COLOUR = "#5a3a1a"
CONTAINER_LENGTH_M = {20: 6.058, 40: 12.192, 45: 13.716}  # ISO 668 outside lengths [m]
CONTAINER_WIDTH_M = 2.438  # [m]
FRAME_WIDTH_IN = 10.0  # figure width [in]; at DPI gives the frame width in pixels
DPI = 100
DEFAULT_FPS = 10.0  # frames per second of the animation (with a 1 s FCD period: 10x real time)
LEGEND_STRIP_IN = 0.4  # [in] strip under the map for the legend
GIF_COLOURS = 255  # palette size taken from the first frame


@dataclass(frozen=True)
class RunFiles:
    fcd: Path
    net: Path
    points: Path | None
    carriers: Path | None
    jobs: Path | None
    fleet: str | None


def locate(run_dir: Path, fleet: str | None) -> RunFiles:
    """The files of run folder `run_dir` for `fleet` ("dual" / "single"; None: dual if it is there)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise PortsimInputError(f"{run_dir}: run folder not found")
    ran = [f for f in ("dual", "single") if (run_dir / f"sumo_{f}").is_dir()]  # the fleets this run simulated
    fleets = [f for f in ran if (run_dir / f"sumo_{f}" / "fcd.xml").is_file()]
    wanted = fleet if fleet is not None else (ran[0] if ran else None)
    if wanted in ran and wanted not in fleets:  # never another fleet in its place
        others = [f for f in fleets if f != wanted]
        raise PortsimInputError(f"{run_dir / f'sumo_{wanted}' / 'fcd.xml'}: missing (the {wanted} fleet's positions)"
                                + (f"; --fleet {others[0]} replays the {others[0]} fleet" if others else ""))
    if fleets:
        if fleet is None:
            fleet = fleets[0]
        if fleet not in fleets:
            raise PortsimInputError(f"--fleet {fleet}: {run_dir} has no sumo_{fleet}/fcd.xml (fleets run: {', '.join(fleets)})")
        sumo_dir = run_dir / f"sumo_{fleet}"
    elif (run_dir / "fcd.xml").is_file():
        if fleet is not None:
            raise PortsimInputError(f"--fleet {fleet}: {run_dir} is a mission run (one fleet, fcd.xml at the top)")
        sumo_dir = run_dir
    else:
        raise PortsimInputError(f"{run_dir}: no fcd.xml or sumo_<fleet>/fcd.xml: not a portsim run folder")
    cfg = sumo_dir / "portsim.sumocfg"
    try:
        net_value = ET.parse(cfg).getroot().find("net-file").get("value")
    except (OSError, ET.ParseError, AttributeError):
        raise PortsimInputError(f"{cfg}: missing or unreadable (it names the network)") from None
    net = Path(net_value) if Path(net_value).is_absolute() else sumo_dir / net_value
    if not net.is_file():
        raise PortsimInputError(f"{cfg}: net-file {net} not found")
    opt = lambda name: (run_dir / name) if (run_dir / name).is_file() else None  # noqa: E731
    return RunFiles(sumo_dir / "fcd.xml", net, opt("handover_points.csv"), opt("carriers.csv"), opt("jobs.csv"), fleet)


def fcd_frames(path: Path) -> Iterator[tuple[float, list[tuple[str, str, float, float, float]]]]:
    """(time_s, [(id, type, front_x_m, front_y_m, sumo_angle_deg)]) per FCD timestep, streamed."""
    try:
        ctx = ET.iterparse(path, events=("start", "end"))
        _, root = next(ctx)
        for event, el in ctx:
            if event == "end" and el.tag == "timestep":
                vehicles = [(v.get("id"), v.get("type"), float(v.get("x")), float(v.get("y")), float(v.get("angle")))
                            for v in el if v.tag == "vehicle"]
                yield float(el.get("time")), vehicles
                root.clear()  # drop what was drawn: flat memory
    except (ET.ParseError, StopIteration, TypeError, ValueError) as exc:
        raise PortsimInputError(f"{path}: not a readable SUMO FCD file ({exc})") from None


def last_fcd_time(path: Path) -> float | None:
    """Time of the last timestep, read from the file's tail (for the progress bar)."""
    with open(path, "rb") as fh:
        fh.seek(0, 2)
        size = fh.tell()
        fh.seek(max(0, size - (1 << 16)))
        tail = fh.read()
    times = re.findall(rb'<timestep time="([0-9.eE+-]+)"', tail)
    return float(times[-1]) if times else None


def read_run_csv(path: Path, columns: tuple[str, ...], numeric: tuple[str, ...] = ()):
    """A CSV of a run folder with `columns` (those in `numeric` parsed as numbers; empty cells NaN).
    A file that is not CSV, lacks a column or has a non-number in a numeric one ->
    PortsimInputError naming the file, the column and the row."""
    import pandas as pd

    try:
        frame = pd.read_csv(path, keep_default_na=False, na_values=[""], dtype=str)
    except (OSError, UnicodeDecodeError, ValueError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise PortsimInputError(f"{path}: not a readable CSV ({' '.join(str(exc).split())})") from None
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise PortsimInputError(f"{path}: column {missing[0]!r} missing (expected {', '.join(columns)})")
    for c in numeric:
        values = pd.to_numeric(frame[c], errors="coerce")
        bad = values.isna() & frame[c].notna()
        if bad.any():
            row = int(bad.to_numpy().argmax())
            raise PortsimInputError(f"{path}: column {c!r}, row {row + 2}: not a number ({frame[c].iloc[row]!r})")
        frame[c] = values
    return frame


class StateLookup:
    """Carrier state at increasing times from `carriers.csv` intervals (one pointer per carrier)."""

    def __init__(self, carriers_csv: Path | None, fleet: str | None):
        self.intervals: dict[str, list[tuple[float, float, str]]] = {}
        self.pos: dict[str, int] = {}
        if carriers_csv is None:
            return
        frame = read_run_csv(carriers_csv, ("carrier_id", "state", "start_s", "end_s"), ("start_s", "end_s"))
        if fleet is not None and "fleet" in frame.columns:
            frame = frame[frame.fleet == fleet]
        if frame.start_s.isna().any():  # rows named as in the file (the index survives the fleet filter)
            raise PortsimInputError(f"{carriers_csv}: column 'start_s', row {int(frame.index[frame.start_s.isna().to_numpy().argmax()]) + 2}: empty")
        unknown = ~frame.state.isin(list(STATE_COLOURS))
        if unknown.any():
            row = int(unknown.to_numpy().argmax())
            raise PortsimInputError(f"{carriers_csv}: column 'state', row {int(frame.index[row]) + 2}: unknown state "
                                    f"{frame.state.iloc[row]!r} (known: {', '.join(STATE_COLOURS)})")
        frame = frame.assign(end_s=frame.end_s.fillna(np.inf))
        for cid, g in frame.sort_values(["carrier_id", "start_s"], kind="stable").groupby("carrier_id", sort=False):
            self.intervals[str(cid)] = list(zip(g.start_s.astype(float), g.end_s.astype(float), g.state.astype(str)))
            self.pos[str(cid)] = 0

    @property
    def known(self) -> bool:
        return bool(self.intervals)

    def state(self, cid: str, t: float) -> str | None:
        rows = self.intervals.get(cid)
        if not rows:
            return None
        k = self.pos[cid]
        while k + 1 < len(rows) and rows[k][1] <= t:
            k += 1
        self.pos[cid] = k
        start, end, state = rows[k]
        return state if start <= t <= end else None


def container_loads(jobs_csv: Path | None, fleet: str | None) -> list[tuple[float, float, tuple[str, ...], int]]:
    """(on_s, off_s, carrier_ids, size_ft) of every container picked up, from jobs.csv."""
    if jobs_csv is None:
        return []
    jobs = read_run_csv(jobs_csv, ("pickup_done_s", "dropoff_done_s", "carrier_ids", "size_ft"),
                        ("pickup_done_s", "dropoff_done_s", "size_ft"))
    if fleet is not None and "fleet" in jobs.columns:
        jobs = jobs[jobs.fleet == fleet]
    jobs = jobs[jobs.pickup_done_s.notna()]
    for col in ("size_ft", "carrier_ids"):
        if jobs[col].isna().any():
            raise PortsimInputError(f"{jobs_csv}: column {col!r}: empty for a picked-up job")
    off = jobs.dropoff_done_s.fillna(math.inf)
    return [(float(a), float(b), tuple(str(c).split()), int(s))
            for a, b, c, s in zip(jobs.pickup_done_s, off, jobs.carrier_ids, jobs.size_ft)]


def body_polygon(front_x_m: float, front_y_m: float, heading_rad: float, length_m: float, width_m: float) -> np.ndarray:
    """Corners (4, 2) of a rectangle whose front edge is centred at (front_x, front_y)."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    fx, fy = c, s  # forward
    lx, ly = -s, c  # left
    h = 0.5 * width_m
    return np.array([
        [front_x_m + lx * h, front_y_m + ly * h],
        [front_x_m - lx * h, front_y_m - ly * h],
        [front_x_m - fx * length_m - lx * h, front_y_m - fy * length_m - ly * h],
        [front_x_m - fx * length_m + lx * h, front_y_m - fy * length_m + ly * h],
    ])


def centred_box(cx: float, cy: float, heading_rad: float, length_m: float, width_m: float) -> np.ndarray:
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    return body_polygon(cx + 0.5 * length_m * c, cy + 0.5 * length_m * s, heading_rad, length_m, width_m)


class GifStreamWriter:
    """Animated GIF written frame by frame: one global palette (from the first frame), each later
    frame stored as the rectangle that changed. Same frames, same bytes."""

    def __init__(self, path: Path, fps: float):
        self.fh = open(path, "wb")
        self.delay_ms = int(round(1000.0 / fps / 10.0)) * 10  # GIF delays are in 1/100 s
        self.palette = None
        self.prev: np.ndarray | None = None

    def append(self, rgb: np.ndarray) -> None:
        from PIL import GifImagePlugin, Image

        im = Image.fromarray(np.ascontiguousarray(rgb))
        if self.palette is None:
            first = im.quantize(colors=GIF_COLOURS, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
            self.palette = first
            header, _ = GifImagePlugin.getheader(first, info={"loop": 0, "optimize": False})
            for chunk in header:
                self.fh.write(chunk)
            idx = np.asarray(first)
            self._write(first, (0, 0))
        else:
            p = im.quantize(palette=self.palette, dither=Image.Dither.NONE)
            idx = np.asarray(p)
            changed = np.nonzero(idx != self.prev)
            if len(changed[0]):
                y0, y1 = int(changed[0].min()), int(changed[0].max()) + 1
                x0, x1 = int(changed[1].min()), int(changed[1].max()) + 1
            else:  # nothing moved: a 1-pixel frame carries the delay
                y0, y1, x0, x1 = 0, 1, 0, 1
            self._write(p.crop((x0, y0, x1, y1)), (x0, y0))
        self.prev = idx

    def _write(self, im, offset) -> None:
        from PIL import GifImagePlugin

        for chunk in GifImagePlugin.getdata(im, offset=offset, duration=self.delay_ms, disposal=1):
            self.fh.write(chunk)

    def close(self) -> None:
        if not self.fh.closed:
            self.fh.write(b";")
            self.fh.close()


class Mp4Writer:
    def __init__(self, path: Path, fps: float):
        import imageio.v2 as imageio

        self.w = imageio.get_writer(str(path), format="FFMPEG", fps=fps, macro_block_size=1)

    def append(self, rgb: np.ndarray) -> None:
        self.w.append_data(rgb)

    def close(self) -> None:
        self.w.close()


def mp4_available() -> bool:
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return False
    return True


def _read_points(path: Path | None) -> list[tuple[str, str, float, float]]:
    if path is None:
        return []
    p = read_run_csv(path, ("point_id", "kind", "x_m", "y_m"), ("x_m", "y_m"))
    if p[["x_m", "y_m"]].isna().any().any():
        raise PortsimInputError(f"{path}: columns 'x_m', 'y_m': an empty cell")
    return [(str(a), str(b), float(x), float(y)) for a, b, x, y in zip(p.point_id, p.kind, p.x_m, p.y_m)]


def render(files: RunFiles, out_file: Path, start_s: float = 0.0, end_s: float = math.inf, fps: float = DEFAULT_FPS,
           progress=None, title: str = "") -> int:
    """Write the animation to `out_file` (.gif or .mp4); returns the number of frames."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PatchCollection, PolyCollection
    from matplotlib.patches import Patch, Polygon

    from portsim.network.net import load_net
    from portsim.network.netmap import POINT_STYLE, lane_polygon
    from portsim.core.vehicle import SINGLE_AGV, SMALL_AGV

    sizes = {t.type_id: (t.length_m, t.width_m) for t in (SMALL_AGV, SINGLE_AGV)}
    states = StateLookup(files.carriers, files.fleet)
    loads = container_loads(files.jobs, files.fleet)

    net = load_net(files.net)
    junctions, lanes, xs, ys = [], [], [], []
    for node in net.getNodes():
        shape = [(x, y) for x, y, *_ in node.getShape()]
        if len(shape) >= 3:
            junctions.append(Polygon(shape, closed=True))
    for edge in net.getEdges(withInternal=True):
        for lane in edge.getLanes():
            poly = lane_polygon([(x, y) for x, y, *_ in lane.getShape()], lane.getWidth())
            if len(poly) >= 3:
                lanes.append(Polygon(poly, closed=True))
                xs += [x for x, _ in poly]
                ys += [y for _, y in poly]
    if not xs:
        raise PortsimInputError(f"{files.net}: network has no lanes to draw")
    margin_m = 10.0
    x0, x1, y0, y1 = min(xs) - margin_m, max(xs) + margin_m, min(ys) - margin_m, max(ys) + margin_m
    map_in = min(max(FRAME_WIDTH_IN * (y1 - y0) / (x1 - x0), 2.5), 9.0)
    height_in = map_in + LEGEND_STRIP_IN
    fig = plt.figure(figsize=(FRAME_WIDTH_IN, height_in), dpi=DPI)
    ax = fig.add_axes((0.0, LEGEND_STRIP_IN / height_in, 1.0, map_in / height_in))
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_axis_off()
    ax.add_collection(PatchCollection(junctions, facecolor="0.8", edgecolor="0.6", linewidth=0.3))
    ax.add_collection(PatchCollection(lanes, facecolor="0.9", edgecolor="0.55", linewidth=0.3))
    for pid, kind, px, py in _read_points(files.points):
        marker, colour = POINT_STYLE.get(kind, ("o", "tab:red"))
        ax.plot(px, py, marker=marker, color=colour, markersize=6, markeredgecolor="black", linestyle="none", zorder=3)
        ax.annotate(pid, (px, py), xytext=(4, 4), textcoords="offset points", fontsize=6, zorder=3)
    legend = [Patch(facecolor=c, edgecolor="black", label=s) for s, c in STATE_COLOURS.items()] if states.known else \
        [Patch(facecolor=NO_STATE_COLOUR, edgecolor="black", label="AGV (no state log)")]
    legend.append(Patch(facecolor="none", edgecolor=CONTAINER_COLOUR, linewidth=1.5, label="container"))
    for kind in ("crane", "block"):
        marker, colour = POINT_STYLE[kind]
        legend.append(ax.plot([], [], marker=marker, color=colour, markeredgecolor="black", linestyle="none",
                              label=f"{kind} point")[0])
    fig.legend(handles=legend, loc="lower center", fontsize=8, ncol=len(legend), frameon=False,
               handlelength=1.5, columnspacing=1.2)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    bodies = PolyCollection([], edgecolors="black", linewidths=0.4, zorder=4, animated=True)
    boxes = PolyCollection([], facecolors="none", edgecolors=CONTAINER_COLOUR, linewidths=1.5, zorder=5, animated=True)
    ax.add_collection(bodies)
    ax.add_collection(boxes)
    clock = ax.text(0.01, 0.98, "", transform=ax.transAxes, va="top", ha="left", fontsize=10, family="monospace",
                    bbox=dict(facecolor="white", edgecolor="0.5", alpha=0.9), zorder=6, animated=True)

    suffix = out_file.suffix.lower()
    writer = GifStreamWriter(out_file, fps) if suffix == ".gif" else Mp4Writer(out_file, fps)
    n_frames = 0
    t_prev = start_s
    try:
        for t, vehicles in fcd_frames(files.fcd):
            if t < start_s - 1e-9:
                continue
            if t > end_s + 1e-9:
                break
            poses = {}
            polys, colours = [], []
            for vid, vtype, fx, fy, angle in vehicles:
                length_m, width_m = sizes.get(vtype, (SMALL_AGV.length_m, SMALL_AGV.width_m))
                heading = math.radians(90.0 - angle)
                poses[vid] = (fx - 0.5 * length_m * math.cos(heading), fy - 0.5 * length_m * math.sin(heading), heading)
                polys.append(body_polygon(fx, fy, heading, length_m, width_m))
                state = states.state(vid, t) if states.known else None
                colours.append(STATE_COLOURS.get(state, NO_STATE_COLOUR if not states.known else STATE_COLOURS["idle"]))
            box_polys = []
            for on_s, off_s, carriers, size_ft in loads:
                if not on_s <= t < off_s or not all(c in poses for c in carriers):
                    continue
                length_m = CONTAINER_LENGTH_M.get(size_ft, CONTAINER_LENGTH_M[40])
                if len(carriers) >= 2:  # a pair: one box spanning both bodies, follower -> leader
                    (lx, ly, lh), (fx_, fy_, _) = poses[carriers[0]], poses[carriers[1]]
                    d = math.hypot(lx - fx_, ly - fy_)
                    heading = math.atan2(ly - fy_, lx - fx_) if d > 1.0 else lh
                    box_polys.append(centred_box(0.5 * (lx + fx_), 0.5 * (ly + fy_), heading, length_m, CONTAINER_WIDTH_M))
                else:
                    cx, cy, h = poses[carriers[0]]
                    box_polys.append(centred_box(cx, cy, h, length_m, CONTAINER_WIDTH_M))
            bodies.set_verts(polys)
            bodies.set_facecolors(colours)
            boxes.set_verts(box_polys)
            clock.set_text(f"{title}t = {t:7.1f} s  ({int(t // 3600):02d}:{int(t % 3600 // 60):02d}:{int(t % 60):02d})")
            fig.canvas.restore_region(background)
            ax.draw_artist(bodies)
            ax.draw_artist(boxes)
            ax.draw_artist(clock)
            writer.append(np.asarray(fig.canvas.buffer_rgba())[..., :3])
            n_frames += 1
            if progress is not None:
                progress.update(max(0.0, t - t_prev))
            t_prev = t
    finally:
        writer.close()
        plt.close(fig)
    if n_frames == 0:
        raise PortsimInputError(f"{files.fcd}: no FCD timestep in [{start_s:g}, {end_s:g}] s")
    return n_frames
