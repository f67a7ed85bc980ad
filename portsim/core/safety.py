"""One emergency-stop definition for every fleet, from the vehicles' own speed traces (pure numpy).

An **emergency stop** is an episode of braking harder than `EMERGENCY_DECEL_MPS2`, the
deceleration measured over one sample interval of the speed trace (one SUMO step, 0.1 s, in the
fleet loop for both fleets alike): (v[k-1] - v[k]) / dt > threshold. An episode starts at
the first sample beyond the threshold and lasts while the following samples stay beyond it;
one event per vehicle per episode.

Why 4 m/s^2: the actuator limits are -6 / +1 m/s^2, and the strongest braking either fleet plans
in service is 3 m/s^2 (the 15 m AGV's SUMO `decel`; the small AGVs' `cap_brake_mps2`, the
reference's hard braking for an obstacle that appeared close). A published AGV model uses 2 m/s^2
(docs/terminal.md). Beyond 4 m/s^2 the vehicle brakes harder than any planned stop: SUMO's
emergency braking, or a controller that needs more than its reference asked for.
"""
from __future__ import annotations

import numpy as np

EMERGENCY_DECEL_MPS2 = 4.0  # [m/s^2] braking beyond this over one sample interval is an emergency stop


def emergency_stops(speed_trace_mps, dt_s: float, threshold_mps2: float = EMERGENCY_DECEL_MPS2):
    """Episodes in a (T, N) speed trace sampled every `dt_s` [s]: (sample index k, vehicle index)
    of each onset, in time order then vehicle order. Sample k brakes hard when
    (v[k-1] - v[k]) / dt_s > threshold_mps2; an onset is a hard sample after one that was not."""
    v = np.asarray(speed_trace_mps, dtype=float)
    v = v.reshape(len(v), -1)
    braking = (v[:-1] - v[1:]) > threshold_mps2 * dt_s  # (T-1, N): sample k+1 against k
    onset = braking & ~np.vstack([np.zeros((1, v.shape[1]), dtype=bool), braking[:-1]])
    k, i = np.nonzero(onset)
    return k + 1, i
