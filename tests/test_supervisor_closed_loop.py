"""The supervisor's branches fire in closed loop exactly where their thresholds say.

Generated cases: a follower that starts too close to (ahead of) its reference, or lagging, by
an offset drawn per case, with the thresholds drawn too. In the closed loop of the pair
simulation the recorded mode must be SPEED_LEADER at exactly the steps where the recorded x_e is
below the lower threshold, SLOW_LEADER exactly where it is above the upper one.
"""
from __future__ import annotations

import numpy as np
import pytest

from portsim.core.kinematics import ActuatorLimits
from portsim.core.plans import LeaderPlan, Segment
from portsim.core.supervisor import Mode, SupervisorConfig
from portsim.paper.simulation import PairConfig, simulate_pair

SPACING_M = 12.2
RNG = np.random.default_rng(20261216)
CASES = [(float(RNG.uniform(-1.2, -0.3)), float(RNG.uniform(0.6, 2.0)), float(RNG.uniform(-2.5, 3.5)))
         for _ in range(8)]  # (x_e_lower_m, x_e_upper_m, initial x_e [m])


@pytest.mark.parametrize("lower_m, upper_m, x_e0_m", CASES)
def test_feedback_branches_fire_at_their_thresholds(lower_m, upper_m, x_e0_m):
    plan = LeaderPlan(0.0, (Segment(5.0, 0.7), Segment(4.0, 0.0), Segment(5.0, -0.7)))
    cfg = PairConfig(leader_pose=(0.0, 0.0, 0.0), follower_pose=(-SPACING_M + x_e0_m * -1.0, 0.0, 0.0), plan=plan,
                     spacing_m=SPACING_M, leader_limits=ActuatorLimits(), follower_limits=ActuatorLimits(),
                     controller="smc", gains=dict(eps1=0.001, eps2=0.001, xi1=0.1, xi2=0.1, k1=15.0, k2=4.5),
                     supervisor=SupervisorConfig(feedback=True, x_e_upper_m=upper_m, x_e_lower_m=lower_m,
                                                 feedback_accel_mps2=0.7),
                     duration_s=14.0)
    r = simulate_pair(cfg)
    x_e, mode = r["x_e_m"][:, 0], r["mode"][:, 0]
    assert x_e[0] == pytest.approx(x_e0_m, abs=1e-9)
    # the mode of a step is the decision on the errors recorded at that step
    decided = slice(0, len(mode) - 1)
    close, lag = x_e[decided] < lower_m, x_e[decided] > upper_m
    np.testing.assert_array_equal(mode[decided] == Mode.SPEED_LEADER, close)
    np.testing.assert_array_equal(mode[decided] == Mode.SLOW_LEADER, lag)
    if x_e0_m < lower_m:
        assert close.any() and not close.all()  # fired, and ended when x_e came back inside
    if x_e0_m > upper_m:
        assert lag.any()
