"""ROS parameters of the EHA nodes: each declares its section of the params file.

The params file is the one source of defaults: each node declares every key of its section
with the file's value (so it runs without --params-file), and the pure config classes
(EhaParams, PidConfig, Profile, the rules of eha_sim.model.rules) validate, so a ROS parameter
and the core agree on the rules.
"""

from __future__ import annotations

import re
import sys
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

from eha_sim.errors import ParameterError

ROS_BUILTIN = {"use_sim_time", "start_type_description_service"}


def flatten(values: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested YAML mappings -> ROS dotted names (`profile: {kind: step}` -> `profile.kind`)."""
    out: dict[str, Any] = {}
    for k, v in values.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, name + "."))
        else:
            out[name] = v
    return out


def overrides_of(node: Node) -> dict[str, Parameter]:
    """The node's overrides (--params-file, -p, parameter_overrides) by name, its own table:
    rclpy has no public accessor for them (Jazzy), and its automatic declaration from
    overrides fails on an empty list (no ROS type)."""
    return node._parameter_overrides


def declare_section(node: Node, section: dict[str, Any], notes: dict[str, str] | None = None,
                    rules: dict[str, str] | None = None,
                    read_only: bool = False, writable=()) -> tuple[dict[str, Any], list[str]]:
    """Declare the keys of `section` (nested, the file's defaults) with their types and a
    descriptor (`ros2 param describe`: the description from `notes`, the rule from `rules`, a
    range where the rule is one, read_only for a node that reads its parameters at start,
    but for the `writable` keys);
    return the values in force (flat, dotted) and the overrides that name no declared key,
    which are logged as errors: a typo must not be ignored silently. An integer given for a
    float, or a YAML 1.1 boolean (`off`) for a string, is taken as what was meant (coerce)."""
    defaults = flatten(section)
    notes, rules = notes or {}, rules or {}
    overrides = overrides_of(node)
    for key, value in defaults.items():
        if key in overrides:
            overrides[key] = Parameter(key, value=coerce(overrides[key].value, value))
        try:
            node.declare_parameter(key, _ros_type(value), descriptor(
                notes.get(key) or key, rules.get(key, ""), value,
                read_only and key not in writable))
        except ParameterException as exc:  # a value outside the range, or of another type
            given = overrides[key].value if key in overrides else value
            rule = rules.get(key) or f"of the type of {value!r}"
            raise ParameterError(f"{key}={given!r}: must be {rule}") from exc
    node.add_pre_set_parameters_callback(lambda params: [
        Parameter(p.name, value=coerce(p.value, defaults[p.name])) if p.name in defaults else p
        for p in params])
    unknown = sorted(set(overrides) - set(defaults) - ROS_BUILTIN)
    if unknown:
        node.get_logger().error(
            f"unknown parameter(s) {unknown} for {node.get_name()} (ignored); "
            f"known: {sorted(defaults)}")
    return {k: _value(node, k) for k in defaults}, unknown


def _value(node: Node, key: str) -> Any:
    """A parameter's value; an empty list for a list declared by its type alone (an empty list
    has no ROS value: `topics: []` in the file or from -p leaves it unset)."""
    try:
        value = node.get_parameter(key).value
    except ParameterUninitializedException:
        return []
    return [] if value is None else value


def _ros_type(value: Any) -> Any:
    """The default to declare: the value, or for an empty list its type (a list of strings)."""
    return Parameter.Type.STRING_ARRAY if value == [] else value


def coerce(value: Any, default: Any) -> Any:
    """`value` in the type of `default` where the command line or YAML changed it: an integer
    for a float (`-p rate:=500`), a YAML 1.1 boolean for a string (`off`, `on`)."""
    if isinstance(default, float) and type(value) is int:
        return float(value)
    if isinstance(default, str) and isinstance(value, bool):
        return "on" if value else "off"
    return value


def descriptor(description: str, rule: str, default: Any, read_only: bool) -> ParameterDescriptor:
    """A ParameterDescriptor; a rule `>= x`, `> x` (a float from x up; `... and <= y`: to y) or
    `an integer >= n`, or `within [a, b]`, becomes its range (ROS ranges are closed: `> 0` is
    checked by the rule)."""
    d = ParameterDescriptor(description=description, additional_constraints=rule,
                            read_only=read_only)
    low = re.match(r"(?:an integer )?>=? (-?[\d.e+-]+)(?: and <=? (-?[\d.e+-]+))?", rule)
    within = re.match(r"within \[(-?[\d.e+-]+), (-?[\d.e+-]+)\]", rule)
    if isinstance(default, bool):
        pass
    elif isinstance(default, float) and (within or low):
        lo, hi = (float(within[1]), float(within[2])) if within else (
            float(low[1]), float(low[2]) if low[2] else sys.float_info.max)
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi)]
    elif isinstance(default, int) and low:
        hi = int(float(low[2])) if low[2] else 2**62
        d.integer_range = [IntegerRange(from_value=int(float(low[1])), to_value=hi, step=1)]
    return d


def refuse_changes(node: Node, writable=None) -> None:
    """Refuse every parameter change while `node` runs: it reads its parameters at start; but
    a change of `writable` keys only ({key: take(value) -> '' if taken, else why not}) is
    theirs to take."""
    writable = writable or {}

    def refuse(params) -> SetParametersResult:
        if params and all(p.name in writable for p in params):
            why = "; ".join(filter(None, (writable[p.name](p.value) for p in params)))
            return SetParametersResult(successful=not why, reason=why)
        return SetParametersResult(successful=False, reason=(
            f"{[p.name for p in params]}: the parameters of {node.get_name()} are fixed while "
            "it runs; restart the node"))

    node.add_on_set_parameters_callback(refuse)


def params_files(args) -> list[str]:
    """The `--params-file` paths among ROS command-line arguments, in their order (after
    `--ros-args`, until `--`)."""
    out, ros = [], False
    args = list(args or [])
    for i, a in enumerate(args):
        if a == "--ros-args":
            ros = True
        elif a == "--":
            ros = False
        elif ros and a == "--params-file" and i + 1 < len(args):
            out.append(args[i + 1])
    return out


def split(values: dict[str, Any], keys) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the entries named in keys, the others)."""
    keys = set(keys)
    return ({k: v for k, v in values.items() if k in keys},
            {k: v for k, v in values.items() if k not in keys})


class WarnOnce:
    """Logs a warning the first time its key comes up (bad input is counted on /diagnostics;
    the log says it once, not once per message)."""

    def __init__(self, logger) -> None:
        self._logger, self._seen = logger, set()

    def __call__(self, key: str, text: str) -> None:
        if key not in self._seen:
            self._seen.add(key)
            self._logger.warning(text + " (logged once; counted on /diagnostics)")
