"""Scenario overrides by dotted key, applied to the raw TOML document, and a TOML writer for it.

A dotted key walks the document: `fleets.single_agvs`, `workload.mix.40`; in an array of
tables a segment is an index (`cranes.0.gross_rate_moves_per_h`) or `*` for every element
(`cranes.*.gross_rate_moves_per_h`). Missing tables on the way are created; whether the key
is allowed is left to the scenario loader, so an override is validated exactly like the file.
"""
from __future__ import annotations

import copy
import json
import math
import re
from typing import Any, Mapping

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def apply_overrides(raw: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict:
    """A deep copy of `raw` with each dotted key set to its value. ValueError names the key."""
    out = copy.deepcopy(dict(raw))
    for key, value in overrides.items():
        _set(out, key, key.split("."), value)
    return out


def _set(node: Any, key: str, parts: list[str], value: Any) -> None:
    head, rest = parts[0], parts[1:]
    if head == "":
        raise ValueError(f"{key}: empty segment in the dotted key")
    if isinstance(node, list):
        if head == "*":
            targets = node
        elif head.isdigit() and int(head) < len(node):
            targets = [node[int(head)]]
        else:
            raise ValueError(f"{key}: {head!r} is not an index of an array of {len(node)} (use 0..{len(node) - 1} or *)")
        if not rest:
            raise ValueError(f"{key}: ends at an array element; name a key inside it")
        for t in targets:
            _set(t, key, rest, value)
        return
    if not isinstance(node, dict):
        raise ValueError(f"{key}: {head!r} is below a value, not a table")
    if not rest:
        if isinstance(node.get(head), (dict, list)) and not isinstance(value, type(node[head])):
            raise ValueError(f"{key}: would replace a table or array with a value")
        node[head] = copy.deepcopy(value)
        return
    if head not in node:
        node[head] = {}
    elif isinstance(node[head], list) and not all(isinstance(e, dict) for e in node[head]):
        raise ValueError(f"{key}: {head!r} is an array of values, not of tables")
    _set(node[head], key, rest, value)


# ----- TOML writer (plain data: tables, arrays of tables, strings, numbers, booleans, arrays) ----
def dumps(doc: Mapping[str, Any]) -> str:
    """TOML text that `tomllib.loads` reads back to `doc` (tested round trip)."""
    lines: list[str] = []
    _table(doc, [], lines)
    return "\n".join(lines).strip("\n") + "\n"


def _key(k: str) -> str:
    return k if _BARE_KEY.match(k) else json.dumps(k)


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(e, dict) for e in v)


def _table(d: Mapping[str, Any], path: list[str], lines: list[str]) -> None:
    for k, v in d.items():
        if not isinstance(v, dict) and not _is_table_array(v):
            lines.append(f"{_key(k)} = {_value(v)}")
    for k, v in d.items():
        if isinstance(v, dict):
            lines += ["", f"[{'.'.join(_key(p) for p in path + [k])}]"]
            _table(v, path + [k], lines)
        elif _is_table_array(v):
            for element in v:
                lines += ["", f"[[{'.'.join(_key(p) for p in path + [k])}]]"]
                _table(element, path + [k], lines)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(e) for e in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(e)}" for k, e in v.items()) + "}"
    raise ValueError(f"cannot write {type(v).__name__} {v!r} as TOML")
