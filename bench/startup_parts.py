"""Where a warm `portsim run terminal_a --duration 10 --quiet` spends its CPU, part by part, in
this process and in its forked children, and the wall clock the two cores would give it with no
other load: the parent's CPU plus, for each forked child, what the child takes beyond the work the
parent does beside it (the critical path on the CPU clocks). On a shared machine the wall clock
counts other sessions' work; the CPU clocks hardly do.

    python bench/startup_parts.py [--duration 10] [--serial]

Side by side is `--processes 2`; `--serial` is `--processes 1`.

The same calls as `portsim.cli.run` (run_fleets, write_outputs), in this process; imports are
timed from the interpreter's start (`time.process_time`). Timings only, no assertions.
"""
from __future__ import annotations

import time

T_START = time.process_time()  # the interpreter's start-up is in it

import argparse  # noqa: E402
import os  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

PARTS: list[tuple[str, float]] = []  # (part, CPU [s]) of this process
CHILDREN: list[tuple[str, float, float]] = []  # (child's function, its CPU, this process's CPU beside it) [s]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--serial", action="store_true", help="everything in this process (portsim run --processes 1)")
    args = ap.parse_args()
    c = time.process_time()
    PARTS.append(("interpreter start-up, argparse", c))  # process_time counts from the process start
    from portsim.terminal.run import run_fleets, write_outputs
    from portsim.terminal.scenario import load_terminal_scenario, resolve_scenario
    from portsim.util import forked

    PARTS.append(("imports: scenario, loop, run", time.process_time() - c))
    _time_children(forked)
    c = time.process_time()
    config, net, scenario_id = load_terminal_scenario(resolve_scenario("terminal_a"), duration_s=args.duration)
    PARTS.append(("load the scenario", time.process_time() - c))
    with tempfile.TemporaryDirectory() as tmp:
        c = time.process_time()
        runs = run_fleets(config, net, Path(tmp), ("dual", "single"), parallel=not args.serial)
        PARTS.append(("the fleets' runs (this process)", time.process_time() - c))
        c = time.process_time()
        write_outputs(Path(tmp), runs, config, net, parallel=not args.serial)
        PARTS.append(("KPIs, tables, figures, report (this process)", time.process_time() - c))
    own = sum(cpu for _, cpu in PARTS)
    beyond = sum(max(0.0, child - beside) for _, child, beside in CHILDREN)
    print(f"terminal_a, {args.duration:g} s, {'serial' if args.serial else 'side by side'}; "
          f"load average {os.getloadavg()[0]:.1f}")
    for part, cpu in PARTS:
        print(f"  {part:48s} {cpu:5.2f} s CPU")
    for name, child, beside in CHILDREN:
        print(f"  child {name:42s} {child:5.2f} s CPU (this process beside it {beside:.2f} s)")
    print(f"CPU: this process {own:.2f} s, children {sum(c for _, c, _ in CHILDREN):.2f} s; "
          f"on two free cores about {own + beyond:.2f} s wall")


def _time_children(forked) -> None:
    """Each Forked child reports its CPU with its value; the parent notes its own CPU between the
    fork and `result()` (the work beside the child)."""
    init, result = forked.Forked.__init__, forked.Forked.result

    def timed(fn, *args):
        c = time.process_time()
        return fn(*args), time.process_time() - c

    def new_init(self, fn, *args):
        self._bench = (fn.__name__, time.process_time())
        init(self, timed, fn, *args)

    def new_result(self):
        beside = time.process_time() - self._bench[1]
        value, cpu = result(self)
        CHILDREN.append((self._bench[0], cpu, beside))
        return value

    forked.Forked.__init__, forked.Forked.result = new_init, new_result


if __name__ == "__main__":
    main()
