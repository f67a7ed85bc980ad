"""Quick timing of SumoBridge: moveToXY and simulationStep cost for 24 controlled vehicles.

Not a test. Run: python bench/sumo_bridge_timing.py [lateral_resolution_m]  (builds a 2-lane 1 km road in a temp dir)
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from portsim.core.vehicle import SMALL_AGV
from portsim.sumo.bridge import SumoBridge, _binary

N_VEH = 24
N_STEPS = 2000
STEP_S = 0.1  # [s]
SPEED_MPS = 5.0


def build_net(folder: Path) -> Path:
    (folder / "n.nod.xml").write_text('<nodes><node id="a" x="0" y="0"/><node id="b" x="1000" y="0"/></nodes>')
    (folder / "e.edg.xml").write_text('<edges><edge id="ab" from="a" to="b" numLanes="2" speed="10"/></edges>')
    net = folder / "net.net.xml"
    subprocess.run([_binary("netconvert"), "-n", str(folder / "n.nod.xml"), "-e", str(folder / "e.edg.xml"),
                    "-o", str(net)], check=True, capture_output=True)
    return net


def main(lateral_resolution_m: float | None = None) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        net = build_net(Path(tmp))
        ids = [f"v{i}" for i in range(N_VEH)]
        lane = np.arange(N_VEH) % 2
        x0 = 20.0 + 10.0 * (np.arange(N_VEH) // 2)  # [m] 12 per lane, 10 m apart
        y = np.where(lane == 0, -4.8, -1.6)
        th = np.zeros(N_VEH)
        with SumoBridge(net, step_length_s=STEP_S, lateral_resolution_m=lateral_resolution_m) as b:
            for vid in ids:
                b.add_vehicle(vid, SMALL_AGV.type_id, ["ab"])
            t_place = t_step = t_raw = t_read = 0.0
            mv = b.api.vehicle.moveToXY
            for k in range(N_STEPS):
                x = x0 + SPEED_MPS * STEP_S * k
                t0 = time.perf_counter()
                b.place(ids, x, y, th, speed_mps=SPEED_MPS)
                t1 = time.perf_counter()
                b.step()
                t2 = time.perf_counter()
                b.positions(ids)
                t3 = time.perf_counter()
                t_place += t1 - t0
                t_step += t2 - t1
                t_read += t3 - t2
                # the bare libsumo call, same pose again (idempotent), for the wrapper overhead
                t4 = time.perf_counter()
                for i, vid in enumerate(ids):
                    mv(vid, "", -1, float(x[i]), float(y[i]), 90.0, 2, 100.0)
                t_raw += time.perf_counter() - t4
            assert len(b.vehicle_ids()) == N_VEH
        n_calls = N_STEPS * N_VEH
        print(f"{N_VEH} vehicles, {N_STEPS} steps of {STEP_S} s, lateral resolution {lateral_resolution_m}")
        print(f"place() per vehicle (moveToXY + setPreviousSpeed + numpy): {1e6 * t_place / n_calls:.2f} us")
        print(f"bare libsumo moveToXY per call: {1e6 * t_raw / n_calls:.2f} us")
        print(f"simulationStep per step: {1e6 * t_step / N_STEPS:.1f} us")
        print(f"positions() per vehicle (getPosition + getAngle): {1e6 * t_read / n_calls:.2f} us")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else None)
