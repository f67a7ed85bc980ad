"""Paper scenario files (TOML) -> validated `PaperScenario` objects.

Strict: an unknown key, a wrong type, a negative or inconsistent value raises
PortsimInputError with one line naming the file and the key. Angles may be written in radians
or as "pi/4", "-pi/20", "0.5*pi".
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path


from portsim.core.controllers import CONTROLLER_NAMES, REGISTRY
from portsim.config.sections import (check_within_limits, read_duration, read_gains, read_id, read_limits, read_noise, read_seed,
                                     read_supervisor, read_vehicle)
from portsim.core.noise import NoiseConfig
from portsim.util.errors import PortsimInputError
from portsim.util.resources import shipped_dir
from portsim.config.tables import NON_NEG, POSITIVE, Table, read_toml
from portsim.paper.simulation import FORMATION_MODES, Fault, PairConfig
from portsim.core.plans import LeaderPlan, Segment

PAPER_SCENARIO_DIR = shipped_dir("scenarios") / "paper"
MAX_STEPS = 1e6  # [simulation] duration_s / dt_s at most (the shipped maximum is 3e4, S2a)
MIGRATED = {"sensors": "position_noise_m -> position_std_m, heading_noise_deg -> heading_std_deg",
            "actuators": "delay_s"}  # sections of earlier scenario files, now in [noise]
NO_SHAPING = "none"  # [controllers.X] reference_yaw_accel_radps2 = "none": the plan as written (the paper's steps)
MAX_SAMPLES = 1e7  # steps x pairs at most: each is a row of every state array (S3-noisy: 1.5e5)



@dataclass(frozen=True)
class PaperScenario:
    scenario_id: str
    description: str
    source: Path
    config: PairConfig  # controller / gains filled per run
    controllers: dict[str, dict]  # name -> gains
    ang_accel_implied: bool
    formed_band_m: float
    turn_window_s: tuple[float, float] | None
    paper: dict[str, dict[str, float]] = field(default_factory=dict)  # controller -> metric -> value
    n_pairs: int = 1  # [simulation] pairs: independent runs (noise seeds) in one vectorised simulation
    # controller -> its own reference settings (PairConfig fields formation_mode, reference_yaw_accel_radps2):
    # what its section sets, else the scenario's [formation] mode, else the law's own; the shaping, where
    # unset, is PairConfig's rule (half the angular-acceleration limit)
    reference: dict[str, dict] = field(default_factory=dict)

    def config_for(self, controller: str, **overrides) -> PairConfig:
        from dataclasses import replace
        fields = {**self.reference.get(controller, {}), **overrides}
        return replace(self.config, controller=controller, gains=self.controllers[controller], **fields)




def load_paper_scenario(path: Path) -> PaperScenario:
    path = Path(path)
    raw = read_toml(path)
    top = Table(path, raw, "")
    scenario_id = read_id(top)
    description = top.get("description", str, "")

    sim = top.sub("simulation")
    dt_s = sim.get("dt_s", float, 0.01, *POSITIVE)
    duration_s = read_duration(sim)
    n_pairs = sim.get("pairs", int, 1, lambda v: 1 <= v <= 1000, "in 1..1000")
    noise_seed = read_seed(sim, default=0)  # the [noise] draws (pair i of M: its own stream)
    sim.done()
    if duration_s < 10 * dt_s:
        raise sim.err("duration_s", f"must be at least 10 steps of dt_s={dt_s}")
    if duration_s / dt_s > MAX_STEPS:
        raise sim.err("duration_s", f"{duration_s / dt_s:.3g} steps of dt_s={dt_s}: at most {MAX_STEPS:g}")
    if duration_s / dt_s * n_pairs > MAX_SAMPLES:
        raise sim.err("pairs", f"{n_pairs} pairs x {duration_s / dt_s:.3g} steps: at most {MAX_SAMPLES:g} samples")

    body = read_vehicle(top)
    limits, implied = read_limits(top, body.wheelbase_m, implied_allowed=True)
    v_max = limits.speed_max_mps

    form = top.sub("formation", {})
    spacing_m = form.get("spacing_m", float, 12.2, *POSITIVE)
    if spacing_m <= body.length_m:
        raise form.err("spacing_m", f"{spacing_m:g} does not exceed the AGV's length from [vehicle] ({body.length_m:g} m = "
                                    "wheelbase_m + front_overhang_m + rear_overhang_m): the pair's bodies would overlap")
    mode_set = "mode" in form.data
    mode = form.get("mode", str, "rigid", lambda v: v in FORMATION_MODES, " or ".join(map(repr, FORMATION_MODES)))
    dock_blend_m = form.get("dock_blend_m", float, None, *POSITIVE) if "dock_blend_m" in form.data else None
    form.done()

    for old, keys in MIGRATED.items():
        if old in raw:
            raise PortsimInputError(f"{path}: [{old}]: is now [noise] ({keys}; the seed is [simulation] seed)")
    noise = read_noise(top, NoiseConfig(), dt_s)  # paper scenarios: no noise unless asked

    poses = {}
    for who in ("leader", "follower"):
        t = top.sub(who)
        poses[who] = (t.pose("pose"), t.get("speed_mps", float, 0.0, *NON_NEG))
        if poses[who][1] > v_max:
            raise t.err("speed_mps", f"exceeds [limits] speed_max_mps ({v_max})")
        t.done()

    top.seen.add("plan")
    plan_rows = raw.get("plan")
    if not isinstance(plan_rows, list) or not plan_rows:
        raise top.err("plan", "expected one or more [[plan]] segments")
    segments = []
    speed = poses["leader"][1]
    for i, row in enumerate(plan_rows):
        t = Table(path, row, f"plan.{i}")
        seg = Segment(t.get("duration_s", float, check=POSITIVE[0], what="> 0"), t.get("accel_mps2", float, 0.0),
                      t.get("omega_radps", "angle", 0.0))
        if seg.accel_mps2 >= 0:
            check_within_limits(t, limits, accel={"accel_mps2": seg.accel_mps2})
        else:
            check_within_limits(t, limits, decel={"accel_mps2": -seg.accel_mps2})
        t.done()
        speed += seg.accel_mps2 * seg.duration_s
        if speed < -1e-9:
            raise t.err("accel_mps2", f"drives the planned speed negative ({speed:.3f} m/s at the segment end)")
        if speed > v_max + 1e-9:
            raise t.err("accel_mps2", f"plans {speed:.3f} m/s, above [limits] speed_max_mps ({v_max})")
        segments.append(seg)
    plan = LeaderPlan(poses["leader"][1], tuple(segments))

    supervisor = read_supervisor(top, v_max, limits)

    faults = []
    top.seen.add("faults")
    fault_rows = raw.get("faults", [])
    if not isinstance(fault_rows, list):
        raise top.err("faults", "expected [[faults]] tables")
    for i, row in enumerate(fault_rows):
        t = Table(path, row, f"faults.{i}")
        agent = t.get("agent", str, check=lambda v: v in ("leader", "follower"), what="'leader' or 'follower'")
        start = t.get("start_s", float, 0.0, *NON_NEG)
        end = t.get("end_s", float, check=lambda v: v > start, what=f"> start_s ({start})")
        faults.append(Fault(agent, start, end, t.get("reported", bool, False)))
        t.done()

    ctrl = top.sub("controllers")
    controllers = {}
    reference = {}
    for name in list(ctrl.data):
        if name not in CONTROLLER_NAMES:
            raise ctrl.err(name, f"unknown controller (known: {', '.join(CONTROLLER_NAMES)})")
        g = ctrl.sub(name)
        # how this controller's follower and leader are referenced, where not as the scenario's
        ref = reference.setdefault(name, {})
        if "formation_mode" in g.data:
            ref["formation_mode"] = g.get("formation_mode", str, check=lambda v: v in FORMATION_MODES,
                                          what=" or ".join(map(repr, FORMATION_MODES)))
        elif not mode_set:  # the scenario names no mode: the controller's own (`Law.formation_mode`)
            ref["formation_mode"] = REGISTRY[name].formation_mode
        if g.data.get("reference_yaw_accel_radps2") == NO_SHAPING:  # the plan's yaw-rate steps as written
            g.seen.add("reference_yaw_accel_radps2")
            ref["reference_yaw_accel_radps2"] = math.inf
        elif "reference_yaw_accel_radps2" in g.data:
            ref["reference_yaw_accel_radps2"] = g.get("reference_yaw_accel_radps2", float, check=lambda v: v > 0,
                                                      what=f"> 0 or \"{NO_SHAPING}\"")
            if math.isfinite(ref["reference_yaw_accel_radps2"]):
                check_within_limits(g, limits, yaw_accel={"reference_yaw_accel_radps2": ref["reference_yaw_accel_radps2"]})
        gains = read_gains(g, name)
        g.done()
        controllers[name] = gains
    ctrl.done()
    if not controllers:
        raise top.err("controllers", "name at least one controller")

    met = top.sub("metrics", {})
    band = met.get("formed_band_m", float, 0.02, *POSITIVE)
    top_window = None
    met.seen.add("turn_window_s")
    if "turn_window_s" in met.data:
        w = met.data["turn_window_s"]
        if not (isinstance(w, list) and len(w) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in w) and w[0] < w[1]):
            raise met.err("turn_window_s", "expected [start_s, end_s] with start < end")
        top_window = (float(w[0]), float(w[1]))
    met.done()

    paper = {}
    pap = top.sub("paper", {})
    for name in list(pap.data):
        if name not in controllers:
            raise pap.err(name, "names a controller not in [controllers]")
        t = pap.sub(name)
        paper[name] = {k: t.get(k, float) for k in list(t.data)}
        t.done()
    pap.done()
    top.done()

    config = PairConfig(
        leader_pose=poses["leader"][0], follower_pose=poses["follower"][0], plan=plan, spacing_m=spacing_m,
        leader_speed_mps=poses["leader"][1], follower_speed_mps=poses["follower"][1],
        leader_limits=limits, follower_limits=limits, body=body, supervisor=supervisor, faults=tuple(faults),
        dt_s=dt_s, duration_s=duration_s, formation_mode=mode, dock_blend_m=dock_blend_m,
        noise=noise, noise_seed=noise_seed,
    )
    return PaperScenario(scenario_id, description, path, config, controllers, implied, band, top_window, paper,
                         n_pairs, reference)


def load_paper_scenarios(directory: Path = PAPER_SCENARIO_DIR) -> list[PaperScenario]:
    directory = Path(directory)
    if not directory.is_dir():
        raise PortsimInputError(f"{directory}: scenario folder not found")
    files = sorted(directory.glob("*.toml"))
    if not files:
        raise PortsimInputError(f"{directory}: no scenario files (*.toml) in the folder")
    out = [load_paper_scenario(p) for p in files]
    ids = [s.scenario_id for s in out]
    dup = {i for i in ids if ids.count(i) > 1}
    if dup:
        raise PortsimInputError(f"{directory}: duplicate scenario id {sorted(dup)[0]!r}")
    return out
