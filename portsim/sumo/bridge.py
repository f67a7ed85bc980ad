"""The one place where portsim talks to SUMO (libsumo headless, traci + sumo-gui with a GUI).

libsumo / traci are imported lazily inside `SumoBridge.start`, so `import portsim` never needs
SUMO. Poses crossing this boundary are SUMO's: the centre of the front bumper (x, y) [m] and a
heading; on the Python side headings are maths radians (0 = +x, CCW), SUMO gets navigational
degrees (0 = north, CW). Convert rear-axle poses with `portsim.core.geometry.rear_axle_to_front_bumper`.

Per step the caller does: `place(...)` for every controlled vehicle -> `step()` -> read
(`positions`, `collisions`, `lane_occupancy`). See docs/sumo_bridge.md.
"""
from __future__ import annotations

import os
import shutil
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from portsim.util.errors import PortsimInputError
from portsim.core.geometry import math_to_nav_deg, nav_deg_to_math

# moveToXY keepRoute=2 (bit1): take the given x, y, angle exactly, lateral offset included, and
# match the vehicle to any lane nearby (not only its route). The formation controller owns the
# path, so SUMO must neither snap the vehicle onto a lane centre line (keepRoute=1/0 do) nor
# refuse a pose a little off its route. Same choice as SUMO's CARLA co-simulation.
KEEP_ROUTE_EXACT = 2
# Search radius [m] moveToXY uses to find a lane for the pose (SUMO's default is 100). The cost
# of a call grows with the lanes inside it: on terminal_a 17 us at 100 m, 6.6 us at 20 m
# (measured). AGVs never stray 20 m from a lane centre line (4 m lanes).
MATCH_THRESHOLD_M = 20.0

# speedMode 0: ignore safe speed, max accel/decel, right of way and red lights. The pose comes
# from our controller every step; SUMO's own checks would otherwise brake or hold the vehicle
# between our placements and fight the commanded motion.
SPEED_MODE_REMOTE = 0
# laneChangeMode 0: no strategic/cooperative/speed/right-keeping lane changes by SUMO; lateral
# position is the controller's (a SUMO lane change would shift the vehicle between placements).
LANE_CHANGE_MODE_REMOTE = 0

_active_libsumo: "SumoBridge | None" = None  # libsumo runs one simulation per process


@dataclass(frozen=True)
class VehicleTypeSpec:
    """A SUMO vehicle type: dimensions and limits as SUMO sees them."""

    type_id: str
    length_m: float  # [m] bumper to bumper
    width_m: float  # [m]
    min_gap_m: float  # [m] standstill gap SUMO's car-following keeps to a leader
    max_speed_mps: float  # [m/s]
    accel_mps2: float  # [m/s^2]
    decel_mps2: float  # [m/s^2]
    vclass: str = "passenger"
    color_rgba: tuple[int, int, int, int] = (255, 200, 0, 255)
    gui_shape: str = "truck"


# Remote-controlled small AGV. minGap 0.5 m, not SUMO's 2.5 m default: SUMO never follows with it
# (speedMode 0, moved by moveToXY), but insertion checks and SUMO-driven followers' leader
# distances use it, and the two halves of a dual formation run closer than 2.5 m; collisions are
# judged on bodies only (--collision.mingap-factor 0), so minGap must not inflate them either.
SMALL_AGV = VehicleTypeSpec(
    type_id="small_agv", length_m=6.2, width_m=2.5, min_gap_m=0.5,
    max_speed_mps=10.0, accel_mps2=1.0, decel_mps2=6.0,
    vclass="delivery", color_rgba=(255, 200, 0, 255), gui_shape="delivery",
)
# Conventional AGV driven by SUMO itself (baseline): SUMO's car-following uses these numbers.
SINGLE_AGV = VehicleTypeSpec(
    type_id="single_agv", length_m=15.0, width_m=3.0, min_gap_m=2.0,
    max_speed_mps=6.0, accel_mps2=1.0, decel_mps2=3.0,
    vclass="truck", color_rgba=(0, 120, 255, 255), gui_shape="truck",
)


def _ensure_sumo_home() -> str:
    """SUMO_HOME, set from the `eclipse-sumo` wheel when unset (netconvert / XML validation need it)."""
    try:
        from portsim.network.net import ensure_sumo_home  # the project-wide helper, when present
    except ImportError:
        ensure_sumo_home = None
    if ensure_sumo_home is not None:
        home = ensure_sumo_home()
        if home:
            return str(home)
    home = os.environ.get("SUMO_HOME")
    if not home:
        try:
            import sumo  # eclipse-sumo wheel
        except ImportError as exc:
            raise PortsimInputError("SUMO not found: set SUMO_HOME or pip install eclipse-sumo") from exc
        home = sumo.SUMO_HOME
        os.environ["SUMO_HOME"] = home
    return home


def _binary(name: str) -> str:
    """Path of a SUMO program; portsim.network.net.sumo_binary when present."""
    try:
        from portsim.network.net import sumo_binary
    except ImportError:
        sumo_binary = None
    if sumo_binary is not None:
        return str(sumo_binary(name))
    home = _ensure_sumo_home()
    exe = Path(home) / "bin" / name
    if exe.exists():
        return str(exe)
    found = shutil.which(name)
    if found is None:
        raise PortsimInputError(f"SUMO binary '{name}' not found in {exe.parent} or on PATH")
    return found


class SumoBridge:
    """A SUMO run driven step by step from Python. Use as a context manager.

    The constructor only stores the configuration; `start()` / `__enter__` launches SUMO and
    `close()` (always called by `__exit__`, also on exceptions and KeyboardInterrupt) ends it.
    """

    def __init__(
        self,
        net_file: str | os.PathLike,
        *,
        step_length_s: float = 0.1,
        out_dir: str | os.PathLike | None = None,
        seed: int = 42,
        gui: bool = False,
        vehicle_types: Sequence[VehicleTypeSpec] = (SMALL_AGV, SINGLE_AGV),
        lateral_resolution_m: float | None = None,
        sumo_warnings: bool = False,
        extra_options: Mapping[str, Any] | None = None,
        use_traci: bool | None = None,
    ) -> None:
        """
        net_file: a SUMO .net.xml. out_dir: when given, gets `portsim.sumocfg` (the options of
        this run, rerunnable with `sumo -c`), `fcd.xml` and `collisions.xml`.
        lateral_resolution_m: enables SUMO's sublane model; without it SUMO treats every pair of
        vehicles on one lane as longitudinally ordered (side-by-side = collision).
        sumo_warnings: SUMO prints a warning per collision/emergency brake; off by default, the
        collisions are read through `collisions()` anyway.
        extra_options: more SUMO options, {"name": value} without the leading dashes.
        use_traci: talk to SUMO over a traci socket instead of libsumo (default: only with
        gui). Slower per call, but several traci runs can live in one process.
        """
        self.net_file = Path(net_file)
        self.step_length_s = float(step_length_s)  # [s]
        self.out_dir = None if out_dir is None else Path(out_dir)
        self.seed = int(seed)
        self.gui = bool(gui)
        self.vehicle_types = {t.type_id: t for t in vehicle_types}
        self.lateral_resolution_m = lateral_resolution_m
        self.sumo_warnings = bool(sumo_warnings)
        self.extra_options = dict(extra_options or {})
        self.use_traci = self.gui if use_traci is None else bool(use_traci)
        if self.gui and not self.use_traci:
            raise ValueError("sumo-gui needs traci: libsumo has no GUI")
        self._sumo: Any = None  # the libsumo or traci module while running
        self._label: str | None = None  # traci connection label
        self._controlled: set[str] = set()
        self.sumocfg_file: Path | None = None
        self.fcd_file: Path | None = None

    # ----- life cycle -------------------------------------------------------------------------
    def sumo_options(self) -> dict[str, str]:
        """The SUMO options of this run, name -> value (also what goes into the .sumocfg)."""
        opts: dict[str, str] = {
            "net-file": str(self.net_file.resolve()),
            "step-length": repr(self.step_length_s),
            "seed": str(self.seed),
            # warn, not teleport: a remote-controlled vehicle must stay where we put it, and
            # teleporting would hide collisions; we read them from getCollisions instead.
            "collision.action": "warn",
            "collision.check-junctions": "true",  # shape overlap inside junctions too
            "collision.mingap-factor": "0",  # physical contact only, minGap not counted
            "time-to-teleport": "-1",  # no silent jam teleports
            "no-step-log": "true",
        }
        if not self.sumo_warnings:
            opts["no-warnings"] = "true"
        if self.lateral_resolution_m is not None:
            opts["lateral-resolution"] = repr(float(self.lateral_resolution_m))
        if self.out_dir is not None:
            opts["fcd-output"] = str((self.out_dir / "fcd.xml").resolve())
            opts["collision-output"] = str((self.out_dir / "collisions.xml").resolve())
        if self.gui:
            opts["start"] = "true"  # no click on "play"
            opts["quit-on-end"] = "true"
        for name, value in self.extra_options.items():
            if isinstance(value, bool):
                value = "true" if value else "false"
            opts[str(name).lstrip("-")] = str(value)
        return opts

    def _write_sumocfg(self, opts: Mapping[str, str]) -> Path:
        assert self.out_dir is not None
        self.out_dir.mkdir(parents=True, exist_ok=True)
        root = ET.Element("configuration")
        root.append(ET.Comment(
            " written by portsim.sumo.bridge; vehicle types and vehicles are added through the "
            "API at run time, so rerunning this file shows the network and options only "))
        for name, value in opts.items():
            if name.endswith("-output") and Path(value).parent == self.out_dir.resolve():
                value = Path(value).name  # SUMO reads paths in a .sumocfg relative to the file
            ET.SubElement(root, name, value=value)
        ET.indent(root)
        path = self.out_dir / "portsim.sumocfg"
        ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
        return path

    def start(self) -> "SumoBridge":
        """Launch SUMO (idempotent while running) and register the vehicle types."""
        global _active_libsumo
        if self._sumo is not None:
            return self
        if not self.net_file.is_file():
            raise PortsimInputError(f"{self.net_file}: SUMO network file not found")
        opts = self.sumo_options()
        binary = _binary("sumo-gui" if self.gui else "sumo")  # also sets SUMO_HOME
        if self.out_dir is not None:
            self.sumocfg_file = self._write_sumocfg(opts)
            self.fcd_file = Path(opts["fcd-output"])
        cmd = [binary]
        for name, value in opts.items():
            cmd += [f"--{name}", value]
        if self.use_traci:
            import traci  # socket client, same API as libsumo

            self._label = f"portsim-{id(self)}"
            traci.start(cmd, label=self._label)
            self._sumo = traci.getConnection(self._label)
        else:
            import libsumo

            if _active_libsumo is not None:
                raise RuntimeError("libsumo runs one simulation per process: close the other SumoBridge first")
            try:
                libsumo.start(cmd)
            except BaseException:
                try:
                    libsumo.close()
                except Exception:
                    pass
                raise
            self._sumo = libsumo
            _active_libsumo = self
        try:
            for spec in self.vehicle_types.values():
                self._add_type(spec)
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        """End SUMO and flush its outputs. Safe to call repeatedly and after a failed start."""
        global _active_libsumo
        sumo, self._sumo = self._sumo, None
        if sumo is None:
            return
        try:
            sumo.close()
        finally:
            if _active_libsumo is self:
                _active_libsumo = None
            self._controlled.clear()

    def __enter__(self) -> "SumoBridge":
        return self.start()

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    @property
    def running(self) -> bool:
        return self._sumo is not None

    @property
    def api(self) -> Any:
        """The libsumo / traci module (escape hatch; prefer the methods here)."""
        if self._sumo is None:
            raise RuntimeError("SumoBridge is not running: use `with SumoBridge(...)` or start()")
        return self._sumo

    # ----- vehicles ---------------------------------------------------------------------------
    def _add_type(self, spec: VehicleTypeSpec) -> None:
        vt = self.api.vehicletype
        vt.copy("DEFAULT_VEHTYPE", spec.type_id)
        vt.setLength(spec.type_id, spec.length_m)
        vt.setWidth(spec.type_id, spec.width_m)
        vt.setMinGap(spec.type_id, spec.min_gap_m)
        vt.setMaxSpeed(spec.type_id, spec.max_speed_mps)
        vt.setAccel(spec.type_id, spec.accel_mps2)
        vt.setDecel(spec.type_id, spec.decel_mps2)
        vt.setVehicleClass(spec.type_id, spec.vclass)
        vt.setColor(spec.type_id, spec.color_rgba)
        vt.setShapeClass(spec.type_id, spec.gui_shape)

    def add_vehicle_type(self, spec: VehicleTypeSpec) -> None:
        self.vehicle_types[spec.type_id] = spec
        self._add_type(spec)

    def add_vehicle(
        self,
        veh_id: str,
        type_id: str,
        route_edges: Sequence[str],
        depart_pos_m: float = 0.0,
        controlled: bool = True,
        depart_lane: int | str = "first",
    ) -> None:
        """Add a vehicle departing now on route `route_edges` (edge ids).

        It enters the network at the next `step()`; a controlled vehicle placed before that
        step is inserted at the placed pose. Controlled vehicles get speedMode 0 and
        laneChangeMode 0 (module constants say why).
        """
        if type_id not in self.vehicle_types:
            raise PortsimInputError(f"vehicle '{veh_id}': unknown type '{type_id}' (known: {sorted(self.vehicle_types)})")
        if not route_edges:
            raise PortsimInputError(f"vehicle '{veh_id}': empty route")
        api = self.api
        self._n_routes = getattr(self, "_n_routes", 0) + 1
        route_id = f"route_{veh_id}_{self._n_routes}"  # unique: a vehicle may leave and come back
        api.route.add(route_id, list(route_edges))
        api.vehicle.add(veh_id, route_id, typeID=type_id, depart="now",
                        departPos=repr(float(depart_pos_m)), departLane=str(depart_lane), departSpeed="0")
        if controlled:
            api.vehicle.setSpeedMode(veh_id, SPEED_MODE_REMOTE)
            api.vehicle.setLaneChangeMode(veh_id, LANE_CHANGE_MODE_REMOTE)
            self._controlled.add(veh_id)

    def remove_vehicle(self, veh_id: str) -> None:
        self.api.vehicle.remove(veh_id)
        self._controlled.discard(veh_id)

    def vehicle_ids(self) -> list[str]:
        """Vehicles in the network now (not those still waiting for insertion)."""
        return list(self.api.vehicle.getIDList())

    def place(
        self,
        veh_ids: Sequence[str],
        front_x_m,
        front_y_m,
        heading_rad,
        edge_ids: Sequence[str] | None = None,
        lane_indices: Sequence[int] | None = None,
        speed_mps=None,
    ) -> None:
        """Put each vehicle's front-bumper centre at (x, y) [m] with heading [rad, maths].

        moveToXY with keepRoute=2 (exact pose, any lane) and the angle in navigational degrees,
        so SUMO's angle is ours and not the lane's. The pose shows in SUMO's state and outputs
        of the next `step()`. edge_ids / lane_indices are optional lane-matching hints.
        speed_mps, when given, is written with setPreviousSpeed so SUMO's speed (FCD, getSpeed)
        is the controller's rather than SUMO's estimate from the displacement.
        """
        x = np.asarray(front_x_m, dtype=float).reshape(-1)
        y = np.asarray(front_y_m, dtype=float).reshape(-1)
        nav = np.asarray(math_to_nav_deg(np.asarray(heading_rad, dtype=float)), dtype=float).reshape(-1)
        n = len(veh_ids)
        if not (x.size == y.size == nav.size == n):
            raise ValueError(f"place: {n} ids but {x.size}, {y.size}, {nav.size} x/y/heading values")
        speeds = None if speed_mps is None else np.broadcast_to(np.asarray(speed_mps, dtype=float), (n,))
        move = self.api.vehicle.moveToXY
        set_prev = self.api.vehicle.setPreviousSpeed
        for k, vid in enumerate(veh_ids):
            edge = "" if edge_ids is None else edge_ids[k]
            lane = -1 if lane_indices is None else int(lane_indices[k])
            move(vid, edge, lane, float(x[k]), float(y[k]), float(nav[k]), KEEP_ROUTE_EXACT, MATCH_THRESHOLD_M)
            if speeds is not None:
                set_prev(vid, float(speeds[k]))

    # ----- stepping and reading ---------------------------------------------------------------
    def step(self) -> float:
        """Advance one SUMO step; returns the new time [s]."""
        self.api.simulationStep()
        return self.time_s

    @property
    def time_s(self) -> float:
        return float(self.api.simulation.getTime())

    def positions(self, veh_ids: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(front_x_m, front_y_m, heading_rad) arrays as of the last step."""
        v = self.api.vehicle
        xy = np.array([v.getPosition(i) for i in veh_ids], dtype=float).reshape(-1, 2)
        nav = np.array([v.getAngle(i) for i in veh_ids], dtype=float)
        return xy[:, 0], xy[:, 1], np.asarray(nav_deg_to_math(nav), dtype=float)

    def speeds(self, veh_ids: Sequence[str]) -> np.ndarray:
        """Speed [m/s] of each vehicle in the last step."""
        return np.array([self.api.vehicle.getSpeed(i) for i in veh_ids], dtype=float)

    def lane_of(self, veh_id: str) -> str:
        return str(self.api.vehicle.getLaneID(veh_id))

    def lane_length_m(self, lane_id: str) -> float:
        return float(self.api.lane.getLength(lane_id))

    def lane_occupancy(self, lane_ids: Iterable[str] | None = None) -> dict[str, float]:
        """Lane id -> occupied fraction (sum of vehicle lengths / lane length) in the last step."""
        lane = self.api.lane
        ids = lane.getIDList() if lane_ids is None else lane_ids
        return {lid: float(lane.getLastStepOccupancy(lid)) for lid in ids}

    def collisions(self) -> list[tuple[float, str, str, str]]:
        """SUMO's collisions of the last step: (time_s, collider, victim, type)."""
        t = self.time_s
        return [(t, c.collider, c.victim, c.type) for c in self.api.simulation.getCollisions()]

    # ----- SUMO-driven vehicles (the 15 m AGV baseline) ----------------------------------------
    # Appended for portsim.terminal.baseline: vehicles SUMO drives itself (controlled=False), routed with
    # explicit edge lists and held at handover points by SUMO stops that the caller ends.
    def set_route(self, veh_id: str, route_edges: Sequence[str]) -> None:
        """Replace the vehicle's route; the first edge must be the one it is on."""
        self.api.vehicle.setRoute(veh_id, list(route_edges))

    def set_stop(self, veh_id: str, edge_id: str, end_pos_m: float, lane_index: int = 0,
                 duration_s: float | None = None, parking: bool = False, start_pos_m: float | None = None,
                 until_s: float | None = None) -> None:
        """Add a stop with the vehicle's front at `end_pos_m` on lane `lane_index` of `edge_id`
        (reached anywhere in [start_pos_m, end_pos_m]). parking=True: SUMO's parking flag, the
        vehicle leaves the lane while it stands (others pass). Without duration/until the stop
        lasts until `resume`."""
        kwargs: dict[str, Any] = {"pos": float(end_pos_m), "laneIndex": int(lane_index), "flags": 1 if parking else 0,
                                  "duration": 1e9 if duration_s is None and until_s is None else
                                  (float(duration_s) if duration_s is not None else -1.0)}
        if start_pos_m is not None:
            kwargs["startPos"] = float(start_pos_m)
        if until_s is not None:
            kwargs["until"] = float(until_s)
        self.api.vehicle.setStop(veh_id, edge_id, **kwargs)

    def clear_next_stop(self, veh_id: str) -> None:
        """Drop the vehicle's next (not yet reached) stop, if any."""
        if self.api.vehicle.getStops(veh_id, 1):
            self.api.vehicle.replaceStop(veh_id, 0, "")

    def resume(self, veh_id: str) -> None:
        """End the stop the vehicle stands at."""
        self.api.vehicle.resume(veh_id)

    def is_stopped(self, veh_id: str) -> bool:
        return bool(self.api.vehicle.isStopped(veh_id))

    def is_stopped_parking(self, veh_id: str) -> bool:
        return bool(self.api.vehicle.isStoppedParking(veh_id))

    def stop_state(self, veh_id: str) -> int:
        """SUMO's stop state bits (1 stopped, 2 parking, 4 triggered, ...)."""
        return int(self.api.vehicle.getStopState(veh_id))

    def vehicle_lane_position(self, veh_id: str) -> tuple[str, int, float]:
        """(road id, lane index, front position along the lane [m]); road ids of junction-internal
        lanes start with ':'."""
        v = self.api.vehicle
        return str(v.getRoadID(veh_id)), int(v.getLaneIndex(veh_id)), float(v.getLanePosition(veh_id))

    def emergency_stopping_ids(self) -> list[str]:
        """Vehicles that braked harder than their decel in the last step (SUMO's emergency braking)."""
        return list(self.api.simulation.getEmergencyStoppingVehiclesIDList())
