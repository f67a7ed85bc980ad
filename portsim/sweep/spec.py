"""Sweep files (`sweeps/NAME.toml`) -> a validated `Sweep`: points x seeds x fleets = runs.

    id = "fleet_size"
    description = "..."
    scenario = "terminal_a"          # a scenario name, or a .toml path relative to this file
    fleets = ["dual", "single"]      # which fleets run [default: both]
    seeds = 5                        # a count (seeds 1..5) or a list ([3, 8, 21])
    duration_s = 3600.0              # simulated seconds [default: the scenario's]

    [sizes]                          # each fleet on its own sizes [AGVs]: a fleet runs only over its own
    dual = [16, 24, 32]              # fleets.small_agvs
    single = [8, 12, 16, 20]         # fleets.single_agvs

    [[axis]]                         # (or, tied: one axis; keys in one [[axis]] move together)
    fleets.single_agvs = [8, 12, 16]
    fleets.small_agvs = [16, 24, 32]

    [outputs]                        # per-run logs, off by default (sized for many runs)
    logs = false                     # jobs, dockings, lanes, collisions, ... CSVs per run
    fcd = false                      # SUMO's fcd.xml per run

    [figures]
    x = "fleets.single_agvs"         # the x axis of the figures [default: first key of the first axis;
                                     # with [sizes]: "fleet_size", each fleet's own AGVs]
    x_label = "single AGVs"

Axes multiply (every combination is a point). With `[sizes]` a point runs one fleet: each
fleet's points are its sizes times the other axes, so no run of one fleet is repeated for each
size of the other; without it every point runs every fleet. An axis key is a dotted scenario key
(`portsim.sweep.overrides`), written bare or quoted (`"cranes.*.handling_s"`). Every point's
scenario is loaded once here, so a bad value stops the sweep before it starts, with the
loader's message. Strict like scenarios: one line naming the file and the key, exit 2.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from portsim.config.bounds import DURATION_MAX_S, SEED_MAX, SEEDS_MAX
from portsim.config.sections import read_id
from portsim.config.tables import Table
from portsim.sweep import adapter
from portsim.util.errors import PortsimInputError
from portsim.util.resources import resolve_toml

FLEET_SIZE_X = "fleet_size"  # the x of a [sizes] sweep: each fleet's own AGVs (runs.csv's fleet_size)
RUN_FORMAT = 1  # part of every run key: bump when a stored run's meaning changes
_RESERVED = {"simulation.seed": "seeds", "simulation.duration_s": "duration_s"}  # set by the sweep itself
_SCALARS = (bool, int, float, str)


@dataclass(frozen=True)
class Axis:
    keys: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]  # values[i][j]: key j at step i
    fleet: str | None = None  # None: every fleet runs over it; else only this fleet ([sizes])


@dataclass(frozen=True)
class Run:
    """One fleet's run at one point and seed. `key` names its folder under runs/."""

    key: str
    point: int
    overrides: tuple[tuple[str, Any], ...]
    seed: int
    fleet: str
    scenario: str  # absolute path of the base scenario file
    duration_s: float | None
    logs: bool = False
    fcd: bool = False

    def to_dict(self) -> dict:
        return {"key": self.key, "point": self.point, "overrides": [list(o) for o in self.overrides], "seed": self.seed,
                "fleet": self.fleet, "scenario": self.scenario, "duration_s": self.duration_s, "logs": self.logs,
                "fcd": self.fcd}


@dataclass(frozen=True)
class Sweep:
    path: Path
    sweep_id: str
    description: str
    scenario: Path
    scenario_sha256: str
    axes: tuple[Axis, ...]
    seeds: tuple[int, ...]
    fleets: tuple[str, ...]
    duration_s: float | None
    logs: bool
    fcd: bool
    x_key: str | None
    x_label: str | None

    @property
    def axis_keys(self) -> list[str]:
        return [k for a in self.axes for k in a.keys]

    @property
    def sized(self) -> bool:
        """Each fleet on its own size axis (`[sizes]`): a point runs one fleet."""
        return any(a.fleet is not None for a in self.axes)

    def _plan(self) -> list[tuple[dict[str, Any], tuple[str, ...]]]:
        """(overrides, fleets run there) per point: with [sizes], fleet by fleet (in FLEETS order)
        its sizes times the shared axes; else the axes' product, every fleet at every point."""
        shared = [a for a in self.axes if a.fleet is None]
        if not self.sized:
            return [(p, self.fleets) for p in _product(shared)]
        return [(p, (f,)) for f in self.fleets for p in _product([a for a in self.axes if a.fleet == f] + shared)]

    def points(self) -> list[dict[str, Any]]:
        """{dotted key: value} per point, axes multiplied in file order (last axis fastest)."""
        return [p for p, _ in self._plan()]

    def point_fleets(self) -> list[tuple[str, ...]]:
        """The fleets that run at each point (one with [sizes], all of `fleets` without)."""
        return [f for _, f in self._plan()]

    def size_keys(self) -> list[str]:
        """The fleet-size keys the sweep moves ([sizes], or a fleet's size key on an [[axis]])."""
        return [k for k in adapter.SIZE_KEYS.values() if k in self.axis_keys]

    def runs(self) -> list[Run]:
        """Every run, ordered by point, seed, fleet."""
        out = []
        for i, (point, fleets) in enumerate(self._plan()):
            for seed in self.seeds:
                for fleet in fleets:
                    overrides = tuple(point.items())
                    out.append(Run(self._key(overrides, seed, fleet), i, overrides, seed, fleet, str(self.scenario),
                                   self.duration_s, self.logs, self.fcd))
        return out

    def _key(self, overrides, seed: int, fleet: str) -> str:
        ident = {"format": RUN_FORMAT, "scenario_sha256": self.scenario_sha256, "overrides": sorted(map(list, overrides)),
                 "seed": seed, "fleet": fleet, "duration_s": self.duration_s, "logs": self.logs, "fcd": self.fcd}
        digest = hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:12]
        return f"{fleet}-s{seed}-{digest}"

    def with_options(self, seeds: int | None = None, duration_s: float | None = None) -> "Sweep":
        """`--seeds N` (seeds 1..N) and `--duration S` in place of the file's."""
        if seeds is not None and not 1 <= seeds <= SEEDS_MAX:
            raise PortsimInputError(f"--seeds: must be in 1..{SEEDS_MAX} (got {seeds})")
        if duration_s is not None and not 0 < duration_s <= DURATION_MAX_S:
            raise PortsimInputError(f"--duration: must be in (0, {DURATION_MAX_S:g}] s (got {duration_s})")
        return replace(self, seeds=self.seeds if seeds is None else tuple(range(1, seeds + 1)),
                       duration_s=self.duration_s if duration_s is None else float(duration_s))


def _product(axes: list[Axis]) -> list[dict[str, Any]]:
    out = []
    for combo in itertools.product(*[a.values for a in axes]):
        point: dict[str, Any] = {}
        for axis, values in zip(axes, combo):
            point.update(zip(axis.keys, values))
        out.append(point)
    return out


def resolve_sweep(name_or_path: str) -> Path:
    """`fleet_size` -> sweeps/fleet_size.toml (working directory first, then the shipped ones);
    a path to a .toml file is taken as it is."""
    return resolve_toml("sweeps", name_or_path, "sweep")


def _flatten(data: dict, prefix: str = "") -> list[tuple[str, Any]]:
    out = []
    for k, v in data.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out += _flatten(v, key + ".") if v else [(key, v)]
        else:
            out.append((key, v))
    return out


def _axis(path: Path, i: int, row: Any, seen: set[str], sized: frozenset[str] = frozenset()) -> Axis:
    t = Table(path, row, f"axis.{i}")
    items = _flatten(t.data)
    if not items:
        raise PortsimInputError(f"{path}: [axis.{i}]: empty axis (give one or more dotted scenario keys with value lists)")
    length = None
    for key, values in items:
        if key in _RESERVED:
            raise t.err(key, f"set by the sweep itself: use the sweep's {_RESERVED[key]}")
        if key in seen:
            raise t.err(key, "already on [sizes] (each fleet's own sizes)" if key in sized else "already on another axis")
        seen.add(key)
        if not isinstance(values, list) or not values:
            raise t.err(key, f"expected a non-empty list of values, got {values!r}")
        for v in values:
            if not isinstance(v, _SCALARS):
                raise t.err(key, f"values must be numbers, strings or booleans, got {v!r}")
        if len(set(map(repr, values))) != len(values):
            raise t.err(key, f"repeated value in {values!r}")
        if length is None:
            length, first = len(values), key
        elif len(values) != length:
            raise t.err(key, f"{len(values)} values, but {first} on the same axis has {length} (keys on one axis move together)")
    keys = tuple(k for k, _ in items)
    return Axis(keys, tuple(tuple(items[j][1][s] for j in range(len(items))) for s in range(length)))


def _sizes(top: Table, fleets: list[str], seen: set[str]) -> tuple[Axis, ...]:
    """`[sizes]`: {fleet: [AGVs, ...]} -> one axis per fleet on its size key, that fleet's only."""
    if "sizes" not in top.data:
        return ()
    t = top.sub("sizes", {})
    unknown = sorted(set(t.data) - set(adapter.FLEETS))
    if unknown:
        raise t.err(unknown[0], f"unknown fleet (known: {', '.join(adapter.FLEETS)})")
    axes = []
    for fleet in adapter.FLEETS:
        if fleet not in t.data:
            if fleet in fleets:
                raise t.err(fleet, f"missing: every fleet of fleets = {fleets!r} needs its sizes")
            continue
        if fleet not in fleets:
            raise t.err(fleet, f"not one of fleets = {fleets!r}")
        values = t.get(fleet, list)
        if not values or not all(isinstance(v, int) and not isinstance(v, bool) for v in values):
            raise t.err(fleet, f"expected a non-empty list of whole numbers of AGVs, got {values!r}")
        if len(set(values)) != len(values):
            raise t.err(fleet, f"repeated size in {values!r}")
        key = adapter.SIZE_KEYS[fleet]
        seen.add(key)
        axes.append(Axis((key,), tuple((v,) for v in values), fleet))
    t.done()
    return tuple(axes)


def _seeds(top: Table) -> tuple[int, ...]:
    top.seen.add("seeds")
    v = top.data.get("seeds", 1)
    if isinstance(v, int) and not isinstance(v, bool):
        if not 1 <= v <= SEEDS_MAX:
            raise top.err("seeds", f"a count must be in 1..{SEEDS_MAX} (got {v})")
        return tuple(range(1, v + 1))
    if isinstance(v, list) and v:
        if len(v) > SEEDS_MAX:
            raise top.err("seeds", f"{len(v)} seeds: at most {SEEDS_MAX}")
        if not all(isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= SEED_MAX for s in v):
            raise top.err("seeds", f"expected integers in 0..{SEED_MAX} (SUMO's seeds), got {v!r}")
        if len(set(v)) != len(v):
            raise top.err("seeds", f"repeated seed in {v!r}")
        return tuple(v)
    raise top.err("seeds", f"expected a count or a non-empty list of seeds, got {v!r}")


def load_sweep(path: Path, seeds: int | None = None, duration_s: float | None = None, check_points: bool = True) -> Sweep:
    """Read and validate a sweep file; with `check_points`, load every point's scenario too."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise PortsimInputError(f"{path}: sweep file not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise PortsimInputError(f"{path}: not valid TOML: {exc}") from None
    top = Table(path, raw, "")
    sweep_id = read_id(top)  # a folder's name, as a scenario's id
    description = top.get("description", str, "")
    scenario_name = top.get("scenario", str, check=bool, what="a scenario name or .toml path")
    try:
        scenario = adapter.resolve_scenario(scenario_name, relative_to=path.parent).resolve()
    except PortsimInputError as exc:
        raise top.err("scenario", str(exc)) from None
    fleets = top.get("fleets", list, list(adapter.FLEETS))
    if not fleets or any(f not in adapter.FLEETS for f in fleets) or len(set(fleets)) != len(fleets):
        raise top.err("fleets", f"expected a non-empty list of distinct fleets from {', '.join(adapter.FLEETS)}, got {fleets!r}")
    fleets = [f for f in adapter.FLEETS if f in fleets]  # one order, whatever the file's
    seed_list = _seeds(top)
    dur = top.get("duration_s", float, None, lambda v: 0 < v <= DURATION_MAX_S, f"in (0, {DURATION_MAX_S:g}] s")
    seen: set[str] = set()
    if "fleets" not in top.data and isinstance(top.data.get("sizes"), dict):
        fleets = [f for f in adapter.FLEETS if f in top.data["sizes"]] or fleets  # the fleets sized
    axes = _sizes(top, fleets, seen)
    rows = top.get("axis", list, [])
    sized = frozenset(seen)
    axes += tuple(_axis(path, i, row, seen, sized) for i, row in enumerate(rows))
    outputs = top.sub("outputs", {})
    logs = outputs.get("logs", bool, False)
    fcd = outputs.get("fcd", bool, False)
    outputs.done()
    figs = top.sub("figures", {})
    if any(a.fleet for a in axes):
        x_key = figs.get("x", str, FLEET_SIZE_X, lambda v: v == FLEET_SIZE_X,
                         f'"{FLEET_SIZE_X}" with [sizes] (each fleet against its own sizes)')
    else:
        keys = [k for a in axes for k in a.keys]
        x_key = figs.get("x", str, keys[0] if keys else None, lambda v: v in keys,
                         f"one of the axis keys ({', '.join(keys)})")
    x_label = figs.get("x_label", str, None)
    figs.done()
    top.done()
    sweep = Sweep(path, sweep_id, description, scenario, hashlib.sha256(scenario.read_bytes()).hexdigest(), axes,
                  seed_list, tuple(fleets), dur, logs, fcd, x_key, x_label).with_options(seeds, duration_s)
    if check_points:
        for i, (point, runs_here) in enumerate(zip(sweep.points(), sweep.point_fleets())):
            try:
                adapter.load_scenario(scenario, point, seed=sweep.seeds[0], duration_s=sweep.duration_s)
            except PortsimInputError as exc:
                f = runs_here[0]
                where = f"[sizes] {f} = {point[adapter.SIZE_KEYS[f]]}" if sweep.sized else f"point {i}"
                raise PortsimInputError(f"{path}: {where}: {exc}") from None
    return sweep
