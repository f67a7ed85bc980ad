"""Terminal road networks: build SUMO nets from plain XML, load them, read handover points.

Pure helpers (subprocess + sumolib); libsumo is reserved for the co-simulation module.
A network folder `networks/<name>/` holds the plain-XML sources (`*.nod.xml`, `*.edg.xml`,
optional `*.con.xml`, `*.typ.xml`), the built `<name>.net.xml` and `handover_points.toml`.

Coordinates are SUMO's: metres, x east, y north. Headings are in radians, maths convention
(0 = +x, counter-clockwise), like portsim.core.geometry.
"""
from __future__ import annotations

import math
import os
import re
import subprocess
import tomllib
from dataclasses import dataclass
from pathlib import Path

from portsim.util import signals
from portsim.util.errors import PortsimInputError
from portsim.util.resources import find, search_dirs, shipped_dir

NETWORKS_DIR = shipped_dir("networks")  # the networks that ship with portsim
HANDOVER_FILE_NAME = "handover_points.toml"
HANDOVER_KINDS = ("crane", "block", "parking")  # parking: a spot where an idle AGV waits

DEFAULT_LANE_WIDTH_M = 4.0  # [m] AGV lane; sources normally set width per edge anyway
DEFAULT_JUNCTION_RADIUS_M = 15.0  # [m] corner radius where a node does not set its own

# netconvert options fixed for reproducible, comparable output. Anything that depends on
# the machine or the run (date, paths) only reaches the header comment, which nets_equal skips.
NETCONVERT_OPTIONS: tuple[str, ...] = (
    "--output.street-names", "true",
    "--no-turnarounds", "true",  # AGVs never U-turn inside a junction; loops are explicit edges
    "--offset.disable-normalization", "true",  # keep the sources' coordinates (metres as drawn)
    "--junctions.corner-detail", "12",  # smooth, fine polylines for the curvature checks
    "--junctions.internal-link-detail", "12",
    "--default.lanewidth", f"{DEFAULT_LANE_WIDTH_M:g}",
    "--default.junctions.radius", f"{DEFAULT_JUNCTION_RADIUS_M:g}",
    "--no-warnings", "false",
    "--geometry.avoid-overlap", "true",
    "--tls.guess", "false",
    "--roundabouts.guess", "false",
    "--ramps.guess", "false",
    "--edges.join", "false",
    "--output.original-names", "false",
    "--xml-validation", "never",  # the wheel's schemas are not needed and slow the build
)


# ---------------------------------------------------------------------------- SUMO binaries

def ensure_sumo_home() -> Path:
    """SUMO_HOME, set from the eclipse-sumo wheel if unset (netconvert warns without it)."""
    home = os.environ.get("SUMO_HOME")
    if not home:
        try:
            import sumo  # the eclipse-sumo wheel
        except ImportError as exc:
            raise PortsimInputError("SUMO_HOME is unset and the eclipse-sumo package is not installed") from exc
        home = str(sumo.SUMO_HOME)
        os.environ["SUMO_HOME"] = home
    return Path(home)


def sumo_binary(name: str) -> Path:
    """Path of a SUMO program (`netconvert`, `sumo`, `sumo-gui`, ...)."""
    candidates = [ensure_sumo_home() / "bin" / name]
    try:
        import sumo

        candidates.append(Path(sumo.SUMO_HOME) / "bin" / name)
    except ImportError:
        pass
    for candidate in candidates:
        for path in (candidate, candidate.with_suffix(".exe")):
            if path.is_file():
                return path
    raise PortsimInputError(f"SUMO program {name!r} not found in {candidates[0].parent}")


# ---------------------------------------------------------------------------- build / compare

def resolve_network_dir(name_or_path: str | Path) -> Path:
    """An explicit path to a network folder, else `networks/NAME` in the working directory, else
    the shipped `networks/NAME` (`portsim.util.resources`)."""
    path = Path(name_or_path)
    if path.is_dir():
        return path.resolve()
    found = find("networks", str(name_or_path))
    if found is not None and found.is_dir():
        return found.resolve()
    where = " nor ".join(str(d / str(name_or_path)) for d in search_dirs("networks"))
    raise PortsimInputError(f"network {str(name_or_path)!r}: no such folder (nor {where})")


def net_file_of(network_dir: Path) -> Path:
    """`<dir>/<dir name>.net.xml`."""
    network_dir = Path(network_dir)
    return network_dir / f"{network_dir.name}.net.xml"


def _sources(src_dir: Path, pattern: str) -> list[Path]:
    return sorted(src_dir.glob(pattern))


def build_network(src_dir: Path, out_file: Path | None = None) -> Path:
    """Run netconvert on the plain-XML sources in `src_dir`; return the written .net.xml.

    Default output: `<src_dir>/<src_dir name>.net.xml`.
    """
    src_dir = Path(src_dir)
    if not src_dir.is_dir():
        raise PortsimInputError(f"{src_dir}: network source folder not found")
    nodes = _sources(src_dir, "*.nod.xml")
    edges = _sources(src_dir, "*.edg.xml")
    if not nodes or not edges:
        raise PortsimInputError(f"{src_dir}: needs *.nod.xml and *.edg.xml sources")
    out_file = Path(out_file) if out_file is not None else net_file_of(src_dir)
    out_file.parent.mkdir(parents=True, exist_ok=True)
    # Build next to the target, then replace it only if the content changed: rebuilding an
    # unchanged network leaves the committed file (and its dated header) untouched.
    tmp_file = out_file.with_name(f".{out_file.name}.building")
    cmd: list[str] = [str(sumo_binary("netconvert"))]
    cmd += ["--node-files", ",".join(str(p) for p in nodes)]
    cmd += ["--edge-files", ",".join(str(p) for p in edges)]
    connections = _sources(src_dir, "*.con.xml")
    if connections:
        cmd += ["--connection-files", ",".join(str(p) for p in connections)]
    types = _sources(src_dir, "*.typ.xml")
    if types:
        cmd += ["--type-files", ",".join(str(p) for p in types)]
    cmd += list(NETCONVERT_OPTIONS)
    cmd += ["--output-file", str(tmp_file)]
    try:
        result = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        tmp_file.unlink(missing_ok=True)
        raise PortsimInputError(f"{src_dir}: netconvert could not run ({exc})") from exc
    if result.returncode != 0 or not tmp_file.is_file():
        tmp_file.unlink(missing_ok=True)
        errors = [ln.strip() for ln in result.stderr.splitlines() if ln.strip().startswith("Error")]
        detail = errors[0] if errors else (result.stderr.strip().splitlines() or ["no output"])[-1]
        raise PortsimInputError(f"{src_dir}: netconvert failed: {detail}")
    if out_file.is_file() and nets_equal(tmp_file, out_file):
        tmp_file.unlink()
    else:
        tmp_file.replace(out_file)
    return out_file


_HEADER_COMMENT = re.compile(r"<!--.*?-->", re.DOTALL)


def _net_body(path: Path) -> str:
    """Net XML without comments (netconvert writes date, version and input paths there)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise PortsimInputError(f"{path}: cannot read network file ({exc.strerror})") from exc
    return _HEADER_COMMENT.sub("", text).strip()


def nets_equal(a: Path, b: Path) -> bool:
    """Same network content, ignoring netconvert's generated header comment."""
    return _net_body(a) == _net_body(b)


# ---------------------------------------------------------------------------- loading

def require_net_file(network_dir: Path) -> Path:
    """`net_file_of(network_dir)` if it is there; else one line saying the file the folder needs
    (a folder copied or renamed keeps its old `<old name>.net.xml`)."""
    net_file = net_file_of(network_dir)
    if net_file.is_file():
        return net_file
    others = sorted(p.name for p in Path(network_dir).glob("*.net.xml")) if Path(network_dir).is_dir() else []
    hint = (f"; found {', '.join(others)}: the net file must be named after its folder "
            f"(rename it to {net_file.name}, or the folder to {others[0][:-len('.net.xml')]})" if others
            else f" (run `portsim net build {network_dir}` on its plain-XML sources)")
    raise PortsimInputError(f"{net_file}: network file not found{hint}")


def load_net(path: Path | str):
    """sumolib net with internal (junction) lanes. A missing, truncated or malformed file ->
    PortsimInputError naming it (one line)."""
    import sumolib  # imported here: no work at import time for CLI start-up

    path = Path(path)
    if not path.is_file():
        raise PortsimInputError(f"{path}: network file not found")
    try:
        net = sumolib.net.readNet(str(path), withInternal=True)
    except Exception as exc:  # noqa: BLE001 - lxml / SAX parse errors, a wrong attribute in a hand-edited file
        if signals.unwrap(exc) is not exc:  # Ctrl-C inside a SAX handler: not a bad file
            raise signals.unwrap(exc) from None
        detail = " ".join(f"{type(exc).__name__}: {exc}".split())
        raise PortsimInputError(f"{path}: not a readable SUMO network ({detail})") from None
    if not net.getEdges(withInternal=False):
        raise PortsimInputError(f"{path}: not a readable SUMO network (no edges)")
    return net


@dataclass(frozen=True)
class HandoverPoint:
    """Where a container is handed over: `pos_m` locates the container's centre (the spreader's
    set-down point) along the lane, from the lane start. The co-simulation derives each vehicle's
    stop from it (a pair's leader stops half the 12.2 m span ahead of it)."""

    point_id: str
    kind: str  # "crane", "block" or "parking" (an idle AGV's waiting spot; pos_m as for the others)
    edge_id: str
    lane_index: int
    pos_m: float  # [m] along the lane from its start
    x_m: float = math.nan  # [m] derived from the lane shape
    y_m: float = math.nan  # [m]
    heading_rad: float = math.nan  # [rad] lane direction at pos_m, maths convention
    station: str = ""  # the crane or block this spot belongs to ("" -> the point itself)

    @property
    def lane_id(self) -> str:
        return f"{self.edge_id}_{self.lane_index}"

    @property
    def station_id(self) -> str:
        """The crane / block the point serves: several spots (handover lanes) may share one."""
        return self.station or self.point_id


@dataclass(frozen=True)
class BufferStretch:
    """Roadside bays along `[start_m, end_m]` of a lane where idle AGVs wait off the lane (SUMO's
    roadside parking); `sides` rows of bays (1: one side, 2: both sides of the lane)."""

    edge_id: str
    lane_index: int
    start_m: float  # [m] along the lane
    end_m: float  # [m]
    sides: int = 1

    def spots(self, pitch_m: float, vehicle_length_m: float) -> list[float]:
        """Front-bumper positions [m] of the bays for vehicles of `vehicle_length_m`, one every
        `pitch_m` along the stretch: the row of one side, then the facing row (same positions)."""
        if not (math.isfinite(pitch_m) and pitch_m > 0 and math.isfinite(vehicle_length_m) and vehicle_length_m > 0):
            raise ValueError(f"bay pitch and vehicle length must be finite and > 0 (got {pitch_m}, {vehicle_length_m})")
        row: list[float] = []
        pos = self.start_m + vehicle_length_m
        while pos <= self.end_m + 1e-9:
            row.append(round(pos, 3))
            pos += pitch_m
        return row * self.sides  # the first side's bays, then the facing ones


# the routes (`network.routes`) run along lane 0 of every edge: a point or bay on another lane
# would be docked at from lane 0, metres off, and still counted
ONLY_LANE_0 = ("portsim's AGVs drive lane 0 of every edge; model parallel lanes as parallel one-lane edges "
               "(as networks/terminal_a does)")
_POINT_KEYS = {"point_id", "kind", "edge_id", "lane_index", "pos_m", "station"}
_BUFFER_KEYS = {"edge_id", "lane_index", "start_m", "end_m", "sides"}


def lane_pose_at(lane, pos_m: float) -> tuple[float, float, float]:
    """(x, y, heading) on a sumolib lane at `pos_m` from its start."""
    from sumolib import geomhelper

    shape = lane.getShape()
    x_m, y_m = geomhelper.positionAtShapeOffset(shape, pos_m)
    # Direction of the shape segment containing pos_m (the last one at the very end).
    seen_m = 0.0
    heading_rad = math.atan2(shape[-1][1] - shape[-2][1], shape[-1][0] - shape[-2][0])
    for (x0, y0), (x1, y1) in zip(shape[:-1], shape[1:]):
        seg_m = math.hypot(x1 - x0, y1 - y0)
        if seg_m > 0.0 and pos_m <= seen_m + seg_m:
            heading_rad = math.atan2(y1 - y0, x1 - x0)
            break
        seen_m += seg_m
    return float(x_m), float(y_m), heading_rad


def _read_points_file(network_dir: Path) -> tuple[Path, dict]:
    toml_file = Path(network_dir) / HANDOVER_FILE_NAME
    try:
        with toml_file.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError as exc:
        raise PortsimInputError(f"{toml_file}: handover points file not found") from exc
    except tomllib.TOMLDecodeError as exc:
        raise PortsimInputError(f"{toml_file}: invalid TOML ({exc})") from exc
    unknown_top = sorted(set(data) - {"point", "buffer"})
    if unknown_top:
        raise PortsimInputError(f"{toml_file}: unknown key {unknown_top[0]!r} (expected [[point]] and [[buffer]] tables)")
    return toml_file, data


def _number(where: str, raw: dict, key: str) -> float:
    v = raw[key]
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
        raise PortsimInputError(f"{where}: key {key!r}: expected a number of metres")
    return float(v)


def load_buffers(network_dir: Path | str, net=None) -> list[BufferStretch]:
    """The `[[buffer]]` stretches of a network folder's handover-point file (none: an empty list),
    validated against its built net. Keys: edge_id, lane_index (0, the default: the only lane
    portsim drives), start_m, end_m [m along the lane], sides (1 or 2, default 1)."""
    toml_file, data = _read_points_file(Path(network_dir))
    raw_list = data.get("buffer", [])
    if not isinstance(raw_list, list):
        raise PortsimInputError(f"{toml_file}: key 'buffer': expected [[buffer]] tables")
    if raw_list and net is None:
        net = load_net(require_net_file(Path(network_dir)))
    out: list[BufferStretch] = []
    for index, raw in enumerate(raw_list):
        where = f"{toml_file}: buffer #{index + 1}"
        if not isinstance(raw, dict):
            raise PortsimInputError(f"{where}: not a table (write [[buffer]] tables)")
        unknown = sorted(set(raw) - _BUFFER_KEYS)
        if unknown:
            raise PortsimInputError(f"{where}: unknown key {unknown[0]!r}")
        for key in ("edge_id", "start_m", "end_m"):
            if key not in raw:
                raise PortsimInputError(f"{where}: missing key {key!r}")
        edge_id = raw["edge_id"]
        if not isinstance(edge_id, str) or not net.hasEdge(edge_id):
            raise PortsimInputError(f"{where}: key 'edge_id': edge {edge_id!r} is not in the network")
        edge = net.getEdge(edge_id)
        lane_index = raw.get("lane_index", 0)
        if not isinstance(lane_index, int) or isinstance(lane_index, bool) or not 0 <= lane_index < edge.getLaneNumber():
            raise PortsimInputError(f"{where}: key 'lane_index': {lane_index!r} not in 0..{edge.getLaneNumber() - 1}")
        if lane_index != 0:
            raise PortsimInputError(f"{where}: key 'lane_index': {lane_index}: {ONLY_LANE_0}")
        start_m, end_m = _number(where, raw, "start_m"), _number(where, raw, "end_m")
        length_m = edge.getLane(lane_index).getLength()
        if not 0.0 <= start_m < end_m <= length_m:
            raise PortsimInputError(f"{where}: keys 'start_m', 'end_m': need 0 <= start_m < end_m <= {length_m:.2f} "
                                    f"(lane {edge_id}_{lane_index}), got {start_m:g}, {end_m:g}")
        sides = raw.get("sides", 1)
        if sides not in (1, 2) or isinstance(sides, bool):
            raise PortsimInputError(f"{where}: key 'sides': expected 1 or 2, got {sides!r}")
        out.append(BufferStretch(edge_id, lane_index, start_m, end_m, int(sides)))
    return out


def load_handover_points(network_dir: Path | str, net=None) -> list[HandoverPoint]:
    """Handover points of a network folder, validated against its built net.

    File layout: one `[[point]]` table per point with keys point_id, kind, edge_id, lane_index
    (optional: 0, the only lane portsim drives), pos_m and station (optional: the crane or block
    the spot belongs to); optional `[[buffer]]` tables (`load_buffers`).
    """
    network_dir = Path(network_dir)
    toml_file, data = _read_points_file(network_dir)
    raw_points = data.get("point", [])
    if not isinstance(raw_points, list) or not raw_points:
        raise PortsimInputError(f"{toml_file}: key 'point': expected at least one [[point]] table")
    if net is None:
        net = load_net(require_net_file(network_dir))

    points: list[HandoverPoint] = []
    seen_ids: set[str] = set()
    for index, raw in enumerate(raw_points):
        if not isinstance(raw, dict):
            raise PortsimInputError(f"{toml_file}: key 'point': entry #{index + 1} is not a table (write [[point]] tables)")
        where = f"{toml_file}: point {raw.get('point_id', f'#{index}')!r}"
        unknown = sorted(set(raw) - _POINT_KEYS)
        if unknown:
            raise PortsimInputError(f"{where}: unknown key {unknown[0]!r}")
        for key in ("point_id", "kind", "edge_id", "pos_m"):
            if key not in raw:
                raise PortsimInputError(f"{where}: missing key {key!r}")
        point_id = raw["point_id"]
        if not isinstance(point_id, str) or not point_id:
            raise PortsimInputError(f"{where}: key 'point_id': expected a non-empty string")
        if point_id in seen_ids:
            raise PortsimInputError(f"{where}: key 'point_id': duplicate id")
        seen_ids.add(point_id)
        kind = raw["kind"]
        if kind not in HANDOVER_KINDS:
            raise PortsimInputError(f"{where}: key 'kind': {kind!r} is not one of {', '.join(HANDOVER_KINDS)}")
        edge_id = raw["edge_id"]
        if not isinstance(edge_id, str) or not net.hasEdge(edge_id):
            raise PortsimInputError(f"{where}: key 'edge_id': edge {edge_id!r} is not in the network")
        lane_index = raw.get("lane_index", 0)
        edge = net.getEdge(edge_id)
        if not isinstance(lane_index, int) or isinstance(lane_index, bool) or not 0 <= lane_index < edge.getLaneNumber():
            raise PortsimInputError(
                f"{where}: key 'lane_index': {lane_index!r} not in 0..{edge.getLaneNumber() - 1} of edge {edge_id!r}"
            )
        if lane_index != 0:
            raise PortsimInputError(f"{where}: key 'lane_index': {lane_index}: {ONLY_LANE_0}")
        pos_m = raw["pos_m"]
        if not isinstance(pos_m, (int, float)) or isinstance(pos_m, bool):
            raise PortsimInputError(f"{where}: key 'pos_m': expected a number of metres")
        lane = edge.getLane(lane_index)
        length_m = lane.getLength()
        if not 0.0 <= float(pos_m) <= length_m:
            raise PortsimInputError(f"{where}: key 'pos_m': {pos_m} is outside lane {lane.getID()!r} (0..{length_m:.2f} m)")
        station = raw.get("station", "")
        if not isinstance(station, str):
            raise PortsimInputError(f"{where}: key 'station': expected a string")
        x_m, y_m, heading_rad = lane_pose_at(lane, float(pos_m))
        points.append(HandoverPoint(point_id, kind, edge_id, lane_index, float(pos_m), x_m, y_m, heading_rad, station))
    stations: dict[str, str] = {}
    for p in points:
        if p.station and p.station in seen_ids:
            raise PortsimInputError(f"{toml_file}: point {p.point_id!r}: key 'station': {p.station!r} is also a point id")
        if stations.setdefault(p.station_id, p.kind) != p.kind:
            raise PortsimInputError(f"{toml_file}: point {p.point_id!r}: key 'station': {p.station_id!r} mixes kinds")
    return points
