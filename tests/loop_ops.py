"""The dual-fleet operations setup on the loop fixture that several tests share: four small AGVs
on one crane and one block, the paper's S3 SMC gains at a relaxed 5 rad/s^2."""
from __future__ import annotations

from fixture_paths import FIXTURE_NETWORKS_DIR
from portsim.core.kinematics import ActuatorLimits
from portsim.cosim.fleet import FleetSettings
from portsim.cosim.loop import CosimConfig, DrivingSettings
from portsim.network.net import load_handover_points, load_net, net_file_of
from portsim.core.vehicle import SMALL_AGV
from portsim.terminal.spots import depot_slots
from portsim.terminal.ops import TerminalOps
from portsim.terminal.run import driving_travel
from portsim.terminal.workload import BlockSpec, CraneSpec

LOOP = FIXTURE_NETWORKS_DIR / "loop"
GAINS = (("eps1", 0.01), ("eps2", 0.01), ("xi1", 0.001), ("xi2", 0.01), ("k1", 1.5), ("k2", 1.5))
AGV_IDS = ["A01", "A02", "A03", "A04"]


def dual_ops_on_loop(jobs, duration_s: float):
    """(net, ops, depot slots, config) for `jobs` on the loop's crane_0 (36 moves/h, 15 s) and block_0."""
    net = load_net(net_file_of(LOOP))
    points = {p.point_id: p for p in load_handover_points(LOOP, net)}
    ops = TerminalOps(jobs, [CraneSpec("crane_0", 36.0, 15.0)], [BlockSpec("block_0", 10.0)], "dual", AGV_IDS,
                      travel=driving_travel(DrivingSettings()))
    slots = depot_slots(net, points, len(AGV_IDS), SMALL_AGV.length_m)
    config = CosimConfig(net_file_of(LOOP), points, duration_s=duration_s,
                         fleet=FleetSettings(controller="smc", gains=GAINS, limits=ActuatorLimits(ang_accel_max_radps2=5.0)))
    return net, ops, slots, config
