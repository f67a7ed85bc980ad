"""Energy of battery AGVs from their own speed traces (pure numpy).

Per vehicle and per step k (duration dt, speed v_k -> v_k+1, mass m_k = empty mass + carried
container mass), the energy at the wheels is

    E_wheel = 1/2 m (v_k+1^2 - v_k^2)  +  m g C_rr (v_k + v_k+1) / 2 dt

(kinetic energy change plus rolling resistance over the distance driven; exact for a constant
acceleration within the step). Drawn from the battery: E_wheel / eta_drive when positive; when
negative (braking), the share `regen_share` of it flows back (a negative draw). Auxiliary power
(controls, sensors, lights, cooling) is drawn whenever the vehicle is on duty, i.e. not standing
idle in a buffer bay. Aerodynamic drag is left out: at 6 m/s it is under 2 % of rolling
resistance for a 34 t AGV (1/2 rho c_d A v^2 = 0.5 x 1.2 x 1.0 x 9 m^2 x 36 = 194 N against
m g C_rr = 3.3 kN).

Parameters (`EnergySpec`; scenario `[energy] battery` and tables `[energy.single]`,
`[energy.small]` with the keys empty_mass_kg, rolling_resistance, drivetrain_efficiency,
regen_share, aux_power_w, and `[energy.container_mass_kg]` with keys "20", "40", "45";
`read_energy`) and their sources (docs/fairness.md, "Energy"):

* One battery technology for both fleets, `[energy] battery` = "li-ion" (default) or
  "lead-acid": an AGV's empty mass is its chassis plus its pack (`CHASSIS_MASS_KG`,
  `PACK_MASS_KG`). 15 m AGV: 34 t with its lead-acid pack of about 12 t (Maasvlakte 2 battery
  AGVs; terminal.md), so a 22 t chassis; a Li-ion pack saves about 8 t (Hamburg CTA), so 4 t and
  26 t empty. Small AGV (assumption): 6.2 m x 2.5 m, built for one 20 ft (up to 30.5 t gross,
  ISO 668) instead of 60 t; its pack is 40 % of the 15 m AGV's (its chassis is a third, its
  payload half, for the same hours between charges): 7.2 t chassis + 4.8 t lead-acid = 12 t, or
  + 1.6 t Li-ion = 8.8 t. Two small AGVs under one 40 ft weigh 17.6 t (Li-ion) against one 15 m
  AGV's 26 t: the small-AGV assumption favours the pair; it is a setting
  (`[energy.small] empty_mass_kg` overrides the sum).
* Rolling resistance C_rr 0.010: solid / pneumatic industrial tyres on concrete, 0.008-0.015
  (vehicle-dynamics handbooks, e.g. Wong, Theory of Ground Vehicles).
* Drivetrain efficiency 0.85 (battery to wheel: inverter, motor, gearbox).
* Regeneration share 0.30 of the braking energy returned to the battery (assumption: AGVs brake
  gently and often at low speed, where motor regeneration recovers little; road EVs reach 0.6+).
* Auxiliary power 3 kW for the 15 m AGV, 1.5 kW for the small one (assumption: controls,
  navigation, hydraulics on standby, cooling).
* Container gross masses: 20 ft 14 t, 40 ft 22 t, 45 ft 24 t (assumed average loaded masses;
  ISO 668 maxima 30.48 t / 30.48 t / 32.5 t). A pair shares its box: each AGV carries half.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Mapping

import numpy as np

from portsim.config.tables import Table

G_MPS2 = 9.81  # [m/s^2]
J_PER_KWH = 3.6e6


@dataclass(frozen=True)
class EnergySpec:
    empty_mass_kg: float
    rolling_resistance: float = 0.010  # C_rr [-]
    drivetrain_efficiency: float = 0.85  # battery -> wheel [-]
    regen_share: float = 0.30  # of the braking energy at the wheels returned to the battery [-]
    aux_power_w: float = 3000.0  # [W] while on duty


BATTERIES = ("li-ion", "lead-acid")
CHASSIS_MASS_KG = {"single": 22000.0, "small": 7200.0}  # [kg] empty AGV without its pack
PACK_MASS_KG = {"lead-acid": {"single": 12000.0, "small": 4800.0}, "li-ion": {"single": 4000.0, "small": 1600.0}}  # [kg]
AUX_POWER_W = {"single": 3000.0, "small": 1500.0}


def default_spec(fleet: str, battery: str = "li-ion") -> EnergySpec:
    """The fleet's ("single" / "small") energy figures with the battery technology's pack."""
    return EnergySpec(empty_mass_kg=CHASSIS_MASS_KG[fleet] + PACK_MASS_KG[battery][fleet], aux_power_w=AUX_POWER_W[fleet])


SINGLE_AGV_ENERGY = default_spec("single")
SMALL_AGV_ENERGY = default_spec("small")
CONTAINER_MASS_KG = {20: 14000.0, 40: 22000.0, 45: 24000.0}
# [energy.<fleet>] key -> (check, what): masses and power physical, shares within [0, 1]
_SPEC_CHECKS = {"empty_mass_kg": (lambda v: v > 0, "> 0"), "rolling_resistance": (lambda v: 0 <= v < 1, "in [0, 1)"),
                "drivetrain_efficiency": (lambda v: 0 < v <= 1, "in (0, 1]"), "regen_share": (lambda v: 0 <= v <= 1, "in [0, 1]"),
                "aux_power_w": (lambda v: v >= 0, ">= 0")}


@dataclass(frozen=True)
class EnergySettings:
    """The scenario's `[energy]`: one `EnergySpec` per fleet and the containers' gross masses."""

    single: EnergySpec = SINGLE_AGV_ENERGY
    small: EnergySpec = SMALL_AGV_ENERGY
    container_mass_kg: Mapping[int, float] = field(default_factory=lambda: dict(CONTAINER_MASS_KG))
    battery: str = "li-ion"  # one technology for both fleets

    def of(self, fleet: str) -> EnergySpec:
        """The spec of the fleet "dual" (small AGVs) or "single" (15 m AGVs)."""
        return self.small if fleet == "dual" else self.single


def read_energy(top: Table) -> EnergySettings:
    """`[energy]` of a scenario (every key optional, defaults above); bad values -> one line
    naming the file and the key."""
    en = top.sub("energy", {})
    battery = en.get("battery", str, "li-ion", lambda v: v in BATTERIES, " or ".join(map(repr, BATTERIES)))
    specs = {}
    for fleet in ("single", "small"):
        default = default_spec(fleet, battery)
        t = en.sub(fleet, {})
        specs[fleet] = replace(default, **{f.name: t.get(f.name, float, getattr(default, f.name), *_SPEC_CHECKS[f.name])
                                           for f in fields(EnergySpec)})
        t.done()
    mt = en.sub("container_mass_kg", {})
    masses = {size: mt.get(str(size), float, mass, lambda v: v > 0, "> 0") for size, mass in CONTAINER_MASS_KG.items()}
    mt.done()
    en.done()
    return EnergySettings(specs["single"], specs["small"], masses, battery)


def step_energy_j(v0_mps, v1_mps, mass_kg, dt_s: float, spec: EnergySpec, on_duty=True):
    """Battery energy [J] of one step for each vehicle (arrays broadcast): traction + auxiliary."""
    v0 = np.asarray(v0_mps, dtype=float)
    v1 = np.asarray(v1_mps, dtype=float)
    half_m, roll = _mass_terms(mass_kg, spec)
    return _battery_j(v1 * v1 - v0 * v0, np.abs(v0) + np.abs(v1), half_m, roll, dt_s, spec,
                      spec.aux_power_w * dt_s * np.asarray(on_duty, dtype=float))


def _mass_terms(mass_kg, spec: EnergySpec):
    """(m / 2, m g C_rr / 2): the factors of the kinetic and the rolling term of `_battery_j`."""
    m = np.asarray(mass_kg, dtype=float)
    return 0.5 * m, m * G_MPS2 * spec.rolling_resistance * 0.5


def _battery_j(dv2, sum_abs_v, half_m, roll, dt_s: float, spec: EnergySpec, aux_j):
    """`step_energy_j` from v1^2 - v0^2, |v0| + |v1|, `_mass_terms` and the auxiliary energy [J]."""
    wheel = half_m * dv2 + roll * sum_abs_v * dt_s
    battery = np.where(wheel > 0.0, wheel / spec.drivetrain_efficiency, spec.regen_share * wheel)
    return battery + aux_j


def trace_energy_j(speed_mps, dt_s: float, mass_kg, spec: EnergySpec, on_duty=None) -> float:
    """Battery energy [J] of one vehicle over a speed trace sampled every `dt_s` (K samples ->
    K - 1 steps); `mass_kg` a number or one value per step; `on_duty` per step (default: all)."""
    v = np.asarray(speed_mps, dtype=float)
    steps = max(len(v) - 1, 0)
    duty = np.ones(steps, dtype=bool) if on_duty is None else np.asarray(on_duty, dtype=bool)
    return float(np.sum(step_energy_j(v[:-1], v[1:], np.broadcast_to(mass_kg, (steps,)), dt_s, spec, duty)))


@dataclass
class EnergyMeter:
    """Accumulates battery energy and distance per vehicle, one `step` per simulation step.
    `compiled`: `advance` runs `meter_kernel.energy_advance` (the same bits as the numpy
    reference, `_advance_numpy`)."""

    spec: EnergySpec
    n: int
    compiled: bool = True
    energy_j: np.ndarray = field(init=False)
    distance_empty_m: np.ndarray = field(init=False)  # driven on duty without a container
    distance_loaded_m: np.ndarray = field(init=False)
    _abs_prev: np.ndarray = field(init=False)  # |v| of the last step
    _v2_prev: np.ndarray = field(init=False)  # v^2 of the last step

    def __post_init__(self):
        self.energy_j = np.zeros(self.n)
        self.distance_empty_m = np.zeros(self.n)
        self.distance_loaded_m = np.zeros(self.n)
        self._abs_prev, self._v2_prev = np.zeros(self.n), np.zeros(self.n)  # at rest (the kernel writes into them)
        self.set_load(np.zeros(self.n), np.zeros(self.n, dtype=bool))

    def set_load(self, payload_kg, on_duty) -> None:
        """Payload [kg] and duty of each vehicle from now on (kept until the next call)."""
        self.payload_kg = payload = np.asarray(payload_kg, dtype=float)
        self.on_duty = np.asarray(on_duty, dtype=bool)
        self._duty = self.on_duty.astype(float)
        self._half_m, self._roll = _mass_terms(self.spec.empty_mass_kg + payload, self.spec)
        self._loaded = payload > 0.0
        self._empty = ~self._loaded & self.on_duty  # on duty without a container

    def step(self, speed_mps, payload_kg, on_duty, dt_s: float) -> None:
        self.set_load(payload_kg, on_duty)
        self.advance(speed_mps, dt_s)

    def advance(self, speed_mps, dt_s: float) -> None:
        """One step to the speeds [m/s] at its end with the load of `set_load`."""
        if not self.compiled:
            return self._advance_numpy(speed_mps, dt_s)
        from portsim.terminal import meter_kernel

        meter_kernel.energy_advance(np.ascontiguousarray(speed_mps, dtype=float), dt_s, self.spec.aux_power_w * dt_s,
                                    self._abs_prev, self._v2_prev, self._half_m, self._roll,
                                    self.spec.drivetrain_efficiency, self.spec.regen_share, self._duty, self._loaded,
                                    self._empty, self.energy_j, self.distance_loaded_m, self.distance_empty_m)

    def _advance_numpy(self, speed_mps, dt_s: float) -> None:
        """`advance` in numpy: the reference of the kernel."""
        v = np.asarray(speed_mps, dtype=float)
        abs_v, v2 = np.abs(v), v * v
        sum_abs = self._abs_prev + abs_v
        self.energy_j += _battery_j(v2 - self._v2_prev, sum_abs, self._half_m, self._roll, dt_s, self.spec,
                                    self.spec.aux_power_w * dt_s * self._duty)
        d = sum_abs * (0.5 * dt_s)  # the same product as (0.5 sum_abs) dt: halving is exact
        np.add(self.distance_loaded_m, d, out=self.distance_loaded_m, where=self._loaded)  # only where it counts
        np.add(self.distance_empty_m, d, out=self.distance_empty_m, where=self._empty)
        self._abs_prev, self._v2_prev = abs_v, v2

    def totals(self) -> dict[str, float]:
        return {"energy_kwh": float(self.energy_j.sum()) / J_PER_KWH,
                "empty_travel_m": float(self.distance_empty_m.sum()),
                "loaded_travel_m": float(self.distance_loaded_m.sum())}
