"""The energy model against a hand computation on a known speed trace."""
from __future__ import annotations

import numpy as np
import pytest

from portsim.terminal.energy import EnergyMeter, EnergySpec, step_energy_j, trace_energy_j

SPEC = EnergySpec(empty_mass_kg=34000.0, rolling_resistance=0.01, drivetrain_efficiency=0.85, regen_share=0.3,
                  aux_power_w=5000.0)
DT_S = 0.1


def trapezoid_trace():
    """0 -> 6 m/s at 1 m/s^2 (6 s), 6 m/s for 10 s, 6 -> 0 m/s at 0.5 m/s^2 (12 s): 28 s."""
    t = np.round(np.arange(0.0, 28.0 + 1e-9, DT_S), 9)
    return np.where(t <= 6.0, t, np.where(t <= 16.0, 6.0, 6.0 - 0.5 * (t - 16.0)))


def test_trapezoid_against_hand_computation():
    v = trapezoid_trace()
    # by hand, m = 34 t, m g C_rr = 34000 x 9.81 x 0.01 = 3335.4 N; distances 18, 60, 36 m
    # accelerating: 1/2 m v^2 = 612 000 J plus 3335.4 x 18 = 60 037.2 J -> 672 037.2 J at the wheels
    # cruising: 3335.4 x 60 = 200 124 J
    # braking: -612 000 + 3335.4 x 36 = -491 925.6 J (each step negative: 0.5 > g C_rr)
    # battery: (672 037.2 + 200 124) / 0.85 - 0.3 x 491 925.6 = 1 026 072.0 - 147 577.7 = 878 494.3 J
    # auxiliary: 5 kW x 28 s = 140 000 J; total 1 018 494.3 J = 0.282915 kWh
    hand_j = (672_037.2 + 200_124.0) / 0.85 - 0.3 * 491_925.6 + 140_000.0
    assert trace_energy_j(v, DT_S, 34000.0, SPEC) == pytest.approx(hand_j, rel=1e-9)


def test_container_mass_and_idle_time():
    v = trapezoid_trace()
    steps = len(v) - 1
    loaded = trace_energy_j(v, DT_S, 34000.0 + 22000.0, SPEC)
    empty = trace_energy_j(v, DT_S, 34000.0, SPEC)
    # traction scales with mass, auxiliary does not: (E - aux) x 56/34
    assert loaded - 140_000.0 == pytest.approx((empty - 140_000.0) * 56.0 / 34.0, rel=1e-9)
    # standing idle off duty costs nothing; on duty only the auxiliary power
    still = np.zeros(11)
    assert trace_energy_j(still, DT_S, 34000.0, SPEC, on_duty=np.zeros(10, dtype=bool)) == 0.0
    assert trace_energy_j(still, DT_S, 34000.0, SPEC) == pytest.approx(5000.0 * 1.0)
    assert steps == 280


def test_meter_matches_trace_and_splits_distance():
    v = trapezoid_trace()
    meter = EnergyMeter(SPEC, 2)
    for k in range(1, len(v)):
        loaded = k * DT_S > 16.0  # the second vehicle picks up a 22 t box for the braking phase
        meter.step([v[k], v[k]], [0.0, 22000.0 if loaded else 0.0], [True, True], DT_S)
    assert meter.energy_j[0] == pytest.approx(trace_energy_j(v, DT_S, 34000.0, SPEC), rel=1e-12)
    assert meter.distance_empty_m[0] == pytest.approx(114.0)
    assert meter.distance_loaded_m[1] == pytest.approx(36.0) and meter.distance_empty_m[1] == pytest.approx(78.0)
    assert meter.totals()["energy_kwh"] == pytest.approx(meter.energy_j.sum() / 3.6e6)


def test_regeneration_is_a_share_of_braking_energy():
    e = step_energy_j(6.0, 5.0, 10000.0, 1.0, EnergySpec(10000.0, rolling_resistance=0.0, aux_power_w=0.0))
    assert float(e) == pytest.approx(0.3 * 0.5 * 10000.0 * (25.0 - 36.0))


def test_the_default_small_and_15m_agvs_on_a_known_drive_by_hand():
    # the documented defaults (a scenario without [energy]: Li-ion): small AGV 7.2 t chassis + 1.6 t
    # pack = 8.8 t, 1.5 kW; 15 m AGV 22 t + 4 t = 26 t, 3 kW; C_rr 0.010, drivetrain 0.85,
    # regeneration 0.30; a 40 ft box 22 t, half on each of a pair.
    # The drive: trapezoid_trace (18 m accelerating, 60 m cruising, 36 m braking; 6 m/s; 28 s)
    from pathlib import Path

    from portsim.config.tables import Table
    from portsim.terminal.energy import read_energy

    settings = read_energy(Table(Path("scenario.toml"), {}, ""))
    v = trapezoid_trace()

    def by_hand(mass_kg, aux_w):
        kinetic = 0.5 * mass_kg * 6.0 ** 2
        rolling_n = mass_kg * 9.81 * 0.010
        accel, cruise, brake = kinetic + rolling_n * 18.0, rolling_n * 60.0, -kinetic + rolling_n * 36.0
        return (accel + cruise) / 0.85 + 0.30 * brake + aux_w * 28.0

    # small AGV empty: 1/2 x 8 800 x 36 = 158 400 J, 8 800 x 9.81 x 0.01 = 863.28 N:
    # (173 939.04 + 51 796.8) / 0.85 - 0.3 x 127 321.92 + 42 000 = 269 375.0 J
    assert by_hand(8800.0, 1500.0) == pytest.approx((173_939.04 + 51_796.8) / 0.85 - 0.3 * 127_321.92 + 42_000.0, rel=1e-12)
    meter = EnergyMeter(settings.small, 3)
    half_40ft = settings.container_mass_kg[40] / 2
    for k in range(1, len(v)):
        meter.step([v[k]] * 3, [0.0, half_40ft, 0.0], [True, True, False], DT_S)
    assert meter.energy_j[0] == pytest.approx(by_hand(8800.0, 1500.0), rel=1e-9)
    assert meter.energy_j[1] == pytest.approx(by_hand(8800.0 + 22000.0 / 2, 1500.0), rel=1e-9)
    assert meter.energy_j[2] == pytest.approx(by_hand(8800.0, 0.0), rel=1e-9)  # off duty: no auxiliary power
    big = EnergyMeter(settings.single, 1)
    for k in range(1, len(v)):
        big.step([v[k]], [22000.0], [True], DT_S)
    assert big.energy_j[0] == pytest.approx(by_hand(26000.0 + 22000.0, 3000.0), rel=1e-9)
    # lead-acid for both (`[energy] battery`): 12 t and 34 t, the same chassis with the heavier pack
    lead = read_energy(Table(Path("scenario.toml"), {"energy": {"battery": "lead-acid"}}, ""))
    assert (lead.small.empty_mass_kg, lead.single.empty_mass_kg) == (12000.0, 34000.0)
    heavy = EnergyMeter(lead.small, 1)
    for k in range(1, len(v)):
        heavy.step([v[k]], [0.0], [True], DT_S)
    assert heavy.energy_j[0] == pytest.approx(by_hand(12000.0, 1500.0), rel=1e-9)
