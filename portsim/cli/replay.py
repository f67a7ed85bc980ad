"""`python -m portsim replay D [--fleet dual|single] [--start S] [--end S] [--out FILE]`: an
animation of run folder D over the network map (`portsim.terminal.replay` says what is drawn)."""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from portsim.util.errors import PortsimInputError
from portsim.util.output import atomic_output_file
from portsim.util.progress import progress


def _time_arg(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds >= 0 (got {text.strip()})")
    return v


def _fps_arg(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected frames per second, got {text!r}") from None
    if not (math.isfinite(v) and 1 <= v <= 100):
        raise argparse.ArgumentTypeError(f"must be in [1, 100] (got {text.strip()})")
    return v


def cmd_replay(args) -> int:
    from portsim.terminal import replay

    start = 0.0 if args.start is None else args.start
    end = math.inf if args.end is None else args.end
    if end < start:
        raise PortsimInputError(f"--end {args.end:g}: must not be before --start ({start:g})")
    files = replay.locate(Path(args.run_dir), args.fleet)
    out = Path(args.out) if args.out else Path(args.run_dir) / f"replay_{files.fleet or 'run'}.gif"
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise PortsimInputError(f"--out {out}: expected a .gif or .mp4 file name")
    if suffix == ".mp4" and not replay.mp4_available():
        raise PortsimInputError(f"--out {out}: no MP4 writer installed (pip install imageio-ffmpeg); write a .gif instead")
    last = replay.last_fcd_time(files.fcd)
    total = max(0.0, min(end, last if last is not None else start) - start)
    title = f"{files.fleet} fleet  " if files.fleet else ""
    with atomic_output_file(out) as tmp:
        with progress(total, f"replay {title.strip() or 'run'} (simulated s)", args.quiet, unit="s") as bar:
            n = replay.render(files, tmp, start, end, args.fps,
                              progress=bar, title=title)
    if not args.quiet:
        print(f"wrote {out} ({n} frames at {args.fps:g} fps)")
    return 0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("replay", help="animate a finished run (GIF or MP4) from its FCD output over the network map",
                              description="Animate run folder D: each AGV an oriented rectangle of its true size coloured "
                                          "by state, containers, crane and block points, the clock.")
    p.add_argument("run_dir", metavar="D", help="a run folder written by `portsim run`")
    p.add_argument("--fleet", choices=("dual", "single"), help="which fleet of an operations run [default: dual]")
    p.add_argument("--start", type=_time_arg, help="first simulated second shown [default: 0]")
    p.add_argument("--end", type=_time_arg, help="last simulated second shown [default: the end of the run]")
    p.add_argument("--fps", type=_fps_arg, default=10.0, help="frames per second; one frame per FCD timestep [default: 10]")
    p.add_argument("--out", metavar="FILE", help="a .gif, or .mp4 with imageio-ffmpeg installed [default: D/replay_<fleet>.gif]")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    p.set_defaults(func=cmd_replay)
