"""ROS parameters of the EHA nodes: declared from the node's section of config/eha.yaml.

The params file is the one source of defaults: each node declares every key of its section
with the file's value (so it runs without --params-file), and the pure config classes
(EhaParams, PidConfig, Profile) validate, so a ROS parameter and the core agree on the rules.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node

from eha_sim.params import config_dir, read_ros_params
from eha_sim.profiles import Profile

ROS_BUILTIN = {"use_sim_time", "start_type_description_service"}
Rule = tuple[Callable[[Any], bool], str]  # (test, what is allowed)


def number(test: Callable[[float], bool]) -> Callable[[Any], bool]:
    """A finite number (not a bool) that passes `test`."""
    return lambda x: isinstance(x, (int, float)) and not isinstance(x, bool) and \
        math.isfinite(x) and test(x)


def integer(low: int) -> Callable[[Any], bool]:
    return lambda x: type(x) is int and x >= low


def is_bool(x: Any) -> bool:
    return isinstance(x, bool)


def strings(test: Callable[[str], bool] = lambda _: True) -> Callable[[Any], bool]:
    """A list of strings that each pass `test`."""
    return lambda x: isinstance(x, list) and all(isinstance(t, str) and test(t) for t in x)


def check_rules(values: dict[str, Any], rules: dict[str, Rule]) -> dict[str, Any]:
    """`values` if each key of `rules` passes; else ValueError naming key, value and rule."""
    for key, (ok, allowed) in rules.items():
        if not ok(values[key]):
            raise ValueError(f"{key}={values[key]!r}: must be {allowed}")
    return values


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


def declare_section(node: Node, section: str) -> dict[str, Any]:
    """Declare the keys of `section` with the file's defaults; return the values in force.

    Overrides (--params-file, -p) that name no declared key are reported as errors: a typo
    must not be ignored silently.
    """
    defaults = flatten(read_ros_params(config_dir() / "eha.yaml", section))
    for key, value in defaults.items():
        node.declare_parameter(key, value, ParameterDescriptor(dynamic_typing=True))
    unknown = sorted(set(node._parameter_overrides) - set(defaults) - ROS_BUILTIN)
    if unknown:
        node.get_logger().error(
            f"unknown parameter(s) {unknown} for {node.get_name()} (ignored); "
            f"known: {sorted(defaults)}")
    node.unknown_parameters = unknown
    values = {k: node.get_parameter(k).value for k in defaults}
    # an empty list has no ROS type: rclpy gives None for `topics: []` (file or -p)
    return {k: [] if v is None and isinstance(defaults[k], list) else v for k, v in values.items()}


def refuse_changes(node: Node) -> None:
    """Refuse every parameter change while `node` runs: it reads its parameters at start."""
    def refuse(params) -> SetParametersResult:
        return SetParametersResult(successful=False, reason=(
            f"{[p.name for p in params]}: the parameters of {node.get_name()} are fixed while "
            "it runs; restart the node"))

    node.add_on_set_parameters_callback(refuse)


def profile_from(values: dict[str, Any], prefix: str) -> Profile:
    """The Profile under `prefix.` in a flat parameter mapping."""
    cut = len(prefix) + 1
    return Profile.from_dict({k[cut:]: v for k, v in values.items() if k.startswith(prefix + ".")})


def split(values: dict[str, Any], keys) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the entries named in keys, the others)."""
    keys = set(keys)
    return ({k: v for k, v in values.items() if k in keys},
            {k: v for k, v in values.items() if k not in keys})


def warn_once(node: Node, key: str, text: str) -> None:
    """Log `text` as a warning the first time `key` comes up on this node (bad input is
    counted on /diagnostics; the log says it once, not once per message)."""
    warned = node.__dict__.setdefault("_eha_warned", set())
    if key not in warned:
        warned.add(key)
        node.get_logger().warning(text + " (logged once; counted on /diagnostics)")
