"""Shared pieces of the fuzz tests: the hypothesis profile, JSON-like values (NaN, inf, huge
numbers, wrong types, unicode), dicts mutated from valid ones, text mutated from valid files, and
the checks every parser's answer must pass (a parsed object with only finite numbers, or a clear
one-line error).

The profile ``fuzz`` (the default) is deterministic (``derandomize``: the same examples on
every run, in CI too) and small (``max_examples`` 60, no deadline: a slow CI machine is no
failure). ``SLOSHLESS_FUZZ_PROFILE=fuzz-long`` explores instead: random examples, 2,000 a test
(``SLOSHLESS_FUZZ_EXAMPLES``).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
from collections.abc import Mapping
from typing import Any

import numpy as np
from hypothesis import HealthCheck, event, settings
from hypothesis import strategies as st
from pydantic import BaseModel, ValidationError

settings.register_profile(
    "fuzz", max_examples=60, deadline=None, derandomize=True, database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    print_blob=True)
settings.register_profile(
    "fuzz-long", max_examples=int(os.environ.get("SLOSHLESS_FUZZ_EXAMPLES", "2000")),
    deadline=None, derandomize=False, database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    print_blob=True)
#: The settings every fuzz test runs under (``@FUZZ``).
FUZZ = settings.get_profile(os.environ.get("SLOSHLESS_FUZZ_PROFILE", "fuzz"))

Path_ = tuple[Any, ...]

#: Values that break parsers: non-finite and huge numbers, numbers as text, wrong types,
#: unicode that is hard to print, empty containers.
SPECIAL: list[Any] = [
    math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0, 0, -1, 1e-300, 10**30,
    10**400, -(10**400), True, False, None, "", "0.1", "nan", "1e999", "é☃‮\x00", "\n",
    [], {}, [0.0, 0.0, 0.0], {"x": 1.0}, [math.nan] * 3,
]

#: Keys that must not break an error line when a message names them.
ODD_KEYS = ["", " ", "\n", "a\nb", "\r", "‮x", "é☃", "a.b", "0", "[0]", "x" * 200]

json_leaf = st.one_of(
    st.none(), st.booleans(), st.integers(), st.integers(min_value=-(10**400), max_value=10**400),
    st.floats(), st.text(max_size=12), st.sampled_from(SPECIAL).map(copy.deepcopy))
json_value = st.recursive(
    json_leaf, lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=10), c,
                                                                  max_size=4),
    max_leaves=12)


def paths(data: Any, prefix: Path_ = ()) -> list[Path_]:
    """Every path into nested dicts and lists (the root ``()`` first)."""
    out = [prefix]
    if isinstance(data, dict):
        for k, v in data.items():
            out += paths(v, (*prefix, k))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            out += paths(v, (*prefix, i))
    return out


def _get(data: Any, path: Path_) -> Any:
    for p in path:
        data = data[p]
    return data


def _keys(data: Any) -> set[str]:
    if isinstance(data, dict):
        return set(data) | set().union(*(_keys(v) for v in data.values()))
    if isinstance(data, list):
        return set().union(set(), *(_keys(v) for v in data))
    return set()


@st.composite
def mutated(draw: st.DrawFn, base: Any, max_mutations: int = 3) -> Any:
    """``base`` (nested dicts and lists) with 1 to ``max_mutations`` random edits: a value
    replaced (by any JSON-like value, a special one, a scaled or negated number, the value as
    text or in a list), a key or item deleted, a key added (one of the keys the base uses
    elsewhere, or any text), an item duplicated, a container emptied."""
    data = copy.deepcopy(base)
    known = sorted(_keys(base))
    for _ in range(draw(st.integers(1, max_mutations))):
        path = draw(st.sampled_from(paths(data)))
        value = _get(data, path)
        op = draw(st.sampled_from(["replace", "special", "delete", "add", "scale", "retype",
                                   "duplicate", "empty"]))
        new: Any = value
        if op == "replace":
            new = draw(json_value)
        elif op == "special":
            new = copy.deepcopy(draw(st.sampled_from(SPECIAL)))
        elif op == "scale" and isinstance(value, int | float) and not isinstance(value, bool):
            factor = draw(st.sampled_from([-1, 0, 1e-9, 1e3, 1e9, 1e300, 10**20]))
            try:
                new = value * factor
            except OverflowError:  # a huge int times a float
                new = -value
        elif op == "retype":
            new = draw(st.sampled_from([str(value), [value], {"value": value}]))
            new = copy.deepcopy(new)
        elif op == "empty" and isinstance(value, dict | list):
            new = type(value)()
        elif op == "add" and isinstance(value, dict):
            keys = st.text(max_size=8) | st.sampled_from(ODD_KEYS)
            key = draw(st.sampled_from(known) | keys if known else keys)
            value[key] = draw(json_value)
            continue
        elif op == "duplicate" and isinstance(value, list) and value:
            value.append(copy.deepcopy(draw(st.sampled_from(value))))
            continue
        elif op == "delete" and path:
            parent = _get(data, path[:-1])
            del parent[path[-1]]
            continue
        if not path:
            data = new
        else:
            _get(data, path[:-1])[path[-1]] = new
    return data


@st.composite
def mutated_text(draw: st.DrawFn, text: str, max_edits: int = 3) -> str:
    """``text`` with 1 to ``max_edits`` random slices replaced by random text (syntax errors,
    broken indentation, stray unicode), or cut short."""
    for _ in range(draw(st.integers(1, max_edits))):
        if draw(st.booleans()) and text:
            text = text[: draw(st.integers(0, len(text)))]
            continue
        i = draw(st.integers(0, len(text)))
        j = draw(st.integers(i, min(len(text), i + 20)))
        text = text[:i] + draw(st.text(max_size=12) | st.sampled_from(
            ["nan", ".inf", "-.inf", "1e999", "[", "{", ": ", "\t", "- ", "&a", "*a", "!!python",
             "\x00", "null", "'", '"'])) + text[j:]
    return text


def assert_finite(obj: Any, where: str = "") -> None:
    """Every number reachable in ``obj`` (a pydantic model, a dataclass, containers, numpy
    arrays) is finite: no NaN or inf got into a parsed value. (Counted as an ``accepted``
    example in ``--hypothesis-show-statistics``.)"""
    if where and not any(c in where for c in ".[ "):
        event("accepted")
    if isinstance(obj, BaseModel):
        for name in type(obj).model_fields:
            assert_finite(getattr(obj, name), f"{where}.{name}")
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            assert_finite(getattr(obj, f.name), f"{where}.{f.name}")
    elif isinstance(obj, Mapping):
        for k, v in obj.items():
            assert_finite(v, f"{where}.{k}")
    elif isinstance(obj, list | tuple):
        for i, v in enumerate(obj):
            assert_finite(v, f"{where}[{i}]")
    elif isinstance(obj, np.ndarray):
        assert np.all(np.isfinite(obj)), f"{where}: {obj}"
    elif isinstance(obj, float):
        assert math.isfinite(obj), f"{where} = {obj}"


def assert_one_line(exc: BaseException, *types: type[BaseException]) -> str:
    """``exc`` is one of ``types`` (default ``ValueError``) and its message one non-empty line
    (a :class:`pydantic.ValidationError` is none of the project's: its message is several
    lines, the project formats it first)."""
    types = types or (ValueError,)
    event(f"refused ({type(exc).__name__})")
    assert isinstance(exc, types), f"{type(exc).__name__}: {exc}"
    assert not isinstance(exc, ValidationError), f"an unformatted ValidationError: {exc}"
    message = str(exc)
    assert message and "\n" not in message.strip() and "Traceback" not in message, message
    return message
