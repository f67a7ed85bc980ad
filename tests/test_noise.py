"""The [noise] section (issue 11, items 3 and 4): draw statistics against their settings, seeded
reproducibility, the plant's speed bias / yaw slip / gust drift in closed form on the control step
the programs run (numpy and compiled), and the one reader."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fixture_paths import FIXTURE_NETWORKS_DIR, FIXTURE_SCENARIOS_DIR
from portsim.config.sections import RIG_NOISE
from portsim.core import kernel
from portsim.core.control import control_step
from portsim.core.controllers import CONTROLLER_NAMES, make_controller
from portsim.core.kinematics import ActuatorLimits
from portsim.core.noise import NoiseConfig, NoiseSource, gust_coefficient
from portsim.paper.scenario import PAPER_SCENARIO_DIR, load_paper_scenario
from portsim.terminal.scenario import load_terminal_scenario
from portsim.util.errors import PortsimInputError

DT = 0.01  # [s]
Z = 4.5  # sampling tolerance in standard errors (a false alarm about once in 150 000 runs)
SMC_S3 = {"eps1": 0.01, "eps2": 0.01, "xi1": 0.001, "xi2": 0.01, "k1": 1.5, "k2": 1.5}


# ---------------------------------------------------------------------------- the draws
@pytest.mark.parametrize("pos_m,head_deg", [(0.01, 0.2), (0.05, 1.0), (0.002, 0.05)])
def test_pose_noise_has_the_set_std_and_zero_mean(pos_m, head_deg):
    cfg = NoiseConfig(position_std_m=pos_m, heading_std_rad=math.radians(head_deg))
    draws = NoiseSource(cfg, 40, (3, 1), DT).pose(2500)  # (steps, AGVs, 3): 1e5 per component
    n = draws.shape[0] * draws.shape[1]
    for k, sigma in enumerate((pos_m, pos_m, math.radians(head_deg))):
        col = draws[:, :, k].ravel()
        assert abs(col.mean()) < Z * sigma / math.sqrt(n)
        assert abs(col.std() / sigma - 1.0) < Z / math.sqrt(2 * n)  # std of a sample std: sigma / sqrt(2n)


def test_same_seed_same_draws_another_seed_others_and_the_gust_leaves_the_pose_draws_alone():
    cfg = NoiseConfig(position_std_m=0.01, heading_std_rad=0.003, gust_drift_std_rad=0.005)
    a, b = NoiseSource(cfg, 7, (1, 1), DT), NoiseSource(cfg, 7, (1, 1), DT)
    for _ in range(3):  # call after call
        np.testing.assert_array_equal(a.pose(10), b.pose(10))
        np.testing.assert_array_equal(a.gust(10), b.gust(10))
    assert not np.array_equal(NoiseSource(cfg, 7, (2, 1), DT).pose(10), NoiseSource(cfg, 7, (1, 1), DT).pose(10))
    calm = NoiseConfig(position_std_m=0.01, heading_std_rad=0.003)
    np.testing.assert_array_equal(NoiseSource(calm, 7, (1, 1), DT).pose(30), NoiseSource(cfg, 7, (1, 1), DT).pose(30))
    off = NoiseSource(NoiseConfig(), 7, (1, 1), DT)
    assert off.pose(10).shape == (0, 7, 3) and off.gust(10).shape == (0, 7)  # nothing drawn, nothing added


@pytest.mark.parametrize("sigma_deg,tau_s", [(0.3, 2.0), (1.0, 0.5), (0.1, 10.0)])
def test_gust_is_zero_mean_with_its_std_and_correlation_time(sigma_deg, tau_s):
    sigma = math.radians(sigma_deg)
    n, k = 20000, 200
    g = NoiseSource(NoiseConfig(gust_drift_std_rad=sigma, gust_tau_s=tau_s), n, (5, 1), DT).gust(k)
    a = gust_coefficient(DT, tau_s)
    # the mean of a stationary OU path of length T has variance ~ 2 sigma^2 tau / T (T >> tau; at most sigma^2)
    var_path_mean = sigma ** 2 * min(1.0, 2.0 * tau_s / (k * DT))
    assert abs(g.mean()) < Z * math.sqrt(var_path_mean / n)
    for row in (g[0], g[-1]):  # stationary: the set std at the first period and the last
        assert abs(row.std() / sigma - 1.0) < Z / math.sqrt(2 * n)
    lag1 = np.mean(g[1:] * g[:-1]) / np.mean(g * g)  # closed form: exp(-dt / tau)
    assert abs(lag1 - a) < Z * (1.0 - a * a) / math.sqrt(n)
    lag_tau = np.mean(g[int(tau_s / DT):] * g[:-int(tau_s / DT)]) / sigma ** 2 if tau_s / DT < k else math.exp(-1)
    assert abs(lag_tau - math.exp(-1.0)) < 0.05  # one correlation time: 1/e


# ---------------------------------------------------------------------------- the plant, closed form
def _random_step_inputs(rng, n):
    x, y, th = rng.uniform(-50, 50, n), rng.uniform(-50, 50, n), rng.uniform(-np.pi, np.pi, n)
    v, w = rng.uniform(0.5, 6, n), rng.normal(0, 0.3, n)
    errs = [rng.normal(0, 0.3, n) for _ in range(3)]
    vr, wr = rng.uniform(0, 6, n), rng.normal(0, 0.2, n)
    return x, y, th, v, w, errs, vr, wr


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
@pytest.mark.parametrize("factor,bias", [(0.9, 0.0), (0.7, 0.05), (1.0, -0.03)])
def test_the_plant_yaws_by_the_factor_drives_at_the_bias_and_drifts_by_the_gust(name, factor, bias):
    """Over one control step of the numpy reference and of the kernel: heading change = factor x
    the actuator's yaw rate x dt exactly; the chord (1 + bias) v dt sinc(h) along the mid heading,
    and the gust's (1 + bias) v g dt across it."""
    rng = np.random.default_rng(21)
    n = 500
    lim = ActuatorLimits(ang_accel_max_radps2=0.25)
    ctrl = make_controller(name, SMC_S3 if name == "smc" else {}, lim, DT)
    x, y, th, v, w, (xe, ye, the), vr, wr = _random_step_inputs(rng, n)
    gust = rng.normal(0, 0.01, n)
    zeros = np.zeros(n)
    outs = [control_step(ctrl, ctrl.init_state(n), lim.as_array(), x, y, th, v, w, xe, ye, the, vr, wr, zeros, vr, DT,
                         plant=(1.0 + bias, factor), gust_rad=gust)[:5]]
    k = [a.copy() for a in (x, y, th, v, w)]
    kernel.control_step(ctrl.code, ctrl.params, ctrl.init_state(n), lim.as_array(), *k, xe, ye, the, vr, wr, zeros, vr,
                        DT, np.full(n, np.inf), np.zeros((n, 0)), np.zeros(n, bool), np.zeros(n, bool), 0.0,
                        np.array([1.0 + bias, factor]), gust)
    outs.append(tuple(k))
    for xn, yn, thn, vn, wn in outs:
        np.testing.assert_allclose(thn - th, factor * wn * DT, rtol=0, atol=1e-15)
        h = 0.5 * factor * wn * DT
        mid = th + h
        along = np.cos(mid) * (xn - x) + np.sin(mid) * (yn - y)
        across = -np.sin(mid) * (xn - x) + np.cos(mid) * (yn - y)
        np.testing.assert_allclose(along, (1.0 + bias) * vn * DT * np.sinc(h / np.pi), rtol=0, atol=1e-13)
        np.testing.assert_allclose(across, (1.0 + bias) * vn * gust * DT, rtol=0, atol=1e-13)
    assert np.ptp(outs[0][4]) > 0.1  # the yaw rates differ from AGV to AGV


# ---------------------------------------------------------------------------- the one reader
def _with_noise(tmp_path, src, name, table: str):
    text = src.read_text()
    text = text.replace('network = "../networks/loop"', f'network = "{FIXTURE_NETWORKS_DIR / "loop"}"')
    p = tmp_path / name
    p.write_text(text + "\n[noise]\n" + table + "\n")
    return p


BAD_NOISE = [  # ([noise] lines, the message after "<file>: ")
    ("yaw_rate_factor = 1.5", "[noise] yaw_rate_factor: must be in (0, 1] (got 1.5)"),
    ("speed_bias = 0.8", "[noise] speed_bias: must be in [-0.5, 0.5] (got 0.8)"),
    ("position_std_m = -0.01", "[noise] position_std_m: must be in [0, 1] (got -0.01)"),
    ("delay_s = 0.055", "[noise] delay_s: must be a multiple of the control period (0.01 s)"),
    ("gust_tau_s = 0.0", "[noise] gust_tau_s: must be in (0, 1e4] (got 0.0)"),
    ("heading_std_deg = \"0.2\"", "[noise] heading_std_deg: expected a number, got str '0.2'"),
    ("wind = 3.0", "[noise] wind: unknown key"),
]


@pytest.mark.parametrize("lines,message", BAD_NOISE, ids=[b[0].split()[0] for b in BAD_NOISE])
def test_bad_noise_is_one_line_naming_file_and_key_in_paper_and_terminal(tmp_path, lines, message):
    for name, src, load in (("paper.toml", PAPER_SCENARIO_DIR / "S3.toml", load_paper_scenario),
                            ("terminal.toml", FIXTURE_SCENARIOS_DIR / "loop_small_ops.toml", load_terminal_scenario)):
        p = _with_noise(tmp_path, src, name, lines)
        with pytest.raises(PortsimInputError) as exc:
            load(p)
        assert str(exc.value) == f"{p}: {message}", str(exc.value)
        assert "\n" not in str(exc.value)


def test_defaults_terminal_at_rig_scale_paper_none_and_the_seed(tmp_path):
    term = FIXTURE_SCENARIOS_DIR / "loop_small_ops.toml"
    cfg, _, _ = load_terminal_scenario(_with_noise(tmp_path, term, "t.toml", ""))
    assert cfg.fleet.noise == RIG_NOISE
    assert (RIG_NOISE.position_std_m, math.degrees(RIG_NOISE.heading_std_rad), RIG_NOISE.delay_s) == (0.01, 0.2, 0.05)
    cfg5, _, _ = load_terminal_scenario(_with_noise(tmp_path, term, "t.toml", ""), seed=5)  # --seed reaches the noise
    assert cfg5.fleet.noise_seed == 5 and cfg5.seed == 5 and cfg.fleet.noise_seed == cfg.seed
    off, _, _ = load_terminal_scenario(_with_noise(tmp_path, term, "t.toml", "enabled = false"))
    assert off.fleet.noise == NoiseConfig()
    wet, _, _ = load_terminal_scenario(_with_noise(tmp_path, term, "t.toml", "yaw_rate_factor = 0.9\ngust_drift_std_deg = 0.3"))
    assert wet.fleet.noise == NoiseConfig(0.01, math.radians(0.2), 0.05, 0.0, math.radians(0.3), 2.0, 0.9)
    assert load_paper_scenario(PAPER_SCENARIO_DIR / "S3.toml").config.noise == NoiseConfig()
    noisy = load_paper_scenario(PAPER_SCENARIO_DIR / "S3-noisy.toml").config
    assert noisy.noise == NoiseConfig(0.01, math.radians(0.2), 0.05) and noisy.noise_seed == 1


@pytest.mark.parametrize("section,hint", [("sensors", "position_noise_m -> position_std_m"), ("actuators", "delay_s")])
def test_paper_sensors_and_actuators_sections_name_their_new_place(tmp_path, section, hint):
    p = tmp_path / "old.toml"
    p.write_text((PAPER_SCENARIO_DIR / "S3.toml").read_text() + f"\n[{section}]\ndelay_s = 0.05\n")
    with pytest.raises(PortsimInputError) as exc:
        load_paper_scenario(p)
    assert str(exc.value).startswith(f"{p}: [{section}]: is now [noise] (") and hint in str(exc.value)


def test_windy_wet_is_terminal_a_with_weather():
    """The shipped windy-wet case differs from terminal_a only in its [noise] (and its id)."""
    from dataclasses import replace
    from portsim.terminal.scenario import SCENARIO_DIR
    base, _, _ = load_terminal_scenario(SCENARIO_DIR / "terminal_a.toml")
    wet, _, sid = load_terminal_scenario(SCENARIO_DIR / "terminal_a_windy_wet.toml")
    assert sid == "terminal_a_windy_wet"
    n = wet.fleet.noise
    assert n.gust_drift_std_rad > 0 and n.yaw_rate_factor < 1 and n.speed_bias != 0
    assert (n.position_std_m, n.heading_std_rad, n.delay_s) == (base.fleet.noise.position_std_m,
                                                               base.fleet.noise.heading_std_rad, base.fleet.noise.delay_s)
    calm = replace(wet, fleet=replace(wet.fleet, noise=base.fleet.noise),
                   variants=tuple(replace(v, fleet=replace(v.fleet, noise=base.fleet.noise)) for v in wet.variants))
    assert calm == base and wet.of_fleet("single").fleet.noise == n  # the same weather on both fleets
