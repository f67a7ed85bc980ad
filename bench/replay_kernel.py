"""The control kernel alone, on the calls of a real run: capture `kernel.fleet_advance`'s arguments
for SUMO steps A..B of a fleet's run of terminal_a, then re-run them (each call on fresh copies)
and print the best CPU time per call and a digest of every array the kernel writes (the same
digest before and after a change: the same numbers, bit for bit). The path bank, which the
kernel only reads, is stored once per rebuild and not copied for each call.

    python bench/replay_kernel.py capture --fleet dual --steps 6000 6600 --out calls.pkl
    python bench/replay_kernel.py replay calls.pkl [--repeats 9]

Timings only (CPU clock of this thread); compare two commits on the same capture.
"""
from __future__ import annotations

import portsim  # noqa: F401  (first: the reproducible numpy)

import argparse
import hashlib
import pickle
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

READ_ONLY = (2, 3, 4, 5)  # p, lim, sup, fc: read-only numbers (left out of the digest)
BANK = (6, 7, 8)  # bank_s, bank_table, bank_offset: read-only, shared by the calls until the bank is rebuilt
TUPLES = (2, 3, 4, 5)  # passed as tuples, as `AgvFleet.advance` does


def capture(fleet: str, first: int, last: int, out: Path) -> None:
    from portsim.core import kernel
    from portsim.terminal import run
    from portsim.terminal.scenario import load_terminal_scenario, resolve_scenario

    original, calls, k = kernel.fleet_advance, [], [0]
    banks: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # id -> (the bank's array, its copy): one copy per bank

    def kept(i, a):
        if i in BANK:  # the original is held, so its id is not reused while the capture runs
            return banks.setdefault(id(a), (a, a.copy()))[1]
        return a.copy() if isinstance(a, np.ndarray) else a

    def recording(*args):
        if first <= k[0] < last:
            calls.append([kept(i, a) for i, a in enumerate(args)])
        k[0] += 1
        return original(*args)

    kernel.fleet_advance = recording
    config, net, _ = load_terminal_scenario(resolve_scenario("terminal_a"))
    config = replace(config, duration_s=(last + 1) * config.sumo_step_s)
    with tempfile.TemporaryDirectory() as tmp:
        run.run_fleet(config.of_fleet(fleet), net, Path(tmp) / "run")
    calls = [[tuple(np.asarray(a).tolist()) if i in TUPLES else a for i, a in enumerate(c)] for c in calls]
    out.write_bytes(pickle.dumps(calls))
    print(f"{len(calls)} calls of the {fleet} fleet captured to {out}")


def replay(path: Path, repeats: int) -> None:
    from portsim.core import kernel

    calls = pickle.loads(path.read_bytes())
    fresh = lambda c: [a.copy() if isinstance(a, np.ndarray) and i not in BANK else a for i, a in enumerate(c)]  # noqa: E731
    kernel.fleet_advance(*fresh(calls[0]))  # compiled or loaded before timing
    best, digest = np.inf, None
    for _ in range(repeats):
        prepared = [fresh(c) for c in calls]
        t0 = time.thread_time()
        for c in prepared:
            kernel.fleet_advance(*c)
        best = min(best, time.thread_time() - t0)
        h = hashlib.sha1()
        for c in prepared:
            for i, a in enumerate(c):
                if isinstance(a, np.ndarray) and i not in READ_ONLY + BANK:
                    h.update(a.tobytes())
        digest = h.hexdigest()
    print(f"{len(calls)} calls: best {best / len(calls) * 1e6:.1f} us a call; digest {digest}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("capture")
    c.add_argument("--fleet", choices=("dual", "single"), default="dual")
    c.add_argument("--steps", type=int, nargs=2, default=(6000, 6600), metavar=("A", "B"))
    c.add_argument("--out", type=Path, required=True)
    r = sub.add_parser("replay")
    r.add_argument("calls", type=Path)
    r.add_argument("--repeats", type=int, default=9)
    args = ap.parse_args()
    if args.cmd == "capture":
        capture(args.fleet, args.steps[0], args.steps[1], args.out)
    else:
        replay(args.calls, args.repeats)


if __name__ == "__main__":
    main()
