"""The one-line messages a user sees for a scenario (or study) that fails its schema.

pydantic reports a ValidationError as a list of errors with a location, a type, a context and the
bad input; describe() turns one of them into "field.path: what is allowed, got value", in the
scenario's own vocabulary (list entries by index, a union member's tag left out, long values
shortened). error_lines() does it for every error of a ValidationError (each line once), and
depth_problem() rejects a document nested too deeply before pydantic sees it.

Apart from the schema (delta_sim.experiment.schema) and the loader (delta_sim.experiment.scenario)
because it is about wording, not about what a scenario is; study and suite files
(delta_sim.study.spec) word their schema errors with describe() too.
"""

from __future__ import annotations

import reprlib
from collections.abc import Mapping
from typing import Any

from pydantic import ValidationError

__all__ = ["MAX_DEPTH", "MAX_ERRORS", "depth_problem", "describe", "error_lines"]

MAX_DEPTH = 12  # nesting of a scenario document (the schema needs 6)
MAX_ERRORS = 3  # errors listed in one message; the rest are counted

_UNION_TAGS = ("eq37", "sinusoid", "quintic", "hold")
_SHOW = reprlib.Repr()
_SHOW.maxlevel, _SHOW.maxstring, _SHOW.maxother = 2, 40, 40
_SHOW.maxlist, _SHOW.maxtuple, _SHOW.maxdict = 4, 4, 3


def _format_location(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in _UNION_TAGS or not str(part).isidentifier():
            continue  # a union member's tag (e.g. "constrained-float"), not a field
        else:
            out += f".{part}" if out else str(part)
    return out or "(top level)"


def _allowed(error: Mapping[str, Any]) -> str:
    """What the field allows, from the pydantic error type and context."""
    kind, ctx = error["type"], error.get("ctx") or {}
    bounds = {
        "greater_than": (">", "gt"), "greater_than_equal": (">=", "ge"),
        "less_than": ("<", "lt"), "less_than_equal": ("<=", "le"),
    }  # fmt: skip
    if kind in bounds:
        sign, key = bounds[kind]
        return f"must be {sign} {ctx.get(key)}"
    simple = {
        "finite_number": "must be a finite number",
        "float_type": "must be a number", "float_parsing": "must be a number",
        "int_type": "must be a whole number", "int_parsing": "must be a whole number",
        "int_from_float": "must be a whole number", "bool_type": "must be true or false",
        "bool_parsing": "must be true or false", "string_type": "must be text",
        "list_type": "must be a list", "tuple_type": "must be a list",
        "model_type": "must be a section (a mapping of keys to values)",
        "model_attributes_type": "must be a section (a mapping of keys to values)",
        "dict_type": "must be a section (a mapping of keys to values)",
        "extra_forbidden": "unknown key (not part of the scenario schema)",
        "missing": "required field is missing",
    }  # fmt: skip
    if kind in simple:
        return simple[kind]
    if kind == "literal_error":
        return f"must be {ctx.get('expected', 'one of the listed values')}"
    if kind == "union_tag_invalid":
        return f"kind must be {ctx.get('expected_tags', 'a known kind')}"
    if kind == "union_tag_not_found":
        return f"needs a {ctx.get('discriminator', 'kind')} key"
    if kind in ("too_short", "too_long", "string_too_short", "string_too_long"):
        low, high = ctx.get("min_length"), ctx.get("max_length")
        items = "characters" if kind.startswith("string") else "items"
        return (
            f"must have at least {low} {items}"
            if low is not None
            else (f"must have at most {high} {items}")
        )
    if kind == "string_pattern_mismatch":
        return "must be made of letters, digits, '_' and '-'"
    msg = str(error.get("msg", "")).removeprefix("Value error, ").removeprefix("Assertion failed, ")
    return msg.replace("Input should be", "must be")[:400]


def _shown(value: Any, limit: int = 160) -> str:
    """value as a message shows it: reprlib's abbreviation, and at most limit characters
    (reprlib bounds each level, not the whole: a list of mappings of long keys ran to 240)."""
    try:
        text = _SHOW.repr(value)
    except Exception:  # a repr that fails or recurses: never worse than the type
        return f"a {type(value).__name__}"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def describe(error: Mapping[str, Any]) -> str:
    """One pydantic error (an item of ValidationError.errors()) as "where: what is allowed,
    got value"."""
    where = _format_location(tuple(error["loc"]))
    kind = error["type"]
    allowed = _allowed(error)
    value = error.get("input")
    if kind in ("extra_forbidden", "missing"):
        return f"{where}: {allowed}"
    section = isinstance(value, dict) or (
        isinstance(value, list) and any(isinstance(v, dict) for v in value)
    )
    if kind in ("value_error", "assertion_error") and section:
        # A check across fields (a model-level validator): its message names them.
        return allowed if where == "(top level)" else f"{where}: {allowed}"
    return f"{where}: {allowed}, got {_shown(value)}"


def error_lines(exc: ValidationError) -> list[str]:
    """Every error of exc described, in pydantic's order, each distinct line once."""
    lines: list[str] = []
    for error in exc.errors(include_url=False):
        line = describe(error)
        if line not in lines:
            lines.append(line)
    return lines


def depth_problem(data: Any) -> str | None:
    """Where data nests deeper than MAX_DEPTH (checked without recursion), or None."""
    stack: list[tuple[Any, int, str]] = [(data, 0, "")]
    while stack:
        node, depth, where = stack.pop()
        if depth > MAX_DEPTH:
            return (
                f"{where or '(top level)'}: nested more than {MAX_DEPTH} levels deep; "
                "a scenario needs at most 6"
            )
        if isinstance(node, dict):
            stack.extend(
                (v, depth + 1, f"{where}.{k}" if where else str(k)) for k, v in node.items()
            )
        elif isinstance(node, list | tuple):
            stack.extend((v, depth + 1, f"{where}[{i}]") for i, v in enumerate(node))
    return None
