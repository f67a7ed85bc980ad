"""Layer 6, `sweep`: many terminal runs over axes of scenario keys and seeds, on Dask.

Owns: sweep files (`spec`: `sweeps/NAME.toml` -> a validated plan of runs, each with a stable
key; tied axes or each fleet on its own sizes), scenario overrides by dotted key (`overrides`),
the one adapter to the terminal layer (`adapter`: scenario + overrides + seed + duration + fleet
-> KPIs), running the plan on a
dask.distributed cluster with per-run storage and restarts (`execute`, `store`), runs.csv and
summary.csv with t-distribution confidence intervals and the break-even point (`summary`), the
sizing answer (`sizing`: per fleet the smallest fleet at 90% / 95% of the cranes' rate), and the
sweep figures (`figures`).
May import: `portsim.util`, `portsim.config`, and `portsim.terminal` through `adapter` only
(so the terminal's internals can change behind one function); dask.distributed, scipy,
matplotlib.
"""
