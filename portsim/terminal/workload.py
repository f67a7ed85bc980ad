"""Terminal workload: quay cranes, yard blocks and the container job list (pure, no SUMO).

A scenario names its workload in three places:

```toml
[workload]                 # either a CSV job list ...
jobs_csv = "jobs_a.csv"    # relative to the scenario file; columns job_id,kind,size_ft,crane_id,block_id
# ... or a generated one (all four keys; mix defaults to ConFlowGen's 40 / 57 / 3 %)
n_jobs = 200
seed = 7
discharge_share = 0.5
[workload.mix]
"20" = 0.40
"40" = 0.57
"45" = 0.03

[[cranes]]                 # one table per working quay crane (default: every crane point of the network)
point_id = "crane_0"
gross_rate_moves_per_h = 35.0   # crane cycle = 3600 / rate, handover included (portsim.terminal.ops)
handling_s = 15.0

[[blocks]]                 # one table per yard block (default: every block point of the network)
point_id = "block_0"
handover_s = 10.0
```

A crane's queue is the job list filtered by crane, in list order. Generated jobs go round-robin
over the cranes (job i to crane i mod n), so every crane gets its own ordered queue of about
n_jobs / n cranes; size, kind and block are drawn with `numpy.random.default_rng(seed)` in a
fixed order, so a seed gives the same list on every machine.

Bad input -> PortsimInputError, one line naming the file and the key (for a CSV: the file, the
row and the column).
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from portsim.util import streams
from portsim.util.errors import PortsimInputError
from portsim.config.bounds import DURATION_MAX_S, JOBS_MAX
from portsim.config.tables import Table, non_neg_upto
from portsim.terminal.energy import EnergySettings

KINDS = ("discharge", "load")
SIZES_FT = (20, 40, 45)
SIZE_OF_TEXT = {str(s): s for s in SIZES_FT}  # a jobs CSV's size_ft as written -> the size
DEFAULT_MIX = {20: 0.40, 40: 0.57, 45: 0.03}  # terminal.md (ConFlowGen, 45 ft rounded to 3 %)
DEFAULT_GROSS_RATE_MOVES_PER_H = 35.0  # terminal.md: design target 35+ gross moves/h
DEFAULT_CRANE_HANDLING_S = 15.0  # terminal.md: 15 s handling under the quay crane
DEFAULT_BLOCK_HANDOVER_S = 10.0  # terminal.md: 10 s to lift / drop
MIX_TOLERANCE = 1e-9
JOB_CSV_COLUMNS = ("job_id", "kind", "size_ft", "crane_id", "block_id")
WORKLOAD_TOP_KEYS = ("workload", "cranes", "blocks")  # top-level keys parse_workload reads


@dataclass(frozen=True)
class Job:
    """One container move between a quay crane and a yard block.

    discharge: vessel -> crane -> carrier -> block; load: block -> carrier -> crane -> vessel.
    """

    job_id: str
    kind: str  # "discharge" | "load"
    size_ft: int  # 20 | 40 | 45
    crane_id: str
    block_id: str

    @property
    def pickup_point(self) -> str:
        return self.crane_id if self.kind == "discharge" else self.block_id

    @property
    def dropoff_point(self) -> str:
        return self.block_id if self.kind == "discharge" else self.crane_id

    @property
    def teu(self) -> int:
        return 1 if self.size_ft == 20 else 2


@dataclass(frozen=True)
class CraneSpec:
    point_id: str
    gross_rate_moves_per_h: float = DEFAULT_GROSS_RATE_MOVES_PER_H  # [moves/h] when never waiting
    handling_s: float = DEFAULT_CRANE_HANDLING_S  # [s] handover with a docked carrier

    @cached_property  # frozen: worked out once (the dispatcher's ready estimates read it every step)
    def cycle_s(self) -> float:
        """[s] from one handover start to the next when the crane never waits."""
        return 3600.0 / self.gross_rate_moves_per_h


@dataclass(frozen=True)
class BlockSpec:
    point_id: str
    handover_s: float = DEFAULT_BLOCK_HANDOVER_S  # [s] per container, once the carrier is docked


@dataclass(frozen=True)
class DispatchSettings:
    """The scenario's `[dispatch]` (portsim.terminal.ops): policy "nearest" | "assignment";
    horizon_s: a move is dispatched at most this long before its crane is ready (a small pair's
    formation, empty run and, for a load, block handover and loaded run take up to about 10
    minutes on terminal_a); slack_s: and only once its carriers would reach the pick-up at most
    this long before they are needed there (inf: as soon as the horizon allows); keep_pairs: a
    pair stays coupled for its next 40/45 ft job; keep_slack_s: the slack of such a pair (at
    240 s, as a kept pair once had, it stood up to 240 s at the crane: with new pairs formed in a
    median 11 s on terminal_a, formations.csv, the same 120 s as any unit)."""

    policy: str = "nearest"
    horizon_s: float = 600.0
    slack_s: float = 120.0
    keep_pairs: bool = True
    keep_slack_s: float = 120.0


YARD_CRANE_DISTRIBUTIONS = ("gamma", "deterministic")


@dataclass(frozen=True)
class YardCraneSettings:
    """`[yard_crane]`: one stacking crane (ASC / RMG) at each block serves one container at a
    time, first docked first served. Its service time per container (from the start of the
    handover at the transfer point to being back there free; the carrier stands only the block
    handover, `BlockSpec.handover_s`, of it) is drawn per job, the same for both fleets: gamma
    with mean `mean_s` and coefficient of variation `cv`, or `mean_s` exactly. Defaults
    (docs/waits.md, "Yard crane"): terminal.md's ASC at 4 m/s and 10 s to lift or drop, a box in
    a uniformly drawn bay of the waterside half of a 40-bay block of 12 m slots (0-240 m out):
    10 s + 2 x 120 m / 4 m/s + 10 s = 80 s mean, the run's spread (uniform, 0-120 s) cv 0.43."""

    enabled: bool = True
    distribution: str = "gamma"
    mean_s: float = 80.0  # [s]
    cv: float = 0.43

    def draw_s(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n service times [s]."""
        if self.distribution == "deterministic" or self.cv == 0.0:
            return np.full(n, self.mean_s)
        shape = 1.0 / self.cv ** 2
        return rng.gamma(shape, self.mean_s / shape, size=n)


CV_MIN, CV_MAX = 1e-6, 10.0  # a yard crane's coefficient of variation, when not 0


def yard_service_s(jobs: Sequence["Job"], settings: YardCraneSettings, seed: int) -> dict[str, float] | None:
    """Each job's yard-crane service time [s] (job-list order, `streams.YARD_CRANE`), None when
    the yard cranes are off (blocks then serve any number of carriers at once)."""
    if not settings.enabled:
        return None
    s = settings.draw_s(len(jobs), streams.rng(seed, streams.YARD_CRANE))
    return {j.job_id: float(v) for j, v in zip(jobs, s)}


def read_yard_crane(top: Table) -> YardCraneSettings:
    """`[yard_crane]` of a terminal scenario: enabled, distribution, mean_s (> 0), cv (>= 0; 0
    with gamma: deterministic)."""
    d = YardCraneSettings()
    yc = top.sub("yard_crane", {})
    out = YardCraneSettings(yc.get("enabled", bool, d.enabled),
                            yc.get("distribution", str, d.distribution, lambda v: v in YARD_CRANE_DISTRIBUTIONS,
                                   " | ".join(f"{n!r}" for n in YARD_CRANE_DISTRIBUTIONS)),
                            yc.get("mean_s", float, d.mean_s, lambda v: 0 < v <= DURATION_MAX_S, f"in (0, {DURATION_MAX_S:g}] s"),
                            # gamma's shape 1 / cv^2: overflows below 1e-154, and cv > 10 is no crane
                            yc.get("cv", float, d.cv, lambda v: v == 0 or CV_MIN <= v <= CV_MAX,
                                   f"0 (deterministic) or in [{CV_MIN:g}, {CV_MAX:g}]"))
    yc.done()
    return out


@dataclass(frozen=True)
class Workload:
    cranes: tuple[CraneSpec, ...]
    blocks: tuple[BlockSpec, ...]
    jobs: tuple[Job, ...]
    source: str  # "csv:<path>" or "generated:seed=<seed>"
    dispatch: DispatchSettings = DispatchSettings()
    energy: EnergySettings = EnergySettings()  # [energy]: masses and coefficients of both fleets
    yard_crane: YardCraneSettings = YardCraneSettings()  # [yard_crane]: a stacking crane at each block
    jobs_csv: Path | None = None  # the job list's file, as read (None: generated)


def _check_mix(mix: Mapping[int, float]) -> dict[int, float]:
    out = {int(k): float(v) for k, v in mix.items()}
    bad = sorted(set(out) - set(SIZES_FT))
    if bad:
        raise ValueError(f"size {bad[0]} ft is not one of {SIZES_FT}")
    total = sum(out.values())
    if any(v < 0 for v in out.values()) or abs(total - 1.0) > MIX_TOLERANCE:
        raise ValueError(f"shares must be >= 0 and sum to 1 (sum {total!r})")
    return out


def generate_jobs(n_jobs: int, mix: Mapping[int, float] | None, discharge_share: float,
                  cranes: Sequence[CraneSpec | str], blocks: Sequence[BlockSpec | str], seed: int) -> tuple[Job, ...]:
    """`n_jobs` jobs J0001.. : job i works crane i mod len(cranes); per job, in this order, one
    draw each for size (`mix`: size_ft -> share), kind (discharge with `discharge_share`) and block
    (uniform). Deterministic for a seed (`portsim.util.streams.JOBS`)."""
    if n_jobs < 0:
        raise ValueError("n_jobs must be >= 0")
    if not cranes or not blocks:
        raise ValueError("need at least one crane and one block")
    if not 0.0 <= discharge_share <= 1.0:
        raise ValueError("discharge_share must be in [0, 1]")
    shares = _check_mix(DEFAULT_MIX if mix is None else mix)
    sizes = [s for s in SIZES_FT if s in shares]
    p = np.array([shares[s] for s in sizes], dtype=float)
    p = p / p.sum()
    crane_ids = [c if isinstance(c, str) else c.point_id for c in cranes]
    block_ids = [b if isinstance(b, str) else b.point_id for b in blocks]
    rng = streams.rng(seed, streams.JOBS)
    width = max(4, len(str(n_jobs)))
    jobs = []
    for i in range(n_jobs):
        size = sizes[int(rng.choice(len(sizes), p=p))]
        kind = "discharge" if rng.random() < discharge_share else "load"
        block = block_ids[int(rng.integers(len(block_ids)))]
        jobs.append(Job(f"J{i + 1:0{width}d}", kind, size, crane_ids[i % len(crane_ids)], block))
    return tuple(jobs)


def read_jobs_csv(path: str | Path, cranes: Sequence[CraneSpec | str], blocks: Sequence[BlockSpec | str]) -> tuple[Job, ...]:
    """Jobs from a CSV with header job_id,kind,size_ft,crane_id,block_id (extra columns rejected).
    Rows are numbered from 2 (the header is row 1), as a spreadsheet shows them."""
    path = Path(path)
    crane_ids = [c if isinstance(c, str) else c.point_id for c in cranes]
    block_ids = [b if isinstance(b, str) else b.point_id for b in blocks]
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:  # -sig: a spreadsheet's byte-order mark
            rows = list(csv.reader(fh, strict=True))
    except FileNotFoundError:
        raise PortsimInputError(f"{path}: jobs CSV not found") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:  # ValueError: a NUL in the name
        raise PortsimInputError(f"{path}: cannot read jobs CSV ({exc})") from None
    except csv.Error as exc:  # an unclosed quote, a field over the csv module's limit
        raise PortsimInputError(f"{path}: not a readable jobs CSV ({exc})") from None
    if not rows:
        raise PortsimInputError(f"{path}: empty jobs CSV (expected header {','.join(JOB_CSV_COLUMNS)})")
    header = [h.strip() for h in rows[0]]
    for col in JOB_CSV_COLUMNS:
        if col not in header:
            raise PortsimInputError(f"{path}: row 1: missing column {col!r}")
    extra = [h for h in header if h not in JOB_CSV_COLUMNS]
    if extra:
        raise PortsimInputError(f"{path}: row 1: unknown column {extra[0]!r}")
    twice = [h for k, h in enumerate(header) if h in header[:k]]
    if twice:
        raise PortsimInputError(f"{path}: row 1: column {twice[0]!r} twice")
    idx = {h: header.index(h) for h in JOB_CSV_COLUMNS}
    jobs: list[Job] = []
    seen: set[str] = set()
    for n, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue  # blank line
        if len(row) != len(header):
            raise PortsimInputError(f"{path}: row {n}: {len(row)} fields, header has {len(header)}")
        cell = {h: row[i].strip() for h, i in idx.items()}

        def bad(col: str, msg: str) -> PortsimInputError:
            return PortsimInputError(f"{path}: row {n} column {col!r}: {msg}")

        if not cell["job_id"]:
            raise bad("job_id", "empty")
        if cell["job_id"] in seen:
            raise bad("job_id", f"duplicate job id {cell['job_id']!r}")
        seen.add(cell["job_id"])
        if cell["kind"] not in KINDS:
            raise bad("kind", f"{cell['kind']!r} is not one of {', '.join(KINDS)}")
        size = SIZE_OF_TEXT.get(cell["size_ft"])  # not int(): "+20", "2_0"
        if size not in SIZES_FT:
            raise bad("size_ft", f"{cell['size_ft']!r} is not one of {', '.join(map(str, SIZES_FT))}")
        if cell["crane_id"] not in crane_ids:
            raise bad("crane_id", f"unknown crane {cell['crane_id']!r} (known: {', '.join(crane_ids)})")
        if cell["block_id"] not in block_ids:
            raise bad("block_id", f"unknown block {cell['block_id']!r} (known: {', '.join(block_ids)})")
        jobs.append(Job(cell["job_id"], cell["kind"], size, cell["crane_id"], cell["block_id"]))
    if not jobs:
        raise PortsimInputError(f"{path}: no jobs (only a header row)")
    return tuple(jobs)


def write_jobs_csv(jobs: Sequence[Job], path: str | Path) -> None:
    """The job list in the format `read_jobs_csv` reads."""
    with Path(path).open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(JOB_CSV_COLUMNS)
        for j in jobs:
            w.writerow([j.job_id, j.kind, j.size_ft, j.crane_id, j.block_id])


def _point_kinds(points) -> dict[str, str]:
    """point id -> kind from a {id: HandoverPoint} mapping or a sequence of HandoverPoints."""
    values = points.values() if isinstance(points, Mapping) else points
    return {getattr(p, "station_id", p.point_id): p.kind for p in values}  # stations (cranes, blocks)


def _equipment(path: Path, raw: dict, top_key: str, kind: str, kinds: dict[str, str]) -> list[Table]:
    rows = raw.get(top_key)
    if rows is None:
        return []
    if not isinstance(rows, list) or not rows or not all(isinstance(r, dict) for r in rows):
        raise PortsimInputError(f"{path}: {top_key}: expected one or more [[{top_key}]] tables")
    tables, seen = [], set()
    known = sorted(p for p, k in kinds.items() if k == kind)
    for i, row in enumerate(rows):
        t = Table(path, row, f"{top_key}.{i}")
        pid = t.get("point_id", str)
        if kinds.get(pid) != kind:
            raise t.err("point_id", f"{pid!r} is not a {kind} handover point of the network (known: {', '.join(known)})")
        if pid in seen:
            raise t.err("point_id", f"duplicate {kind} {pid!r}")
        seen.add(pid)
        tables.append(t)
    return tables


def parse_workload(path: str | Path, raw: dict, points, seed: int | None = None, default_seed: int = 1) -> Workload:
    """Validate the `[workload]`, `[[cranes]]` and `[[blocks]]` tables of a scenario file.

    path: the scenario file (messages name it; `jobs_csv` is relative to its folder).
    raw: the whole parsed TOML document. points: the network's handover points ({id: point} or a
    list). The caller's top-level `Table` should mark `WORKLOAD_TOP_KEYS` as seen.
    Without [[cranes]] / [[blocks]], every crane / block point of the network works with the
    defaults (35 moves/h, 15 s handling; 10 s block handover).
    seed: the run's seed (`--seed`), which then draws the job list; else [workload] seed, else
    `default_seed` (the scenario's [simulation] seed).
    """
    path = Path(path)
    kinds = _point_kinds(points)
    cranes: list[CraneSpec] = []
    for t in _equipment(path, raw, "cranes", "crane", kinds):
        # a cycle (3600 / rate) of 1 s to the longest run
        rate = t.get("gross_rate_moves_per_h", float, DEFAULT_GROSS_RATE_MOVES_PER_H,
                     lambda v: 3600.0 / DURATION_MAX_S <= v <= 3600.0, f"in [{3600.0 / DURATION_MAX_S:g}, 3600]")
        handling = t.get("handling_s", float, DEFAULT_CRANE_HANDLING_S, lambda v: v >= 0, ">= 0")
        if handling > 3600.0 / rate:
            raise t.err("handling_s", f"{handling} s exceeds the crane cycle 3600 / gross_rate_moves_per_h = {3600.0 / rate:.6g} s")
        t.done()
        cranes.append(CraneSpec(t.data["point_id"], rate, handling))
    if not cranes:
        cranes = [CraneSpec(p) for p, k in kinds.items() if k == "crane"]
    blocks: list[BlockSpec] = []
    for t in _equipment(path, raw, "blocks", "block", kinds):
        handover = t.get("handover_s", float, DEFAULT_BLOCK_HANDOVER_S, *non_neg_upto(DURATION_MAX_S))
        t.done()
        blocks.append(BlockSpec(t.data["point_id"], handover))
    if not blocks:
        blocks = [BlockSpec(p) for p, k in kinds.items() if k == "block"]
    if not cranes:
        raise PortsimInputError(f"{path}: cranes: the network has no crane handover point")
    if not blocks:
        raise PortsimInputError(f"{path}: blocks: the network has no block handover point")

    if "workload" not in raw:
        raise PortsimInputError(f"{path}: workload: missing table")
    wl = Table(path, raw["workload"], "workload")
    csv_path = None
    if "jobs_csv" in wl.data:
        generated = sorted(k for k in ("n_jobs", "seed", "discharge_share", "mix") if k in wl.data)
        if generated:
            raise wl.err(generated[0], "not allowed together with jobs_csv (a job list is read or generated, not both)")
        name = wl.get("jobs_csv", str, check=bool, what="a file name")
        wl.done()
        csv_path = Path(name) if Path(name).is_absolute() else path.parent / name
        jobs = read_jobs_csv(csv_path, cranes, blocks)
        source = f"csv:{name}"
    else:
        n_jobs = wl.get("n_jobs", int, check=lambda v: 0 < v <= JOBS_MAX, what=f"in 1..{JOBS_MAX}")
        wl_seed = wl.get("seed", int, default_seed, check=lambda v: v >= 0, what=">= 0")
        seed = wl_seed if seed is None else int(seed)
        share = wl.get("discharge_share", float, 0.5, lambda v: 0.0 <= v <= 1.0, "in [0, 1]")
        mix = dict(DEFAULT_MIX)
        if "mix" in wl.data:
            mt = wl.sub("mix")
            mix = {}
            for key in mt.data:
                if key not in {str(s) for s in SIZES_FT}:
                    raise mt.err(key, f"unknown key (sizes are {', '.join(map(str, SIZES_FT))})")
                mix[int(key)] = mt.get(key, float, check=lambda v: v >= 0, what=">= 0")
            mt.done()
            total = sum(mix.values())
            if abs(total - 1.0) > MIX_TOLERANCE:
                raise wl.err("mix", f"shares sum to {total!r}, not 1 (tolerance {MIX_TOLERANCE:g})")
        else:
            wl.seen.add("mix")
        wl.done()
        jobs = generate_jobs(n_jobs, mix, share, cranes, blocks, seed)
        source = f"generated:seed={seed}"
    if not jobs:
        raise PortsimInputError(f"{path}: workload: the job list is empty")
    return Workload(tuple(cranes), tuple(blocks), jobs, source, jobs_csv=csv_path)
