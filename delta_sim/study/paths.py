"""Field paths in a scenario document: `disturbances[0].magnitude`, `controllers[pd].gains.kp`,
`controllers[*].disturbed`, `gains.kp[0]`: parsed, listed, read and set.

They are the vocabulary of a study's `grid`, `random`, `tune` and `set` sections. A path that
does not exist is a KeyError naming it and the closest valid path; a per-joint value given as
one number is broadcast to three when one element is set.
"""

from __future__ import annotations

import copy
import difflib
import re
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = [
    "apply_values",
    "get_all",
    "get_path",
    "parse_path",
    "set_path",
    "valid_paths",
]


_STEP = re.compile(r"\.?([A-Za-z_][A-Za-z0-9_]*)|\[([^\]]+)\]|\.(\d+)")


def parse_path(path: str) -> tuple[str | int, ...]:
    """Steps of a field path: keys (str), list indices (int), `[name]` as "=name", `[*]` as
    "*". `controllers.0.gains.kp` is accepted as `controllers[0].gains.kp`."""
    steps: list[str | int] = []
    pos = 0
    while pos < len(path):
        m = _STEP.match(path, pos)
        if m is None or m.end() == pos or (pos == 0 and path.startswith(".")):
            raise KeyError(f"malformed field path {path!r} at character {pos + 1}")
        key, bracket, dotted_index = m.groups()
        if key is not None:
            steps.append(key)
        elif dotted_index is not None:
            steps.append(int(dotted_index))
        elif bracket.strip() == "*":
            steps.append("*")
        elif bracket.strip().lstrip("-").isdigit():
            steps.append(int(bracket))
        else:
            steps.append("=" + bracket.strip())
        pos = m.end()
    if not steps:
        raise KeyError("empty field path")
    return tuple(steps)


def _format_steps(steps: Sequence[str | int]) -> str:
    out = ""
    for step in steps:
        if isinstance(step, int):
            out += f"[{step}]"
        elif step == "*":
            out += "[*]"
        elif step.startswith("="):
            out += f"[{step[1:]}]"
        else:
            out += f".{step}" if out else step
    return out


def valid_paths(data: Any, prefix: tuple[str | int, ...] = ()) -> list[str]:
    """Every field path of resolved scenario data (controllers by name), for suggestions."""
    paths = [_format_steps(prefix)] if prefix else []
    if isinstance(data, dict):
        for key, value in data.items():
            paths += valid_paths(value, (*prefix, key))
    elif isinstance(data, list):
        named = prefix == ("controllers",)
        for i, value in enumerate(data):
            step: str | int = f"={value['name']}" if named and isinstance(value, dict) else i
            paths += valid_paths(value, (*prefix, step))
    return paths


def _unknown(path: str, data: Mapping[str, Any]) -> KeyError:
    close = difflib.get_close_matches(path, valid_paths(data), n=1, cutoff=0.4)
    hint = f"; the closest valid path is {close[0]!r}" if close else ""
    return KeyError(f"unknown field path {path!r}{hint}")


def _children(node: Any, step: str | int, path: str, root: Mapping[str, Any]) -> list[Any]:
    """The keys/indices of node that step selects."""
    if isinstance(node, dict):
        if isinstance(step, str) and not step.startswith("=") and step != "*" and step in node:
            return [step]
        raise _unknown(path, root)
    if isinstance(node, list):
        if step == "*":
            return list(range(len(node)))
        if isinstance(step, int) and -len(node) <= step < len(node):
            return [step % len(node)]
        if isinstance(step, str) and step.startswith("="):
            hits = [
                i for i, x in enumerate(node) if isinstance(x, dict) and x.get("name") == step[1:]
            ]
            if hits:
                return hits
        raise _unknown(path, root)
    raise _unknown(path, root)


def get_path(data: Mapping[str, Any], path: str) -> Any:
    """The value at a path without wildcards (KeyError naming the closest valid path)."""
    node: Any = data
    for step in parse_path(path):
        if isinstance(node, (int, float)) and isinstance(step, int) and 0 <= step < 3:
            return node
        (child,) = _children(node, step, path, data)
        node = node[child]
    return node


def get_all(data: Mapping[str, Any], path: str) -> list[Any]:
    """Every value a path selects, wildcards included (`controllers[*].gains.kp[*]`), in
    document order; a per-joint value given as one number counts once per joint selected
    (KeyError naming the closest valid path)."""
    steps = parse_path(path)
    found: list[Any] = []

    def visit(node: Any, i: int) -> None:
        if i == len(steps):
            found.append(node)
            return
        step = steps[i]
        scalar = isinstance(node, (int, float)) and not isinstance(node, bool)
        if scalar and (step == "*" or (isinstance(step, int) and 0 <= step < 3)):
            for _ in range(3 if step == "*" else 1):
                visit(node, i + 1)
            return
        for child in _children(node, step, path, data):
            visit(node[child], i + 1)

    visit(data, 0)
    return found


def set_path(data: dict[str, Any], path: str, value: Any) -> None:
    """Set the value at path in data (in place); `[*]` sets every selected entry."""
    steps = parse_path(path)

    def visit(node: Any, i: int) -> None:
        step = steps[i]
        unset = isinstance(node, dict) and isinstance(step, str) and node.get(step, 0) is None
        if unset and i + 1 < len(steps):
            raise KeyError(
                f"field path {path!r}: {_format_steps(steps[: i + 1])} is not set in the "
                "base scenario (set it first, e.g. in the study's `set:`)"
            )
        for child in _children(node, step, path, data):
            if i + 1 == len(steps):
                node[child] = copy.deepcopy(value)
                continue
            nxt = node[child]
            scalar = isinstance(nxt, (int, float)) and not isinstance(nxt, bool)
            if scalar and (isinstance(steps[i + 1], int) or steps[i + 1] == "*"):
                node[child] = nxt = [nxt, nxt, nxt]  # per-joint scalar broadcast to three
            visit(nxt, i + 1)

    visit(data, 0)


def apply_values(data: Mapping[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of data with each path set to its value, in order."""
    out = copy.deepcopy(dict(data))
    for path, value in values.items():
        set_path(out, path, value)
    return out
