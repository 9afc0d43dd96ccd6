"""ROS parameters of the EHA nodes: each declares its section of the params file.

The params file is the one source of defaults: each node declares every key of its section
with the file's value (so it runs without --params-file), and the pure config classes
(EhaParams, PidConfig, Profile, the rules of eha_sim.model.rules) validate, so a ROS parameter
and the core agree on the rules.
"""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node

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


def overridden(node: Node) -> set[str]:
    """The names the node's overrides (--params-file, -p, parameter_overrides) set. rclpy has
    no public accessor for them (Jazzy); its automatic declaration from overrides fails on an
    empty list (no ROS type), so this reads the node's own table."""
    return set(node._parameter_overrides)


def declare_section(node: Node, section: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """Declare the keys of `section` (nested, the file's defaults); return the values in force
    (flat, dotted) and the overrides that name no declared key, which are logged as errors:
    a typo must not be ignored silently."""
    defaults = flatten(section)
    for key, value in defaults.items():
        node.declare_parameter(key, value, ParameterDescriptor(dynamic_typing=True))
    unknown = sorted(overridden(node) - set(defaults) - ROS_BUILTIN)
    if unknown:
        node.get_logger().error(
            f"unknown parameter(s) {unknown} for {node.get_name()} (ignored); "
            f"known: {sorted(defaults)}")
    values = {k: node.get_parameter(k).value for k in defaults}
    # an empty list has no ROS type: rclpy gives None for `topics: []` (file or -p)
    return {k: [] if v is None and isinstance(defaults[k], list) else v
            for k, v in values.items()}, unknown


def refuse_changes(node: Node) -> None:
    """Refuse every parameter change while `node` runs: it reads its parameters at start."""
    def refuse(params) -> SetParametersResult:
        return SetParametersResult(successful=False, reason=(
            f"{[p.name for p in params]}: the parameters of {node.get_name()} are fixed while "
            "it runs; restart the node"))

    node.add_on_set_parameters_callback(refuse)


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
