"""The sweep's only door into the terminal layer: one scenario, overridden, run for one fleet.

Everything the sweep knows about terminal runs is here, so a rebuild of `portsim.terminal`
changes this file and nothing else of the sweep:

* a scenario is loaded by the terminal's own loader (`load_terminal_scenario`) after the
  overrides are applied to the raw TOML, so an override is validated exactly like a file;
* the seed and the duration go through the loader's own `seed` / `duration_s` arguments (what
  `portsim run --seed / --duration` do);
* a fleet runs through `portsim.terminal.run` (`run_fleet`, then `fleet_kpis`);
  without FCD asked for, SUMO gets no output folder, so it writes no files at all.
"""
from __future__ import annotations

import shutil
import tempfile
import tomllib
from pathlib import Path
from typing import Any, Mapping

from portsim.sweep.overrides import apply_overrides, dumps
from portsim.util.errors import PortsimInputError

FLEETS = ("dual", "single")  # the terminal's fleet names, in comparison.csv order
SIZE_KEYS = {"dual": "fleets.small_agvs", "single": "fleets.single_agvs"}  # the scenario key of each fleet's size
# scenario keys holding a path relative to the scenario file; made absolute when the overridden
# scenario is written elsewhere ("network" only when it has a slash: a bare name is looked up)
_PATH_KEYS = (("network",), ("workload", "jobs_csv"))


def kpi_columns() -> list[tuple[str, str]]:
    """(metric, unit) of every KPI of comparison.csv, in its order."""
    from portsim.terminal.kpis import METRICS

    return list(METRICS)


def resolve_scenario(name_or_path: str, relative_to: Path | None = None) -> Path:
    """A scenario name (looked up like `portsim run` does) or a .toml path (relative to
    `relative_to`, the sweep file's folder, when not absolute)."""
    from portsim.terminal.scenario import resolve_scenario as resolve

    p = Path(name_or_path)
    if p.suffix == ".toml" and not p.is_absolute() and relative_to is not None:
        p = relative_to / p
    return resolve(str(p))


def _absolute_paths(raw: dict, scenario_dir: Path) -> None:
    for parts in _PATH_KEYS:
        node = raw
        for p in parts[:-1]:
            node = node.get(p) if isinstance(node, dict) else None
        if not isinstance(node, dict) or not isinstance(node.get(parts[-1]), str):
            continue
        value = node[parts[-1]]
        if parts == ("network",) and "/" not in value:
            continue
        if not Path(value).is_absolute():
            node[parts[-1]] = str((scenario_dir / value).resolve())


def load_scenario(path: Path, overrides: Mapping[str, Any], seed: int | None = None, duration_s: float | None = None):
    """(config, net, scenario_id) of the scenario at `path` with `overrides` applied.

    Errors are the loader's, one line, naming the scenario file "with" the overrides."""
    from portsim.terminal.scenario import load_terminal_scenario

    path = Path(path)
    if not overrides:
        config, net, sid = load_terminal_scenario(path, duration_s=duration_s, seed=seed)
        return _checked(path, config), net, sid
    try:
        raw = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError):
        return load_terminal_scenario(path, duration_s=duration_s, seed=seed)  # its own message
    try:
        raw = apply_overrides(raw, overrides)
    except ValueError as exc:
        raise PortsimInputError(f"{path}: {exc}") from None
    _absolute_paths(raw, path.parent)
    tmp = Path(tempfile.mkdtemp(prefix="portsim-sweep-"))
    try:
        tmp_path = tmp / path.name
        tmp_path.write_text(dumps(raw))
        try:
            config, net, sid = load_terminal_scenario(tmp_path, duration_s=duration_s, seed=seed)
        except PortsimInputError as exc:
            with_ = ", ".join(f"{k} = {v!r}" for k, v in overrides.items())
            raise PortsimInputError(str(exc).replace(str(tmp_path), f"{path} (with {with_})")) from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return _checked(path, config), net, sid


def _checked(path: Path, config):
    if config.workload is None:
        raise PortsimInputError(f"{path}: workload: missing table (a sweep runs terminal operations)")
    return config


def gross_rate_moves_per_h(config) -> float:
    """[moves/h] the cranes' summed gross rate: the terminal's rate if no crane ever waits."""
    return float(sum(c.gross_rate_moves_per_h for c in config.workload.cranes))


def n_cranes(config) -> int:
    return len(config.workload.cranes)


def run_fleet(path: Path, overrides: Mapping[str, Any], seed: int, duration_s: float | None, fleet: str,
              logs: bool = False, fcd: bool = False) -> dict:
    """One fleet's run. Returns {"metrics": {kpi: value}, "kpis": the full KPI dict,
    "gross_rate_moves_per_h", "cranes", "fleet_size", "logs": {name: DataFrame} (when asked),
    "fcd_xml": bytes or None (when asked)}."""
    from portsim.terminal.run import fleet_kpis, run_fleet as run_one

    if fleet not in FLEETS:
        raise ValueError(f"unknown fleet {fleet!r} (known: {', '.join(FLEETS)})")
    config, net, _ = load_scenario(path, overrides, seed=seed, duration_s=duration_s)
    sumo_dir = Path(tempfile.mkdtemp(prefix="portsim-sumo-")) if fcd else None
    try:
        config = config.of_fleet(fleet)
        r = run_one(config, net, sumo_dir)
        fcd_xml = (sumo_dir / "fcd.xml").read_bytes() if fcd else None
    finally:
        if sumo_dir is not None:
            shutil.rmtree(sumo_dir, ignore_errors=True)
    kpis = fleet_kpis(r, config, net)
    out_logs = {}
    if logs:
        out_logs = {"jobs": r.ops.jobs_frame(), "dockings": r.dockings, "lanes": r.lanes, "collisions": r.collisions,
                    "emergency_stops": r.emergency_stops, "faults": r.faults}
        if r.formations is not None:
            out_logs["formations"] = r.formations
    return {"metrics": dict(kpis["metrics"]), "kpis": kpis, "gross_rate_moves_per_h": gross_rate_moves_per_h(config),
            "cranes": n_cranes(config), "fleet_size": config.fleet_size(fleet), "logs": out_logs, "fcd_xml": fcd_xml}
