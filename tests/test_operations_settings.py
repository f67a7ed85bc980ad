"""Scenario settings of terminal operations: [dispatch] policy and [energy] (validated, one line
naming the file and the key), and where they reach the fleets."""
from __future__ import annotations

import pytest

from fixture_paths import FIXTURE_SCENARIOS_DIR
from portsim.terminal.energy import CONTAINER_MASS_KG, SINGLE_AGV_ENERGY, SMALL_AGV_ENERGY, EnergySettings
from portsim.terminal.scenario import load_terminal_scenario
from portsim.util.errors import PortsimInputError

BASE = FIXTURE_SCENARIOS_DIR / "loop_ops.toml"


def _with(tmp_path, extra: str):
    text = BASE.read_text().replace('network = "../networks/loop"', f'network = "{FIXTURE_SCENARIOS_DIR.parent / "networks" / "loop"}"')
    p = tmp_path / "s.toml"
    p.write_text(text + "\n" + extra)
    return p


def test_defaults_without_the_tables(tmp_path):
    config, _, _ = load_terminal_scenario(_with(tmp_path, ""))
    assert config.workload.dispatch.policy == "nearest"
    assert config.workload.energy == EnergySettings()
    assert config.workload.energy.single == SINGLE_AGV_ENERGY and config.workload.energy.small == SMALL_AGV_ENERGY
    # Li-ion by default: 22 t chassis + 4 t pack, 7.2 t + 1.6 t (terminal/energy.py's sources)
    assert (SINGLE_AGV_ENERGY.empty_mass_kg, SMALL_AGV_ENERGY.empty_mass_kg) == (26000.0, 8800.0)



def test_a_scenario_of_a_network_a_duration_and_a_job_count(tmp_path):
    """What a user writes first: the network, [simulation] duration_s and [workload] n_jobs. It gets
    the rac (the controller that docks with its defaults) and its envelope's yaw-acceleration
    bound (half the printed 0.25 rad/s^2), the network's cranes at their design rate, 5 single
    and 10 small AGVs per crane, the same settings for both fleets."""
    p = tmp_path / "mine.toml"
    p.write_text(f'id = "mine"\nnetwork = "{FIXTURE_SCENARIOS_DIR.parent / "networks" / "loop"}"\n'
                 "[simulation]\nduration_s = 60\n[workload]\nn_jobs = 10\n")
    config, _, _ = load_terminal_scenario(p)
    n_cranes = len(config.workload.cranes)
    assert n_cranes == 1
    assert (config.n_single_agvs, config.n_small_agvs) == (5 * n_cranes, 10 * n_cranes)
    for fleet in ("dual", "single"):
        fc = config.of_fleet(fleet)
        assert fc.fleet.controller == "rac"
        assert fc.driving.yaw_accel_radps2 == pytest.approx(0.125, rel=1e-12)
    with pytest.raises(PortsimInputError) as exc:  # a controller named wrong still fails, naming the key
        p.write_text(p.read_text() + '[controller]\nname = "lqr"\n')
        load_terminal_scenario(p)
    assert str(exc.value).startswith(f"{p}: [controller] name:")


def test_a_fleet_that_does_not_fit_the_depot_is_refused_at_load_naming_its_key(tmp_path):
    """A network without [[buffer]] stretches (single_lane_terminal: 26 generated depot slots of
    20 m on 11 edges, for 4 cranes): the default 10 small AGVs per crane do not fit. Refused when the
    scenario loads, one line naming the file and the key and saying it is the default (was: a
    keyless "dual fleet: ..." once the run had started); a size that fits loads."""
    net = FIXTURE_SCENARIOS_DIR.parent / "networks" / "single_lane_terminal"
    p = tmp_path / "mine.toml"
    base = f'id = "mine"\nnetwork = "{net}"\n[simulation]\nduration_s = 60\n[workload]\nn_jobs = 10\n'
    p.write_text(base)
    with pytest.raises(PortsimInputError) as exc:
        load_terminal_scenario(p)
    assert str(exc.value) == (f"{p}: [fleets] small_agvs: the small fleet's 40 AGVs do not fit in the depot of "
                              "single_lane_terminal (26 slots of 20 m on 11 edges without a handover point; the default, 10 per crane: set "
                              "[fleets] small_agvs)")
    p.write_text(base + "[fleets]\nsmall_agvs = 27\n")
    with pytest.raises(PortsimInputError) as exc:
        load_terminal_scenario(p)
    assert str(exc.value) == (f"{p}: [fleets] small_agvs: the small fleet's 27 AGVs do not fit in the depot of "
                              "single_lane_terminal (26 slots of 20 m on 11 edges without a handover point)")
    p.write_text(base + "[fleets]\nsmall_agvs = 26\n")
    config, _, _ = load_terminal_scenario(p)
    assert (config.n_single_agvs, config.n_small_agvs) == (20, 26)

def test_one_battery_technology_for_both_fleets(tmp_path):
    config, _, _ = load_terminal_scenario(_with(tmp_path, '[energy]\nbattery = "lead-acid"\n'))
    e = config.workload.energy
    # the lead-acid pack: 12 t on the 15 m AGV (34 t, Maasvlakte 2), 4.8 t on the small one (12 t)
    assert (e.battery, e.single.empty_mass_kg, e.small.empty_mass_kg) == ("lead-acid", 34000.0, 12000.0)
    with pytest.raises(PortsimInputError, match=r"\[energy\] battery"):
        load_terminal_scenario(_with(tmp_path, '[energy]\nbattery = "nimh"\n'))


def test_settings_are_read(tmp_path):
    p = _with(tmp_path, '[dispatch]\npolicy = "assignment"\n[energy.small]\nempty_mass_kg = 9000.0\nregen_share = 0.5\n'
                        '[energy.single]\naux_power_w = 0.0\n[energy.container_mass_kg]\n40 = 25000.0\n')
    config, _, _ = load_terminal_scenario(p)
    e = config.workload.energy
    assert config.workload.dispatch.policy == "assignment"
    assert (e.small.empty_mass_kg, e.small.regen_share, e.small.aux_power_w) == (9000.0, 0.5, SMALL_AGV_ENERGY.aux_power_w)
    assert e.single.aux_power_w == 0.0 and e.single.empty_mass_kg == SINGLE_AGV_ENERGY.empty_mass_kg
    assert e.container_mass_kg == {**CONTAINER_MASS_KG, 40: 25000.0}


@pytest.mark.parametrize("extra, message", [
    ('[dispatch]\npolicy = "auction"\n', "[dispatch] policy: must be 'nearest' | 'assignment' (got 'auction')"),
    ('[dispatch]\nrule = "nearest"\n', "[dispatch] rule: unknown key"),
    ("[energy.small]\nregen_share = 1.5\n", "[energy.small] regen_share: must be in [0, 1] (got 1.5)"),
    ("[energy.single]\nempty_mass_kg = 0.0\n", "[energy.single] empty_mass_kg: must be > 0 (got 0.0)"),
    ("[energy.single]\ndrivetrain_efficiency = 1.2\n", "[energy.single] drivetrain_efficiency: must be in (0, 1] (got 1.2)"),
    ("[energy.small]\naux_power_w = -1.0\n", "[energy.small] aux_power_w: must be >= 0 (got -1.0)"),
    ('[energy.small]\nrolling_resistance = "low"\n', "[energy.small] rolling_resistance: expected a number, got str 'low'"),
    ("[energy.container_mass_kg]\n30 = 1.0\n", "[energy.container_mass_kg] 30: unknown key"),
    ("[energy.container_mass_kg]\n20 = -1.0\n", "[energy.container_mass_kg] 20: must be > 0 (got -1.0)"),
    ("[energy.medium]\nempty_mass_kg = 1.0\n", "[energy] medium: unknown key"),
])
def test_bad_settings_name_file_and_key(tmp_path, extra, message):
    p = _with(tmp_path, extra)
    with pytest.raises(PortsimInputError) as exc:
        load_terminal_scenario(p)
    assert str(exc.value) == f"{p}: {message}"


def test_dispatch_horizon_and_keep_pairs(tmp_path):
    config, _, _ = load_terminal_scenario(_with(tmp_path, ""))
    assert (config.workload.dispatch.horizon_s, config.workload.dispatch.keep_pairs) == (600.0, True)
    config, _, _ = load_terminal_scenario(_with(tmp_path, "[dispatch]\nhorizon_s = inf\nkeep_pairs = false\n"))
    assert (config.workload.dispatch.horizon_s, config.workload.dispatch.keep_pairs) == (float("inf"), False)
    dp = load_terminal_scenario(_with(tmp_path, "[dispatch]\nslack_s = 90\nkeep_slack_s = inf\n"))[0].workload.dispatch
    assert (dp.slack_s, dp.keep_slack_s) == (90.0, float("inf"))
    for extra, message in [("[dispatch]\nslack_s = -1\n", "[dispatch] slack_s: must be a number > 0 (inf: no slack rule), got -1"),
                           ("[dispatch]\nkeep_slack_s = true\n",
                            "[dispatch] keep_slack_s: must be a number > 0 (inf: no slack rule), got True"),("[dispatch]\nhorizon_s = 0\n", "[dispatch] horizon_s: must be a number > 0 (inf: no horizon), got 0"),
                           ("[dispatch]\nhorizon_s = nan\n", "[dispatch] horizon_s: must be a number > 0 (inf: no horizon), got nan"),
                           ('[dispatch]\nkeep_pairs = "yes"\n', "[dispatch] keep_pairs: expected bool, got str 'yes'")]:
        p = _with(tmp_path, extra)
        with pytest.raises(PortsimInputError) as exc:
            load_terminal_scenario(p)
        assert str(exc.value) == f"{p}: {message}"
