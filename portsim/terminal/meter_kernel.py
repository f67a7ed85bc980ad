"""The per-step meters compiled (numba): `EnergyMeter.advance` and `StandstillMeter.step` for every
vehicle in one call each, arrays updated in place.

Each mirrors its numpy reference (`EnergyMeter._advance_numpy`, `StandstillMeter._step_numpy`)
operation for operation, in the same order and without fast-math, so the two give the same bits
(test: `tests/test_meter_kernel.py`, generated fleets; the meters' by-hand tests in
`tests/test_energy.py` and `tests/test_kpis.py` run the compiled path). Why compiled: the director
runs both every SUMO step, and on 20-40 vehicles their 20-odd numpy calls cost about 20 us a step
of call overhead, about 0.7 s of each fleet's hour. Imported on the meters' first step (numba's
import is not paid by the commands that never run a fleet).
"""
from __future__ import annotations

import math

from numba import njit


@njit(cache=True, error_model="numpy")
def energy_advance(v, dt_s, aux_dt_j, abs_prev, v2_prev, half_m, roll, efficiency, regen_share, duty, loaded, empty,
                   energy_j, distance_loaded_m, distance_empty_m):  # pragma: no cover (compiled)
    """One step to the speeds `v` [m/s]; `aux_dt_j` = auxiliary power x dt [J] of a vehicle on duty."""
    half_dt = 0.5 * dt_s
    for i in range(v.size):
        abs_v = abs(v[i])
        v2 = v[i] * v[i]
        sum_abs = abs_prev[i] + abs_v
        wheel = half_m[i] * (v2 - v2_prev[i]) + roll[i] * sum_abs * dt_s
        battery = wheel / efficiency if wheel > 0.0 else regen_share * wheel
        energy_j[i] += battery + aux_dt_j * duty[i]
        d = sum_abs * half_dt
        if loaded[i]:
            distance_loaded_m[i] += d
        if empty[i]:
            distance_empty_m[i] += d
        abs_prev[i] = abs_v
        v2_prev[i] = v2


@njit(cache=True, error_model="numpy")
def standstill_step(t_s, t_prev_s, v, in_buffer, speed_mps, since_s, max_s, max_start_s):  # pragma: no cover
    """One step at `t_s`: spells below `speed_mps` outside a bay, the longest of each vehicle."""
    for i in range(v.size):
        if abs(v[i]) < speed_mps and not in_buffer[i]:
            s = since_s[i]
            s = t_prev_s if math.isnan(s) else (s if s <= t_prev_s else t_prev_s)  # np.fmin(s, t_prev)
            since_s[i] = s
            lasted_s = t_s - s
            if lasted_s > max_s[i]:
                max_s[i] = lasted_s
                max_start_s[i] = s
        else:
            since_s[i] = math.nan
