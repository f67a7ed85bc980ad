"""Bounds of the command line's and the scenarios' run settings, without numpy or the core: the
command line's argument checks and its --help read them before anything heavy is imported."""

DURATION_MAX_S = 1.0e6  # [s] longest simulated run (11.6 days): beyond it SUMO's millisecond clock and
# the logs grow without purpose, and `inf` or 1e300 would overflow the step counts
SEED_MAX = 2**31 - 1  # SUMO's --seed is a signed 32-bit int
SEEDS_MAX = 10_000  # seeds of one sweep (a count, a list or --seeds)
ID_MAX_CHARS = 100  # a scenario's or sweep's id names a folder (the file system takes 255 bytes, with suffixes)
SUMO_TICK_S = 0.001  # [s] SUMO's clock counts milliseconds: its step is a whole number of them
LENGTH_MAX_M = 1000.0  # [m] a distance setting (a look-ahead, a gap, a margin) beyond a terminal's size is a
# typo, and 1e300 would size the arrays sampled along it
BODY_MAX_M = 100.0  # [m] a vehicle's dimension or a pair's spacing (`portsim net check`'s bound too)
JOBS_MAX = 1_000_000  # generated jobs: 35 moves/h at 30 cranes over the longest run is 290 000
