"""Checks of configuration values, shared by the model, the controllers and the nodes.

A rule is (test, what is allowed); `check_rules` raises naming the key, the value and the
rule, so a params file, a `-p` override and the core refuse a value with the same words.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from typing import Any

from eha_sim.errors import ParameterError

Rule = tuple[Callable[[Any], bool], str]  # (test, what is allowed)


def number(test: Callable[[float], bool]) -> Callable[[Any], bool]:
    """A finite number (not a bool) that passes `test`."""
    return lambda x: isinstance(x, (int, float)) and not isinstance(x, bool) and \
        math.isfinite(x) and test(x)


def integer(low: int) -> Callable[[Any], bool]:
    return lambda x: type(x) is int and x >= low


def is_bool(x: Any) -> bool:
    return isinstance(x, bool)


def _name(pattern: str) -> Callable[[Any], bool]:
    return lambda x: isinstance(x, str) and re.fullmatch(pattern, x) is not None


# A joint name prefix (`left_`) and an actuator's name (a ROS namespace token, `left`).
JOINT_PREFIX: Rule = (_name(r"[A-Za-z0-9_]*"), "letters, digits and _ (e.g. left_), or empty")
ACTUATOR_NAME = r"[A-Za-z][A-Za-z0-9_]*"


def strings(test: Callable[[str], bool] = lambda _: True) -> Callable[[Any], bool]:
    """A list of strings that each pass `test`."""
    return lambda x: isinstance(x, list) and all(isinstance(t, str) and test(t) for t in x)


def check_rules(values: dict[str, Any], rules: dict[str, Rule],
                error: type[Exception] = ParameterError) -> dict[str, Any]:
    """`values` if each key of `rules` passes; else `error` naming key, value and rule."""
    for key, (ok, allowed) in rules.items():
        if not ok(values[key]):
            raise error(f"{key}={values[key]!r}: must be {allowed}")
    return values


def check_keys(values: dict[str, Any], known, what: str, error: type[Exception] = ParameterError,
               required: bool = True) -> None:
    """Raise `error` for keys of `values` not in `known` (and, if required, for missing ones)."""
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise error(f"unknown {what} key(s) {unknown}; allowed keys: {sorted(known)}")
    missing = sorted(set(known) - set(values))
    if required and missing:
        raise error(f"missing {what} key(s) {missing}")
