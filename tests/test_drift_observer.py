"""The rac's drift observer (portsim/core/controllers/rac.py, section 5): a Kalman filter of the lateral
error augmented with the side-slip drift angle, its model (OU drift, localisation noise) the
scenario's [noise]. Its estimate of a constant drift against the closed form of the steady-state
filter (scipy's Riccati solver, a second method), and a straight docking under a constant drift with
and without it."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from portsim.core.controllers import make_controller
from portsim.core.controllers import rac
from portsim.core.kinematics import ActuatorLimits
from portsim.core.noise import NoiseConfig
from straight_stop import brake_to_stop

DT = 0.01  # [s]
# the windy-wet scenario's model: gusts of 0.3 deg drift, tau 2 s, 1 cm / 0.2 deg localisation noise
WINDY = NoiseConfig(position_std_m=0.01, heading_std_rad=math.radians(0.2), gust_drift_std_rad=math.radians(0.3),
                    gust_tau_s=2.0)


def steady_state(speed_mps: float, noise: NoiseConfig):
    """The steady-state Kalman gains (K_e, K_eta) of the observer's model on a straight at constant speed,
    from the discrete Riccati equation, and the fixed point eta_hat / eta for a constant drift eta."""
    a = math.exp(-DT / noise.gust_tau_s)
    phi = -speed_mps * DT  # e_lat' = -v eta on the straight
    f = np.array([[1.0, phi], [0.0, a]])
    q = np.diag([(DT * speed_mps * noise.heading_std_rad) ** 2, noise.gust_drift_std_rad ** 2 * (1 - a * a)])
    r = np.array([[noise.position_std_m ** 2]])
    p = solve_discrete_are(f.T, np.array([[1.0], [0.0]]), q, r)  # a priori covariance
    k = p[:, 0] / (p[0, 0] + r[0, 0])
    # steady state under a constant eta: innovation i = (1 - a) eta_hat / K_eta and K_e i = phi (eta - eta_hat)
    ratio = 1.0 / (1.0 + k[0] * (1.0 - a) / (k[1] * phi))
    return k, ratio, f


@pytest.mark.parametrize("speed_mps", [1.0, 6.0])
def test_the_estimate_of_a_constant_drift_is_the_steady_state_filters(speed_mps):
    # the observer alone, fed the lateral error of an AGV driven straight along its reference while a
    # constant side force drifts it at eta: e_lat = e0 - v eta t
    eta = 0.005  # [rad] about 1 std of the windy-wet gust
    ctrl = make_controller("rac", {}, ActuatorLimits(), DT, noise=WINDY)
    p = ctrl.params
    state = ctrl.init_state(1)
    n = int(round(20.0 / DT))
    est = np.empty(n)
    for k in range(n):
        e_lat = np.array([0.02 - speed_mps * eta * k * DT])
        new = state.copy()
        est[k] = rac.observe_drift(p, state, new, np.zeros(1), e_lat, np.zeros(1), np.array([speed_mps]),
                                   np.zeros(1), DT)[0]
        state = new
    gains, ratio, f = steady_state(speed_mps, WINDY)
    # the filter's gains converge to the Riccati solution's
    pee, pen, pnn = state[0, rac.S_OBS_PEE], state[0, rac.S_OBS_PEN], state[0, rac.S_OBS_PNN]
    pri = f @ np.array([[pee, pen], [pen, pnn]]) @ f.T
    pri[0, 0] += (DT * speed_mps * WINDY.heading_std_rad) ** 2
    pri[1, 1] += p[rac.P_OBS_Q]
    np.testing.assert_allclose(pri[:, 0] / (pri[0, 0] + WINDY.position_std_m ** 2), gains, rtol=1e-6)
    # and the estimate to the closed-form fixed point (OU prior: a little short of eta)
    assert est[-1] == pytest.approx(ratio * eta, rel=1e-6)
    assert ratio == pytest.approx({1.0: 0.733, 6.0: 0.877}[speed_mps], abs=1e-3)  # the prior pulls to 0 where v is low
    # within 10% of it after the closed form's settling time: 3 time constants of the slowest mode of
    # the error dynamics (I - K H) F (the time-varying gains start larger, so it is reached earlier)
    rho = np.max(np.abs(np.linalg.eigvals((np.eye(2) - np.outer(gains, [1.0, 0.0])) @ f)))
    t_settle = 3.0 * DT / -math.log(rho)
    k_settle = int(math.ceil(t_settle / DT))
    assert np.all(np.abs(est[k_settle:] - ratio * eta) < 0.1 * eta), (t_settle, est[k_settle])
    assert t_settle < 3.0  # [s] well inside the gust's own 2 s correlation time x a few


def _straight_docking(noise: NoiseConfig, drift_rad: float, observer: bool) -> float:
    """A lone AGV under the rac brakes from 6 m/s at 0.5 m/s^2 to a stop 46 m on along y = 0 while a
    constant side force drifts it at `drift_rad`; returns the lateral error at rest [m]."""
    lim = ActuatorLimits()
    ctrl = make_controller("rac", {}, lim, DT, noise=noise if observer else None)
    x, y, _th, v, s_ref = brake_to_stop(ctrl, ctrl.init_state(1), lim, DT, 6.0, 2.0, drift_rad)
    assert v < 1e-3 and abs(x - s_ref) < 0.005  # at rest at the stop
    return abs(y)


def test_a_drifting_agv_docks_with_the_observer_and_misses_without():
    # 5 mrad (1 std of the windy-wet gust) held: without the observer the rac settles at about L_d eta
    # (4 m x 5 mrad = 20 mm) off the lane and stops 27.6 mm off. With it 5.4 mm: in the last slow metres
    # the estimate, on little information, falls back towards the OU prior's 0
    without = _straight_docking(WINDY, 0.005, observer=False)
    with_obs = _straight_docking(WINDY, 0.005, observer=True)
    assert without > 0.027  # outside the 20 mm tolerance (measured 27.6 mm)
    assert with_obs < 0.0060, with_obs  # (measured 5.4 mm)


def test_no_gust_no_observer():
    # scenarios without gusts get the rac as before: the observer is off and its state untouched
    ctrl = make_controller("rac", {}, ActuatorLimits(), DT, noise=NoiseConfig(position_std_m=0.01))
    assert ctrl.params[rac.P_OBS_ON] == 0.0
    on = make_controller("rac", {}, ActuatorLimits(), DT, noise=WINDY)
    assert on.params[rac.P_OBS_ON] == 1.0 and on.gains.drift_tau_s == 2.0
    assert on.params[rac.P_OBS_R] == pytest.approx(1e-4) and on.params[rac.P_OBS_VAR0] == pytest.approx(
        math.radians(0.3) ** 2)
    # a scenario's own key wins over the [noise] model
    own = make_controller("rac", {"drift_tau_s": 5.0}, ActuatorLimits(), DT, noise=WINDY)
    assert own.gains.drift_tau_s == 5.0


def test_the_network_fleet_and_the_pair_simulation_get_the_observer_from_noise():
    # both places that build the rac pass the scenario's [noise] through (terminal fleets and pairs alike)
    from portsim.cosim.fleet import fleet_law, FleetSettings
    from portsim.paper.docking_study import base_config
    from portsim.paper.simulation import PairSimulation
    from dataclasses import replace
    law = fleet_law(FleetSettings(controller="rac", noise=WINDY))
    assert law.ctrl.params[rac.P_OBS_ON] == 1.0 and law.ctrl.gains.drift_std_rad == WINDY.gust_drift_std_rad
    assert fleet_law(FleetSettings(controller="rac")).ctrl.params[rac.P_OBS_ON] == 0.0
    sim = PairSimulation(replace(base_config(), noise=WINDY))
    for ctrl in (sim.leader_ctrl, sim.follower_ctrl):
        assert ctrl.params[rac.P_OBS_ON] == 1.0 and ctrl.gains.position_std_m == 0.01
