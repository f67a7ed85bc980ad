"""The emergency-stop rule against literal physical figures (not scaled by its own constant)."""
from __future__ import annotations

import numpy as np

from portsim.core.safety import EMERGENCY_DECEL_MPS2, emergency_stops
from portsim.cosim.recorder import Recorder

DT_S = 0.1  # [s] one SUMO step


def braking_trace():
    """Speeds [m/s] every 0.1 s of three vehicles:
    0: 5.0 -> 4.59 in one step (4.1 m/s^2), once, then steady: one emergency stop;
    1: 5.0 -> 4.61 (3.9 m/s^2), twice in a row: none (the 3 m/s^2 of a planned stop is below it too);
    2: 6.0 m/s, braking 5 m/s^2 over 3 steps, 2 steps at 4.2 m/s^2 after a 2 m/s^2 step: two."""
    return np.array([
        [5.00, 5.00, 6.00],
        [5.00, 4.61, 5.50],
        [4.59, 4.22, 5.00],
        [4.59, 4.22, 4.50],
        [4.59, 4.22, 4.30],
        [4.59, 4.22, 3.88],
        [4.59, 4.22, 3.46],
        [4.59, 4.22, 3.46],
    ])


def test_the_threshold_is_4_m_per_s2():
    assert EMERGENCY_DECEL_MPS2 == 4.0


def test_braking_at_4_1_is_an_emergency_stop_and_at_3_9_not():
    k, i = emergency_stops(braking_trace(), DT_S)  # the default threshold
    assert list(zip(k.tolist(), i.tolist())) == [(1, 2), (2, 0), (5, 2)]


def test_the_recorder_reports_the_hand_made_decelerations():
    rec = Recorder("dual", [], 10.0, DT_S)
    for n, row in enumerate(braking_trace()):
        rec.speeds(round(n * DT_S, 9), row)
    e = rec.emergency_frame(["a", "b", "c"])
    assert list(zip(e.time_s, e.vehicle_id)) == [(0.1, "c"), (0.2, "a"), (0.5, "c")]
    assert e.decel_mps2.tolist() == [5.0, 4.1, 4.2]
