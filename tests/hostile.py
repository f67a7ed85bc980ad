"""Helpers for the hostile-input tests: a small TOML writer, hypothesis strategies that mutate
scenario documents, job CSVs and raw bytes, the checks every bad-input outcome must pass, and
`run_main` / `scenario_copy` for the command-line cases."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

from hypothesis import strategies as st

from fixture_paths import FIXTURE_NETWORKS_DIR, FIXTURE_SCENARIOS_DIR, TESTS_DIR
from portsim.cli import main

# values a hostile user (or a typo) puts where a number, a string or a table belongs
HOSTILE_VALUES = [0, -1, 1, 0.0, -0.0, -2.5, 1e-300, 1e308, -1e308, 2**63 - 1, -(2**63), 4294967296,
                  math.nan, math.inf, -math.inf, "", "x", "pi/4", "-pi/0", "1e3", True, False, [], [1, "a"], {},
                  {"x": 1}, "\u00e9\u6f22", "a\nb"]


def leaf_paths(doc, prefix=()):
    """Every (path tuple) to a key in the document, tables and arrays of tables included."""
    out = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append(prefix + (k,))
            out += leaf_paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            if isinstance(v, dict):
                out += leaf_paths(v, prefix + (i,))
    return out


def _parent(doc, path):
    node = doc
    for p in path[:-1]:
        node = node[p]
    return node


@st.composite
def mutated_document(draw, base: dict, max_mutations: int = 3) -> dict:
    """A deep copy of `base` with 1..max_mutations of: a key dropped, an unknown key added, a value
    replaced by a hostile one, a number's sign flipped or scaled huge, a table emptied."""
    doc = json.loads(json.dumps(base, allow_nan=True))
    for _ in range(draw(st.integers(1, max_mutations))):
        paths = leaf_paths(doc)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = _parent(doc, path)
        key = path[-1]
        kind = draw(st.sampled_from(["drop", "unknown", "hostile", "flip", "huge", "empty"]))
        if kind == "drop":
            if isinstance(parent, list):
                parent.pop(key)
            else:
                parent.pop(key)
        elif kind == "unknown":
            target = parent[key] if isinstance(parent[key], dict) else parent
            target[draw(st.sampled_from(["colour", "speed_max", "Duration_s", "gains", "x e"]))] = \
                draw(st.sampled_from(HOSTILE_VALUES))
        elif kind == "hostile":
            parent[key] = draw(st.sampled_from(HOSTILE_VALUES))
        elif kind in ("flip", "huge"):
            v = parent[key]
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                parent[key] = -v if kind == "flip" else v * 10**6
            else:
                parent[key] = draw(st.sampled_from(HOSTILE_VALUES))
        else:
            parent[key] = {} if isinstance(parent[key], dict) else []
    return doc


@st.composite
def damaged_bytes(draw, text: str) -> bytes:
    """The file's bytes, maybe truncated, maybe with non-UTF-8 bytes spliced in."""
    data = text.encode()
    if draw(st.booleans()):
        data = data[: draw(st.integers(0, len(data)))]
    if draw(st.booleans()):
        at = draw(st.integers(0, len(data)))
        data = data[:at] + draw(st.sampled_from([b"\xff", b"\xc3\x28", b"\x00", b"\xe9t\xe9"])) + data[at:]
    return data


def assert_one_line(err: str, *names: str) -> str:
    """stderr of a refused run: exactly one line, naming one of `names` (file or option)."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("portsim"), err
    assert "Traceback" not in err
    if names:
        assert any(n in lines[0] for n in names), (lines[0], names)
    return lines[0]


def leftovers(folder: Path) -> list[str]:
    """Hidden temp folders / files portsim would have left in `folder`."""
    return sorted(n for n in os.listdir(folder) if ".tmp-" in n or ".old-" in n)


LOOP = FIXTURE_NETWORKS_DIR / "loop"
LOOP_OPS = FIXTURE_SCENARIOS_DIR / "loop_small_ops.toml"


def sweep_refused(sweep_file: Path, out: Path) -> str:
    """`python -m portsim sweep FILE --out OUT --workers 1` in a child process: exit 2 and nothing
    written; returns its one stderr line (`assert_one_line`)."""
    env = {**os.environ, "PYTHONPATH": str(TESTS_DIR.parent)}
    proc = subprocess.run([sys.executable, "-m", "portsim", "sweep", str(sweep_file), "--out", str(out), "--workers", "1"],
                          capture_output=True, text=True, env=env)
    assert proc.returncode == 2, proc.stderr
    assert not out.exists()
    return assert_one_line(proc.stderr)


def run_main(capsys, *argv) -> tuple[int, str]:
    """`portsim ARGV` in this process: (exit code, what it wrote to stderr)."""
    rc = main([str(a) for a in argv])
    return rc, capsys.readouterr().err


def scenario_copy(tmp_path: Path, old: str = "", new: str = "", network: Path = LOOP, name: str = "s.toml") -> Path:
    """loop_small_ops.toml with its network as an absolute path and one edit."""
    text = LOOP_OPS.read_text().replace('network = "../networks/loop"', f'network = "{network}"')
    if old:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    p = tmp_path / name
    p.write_text(text)
    return p
