"""The EHA's physical parameters: one typed structure in SI units, loaded from a ROS params file.

`config/eha.yaml` is the one source of values (section `eha_plant: ros__parameters:`); this
module only says what each key means, its unit and what is allowed. `pack()` turns a parameter
set into the flat float array the compiled model reads, indexed by `ParamIndex`
(derived from the fields, in their order).
"""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass, field, fields, replace
from enum import IntEnum
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from eha_sim.errors import ParameterError
from eha_sim.model.rules import (
    ACTUATOR_NAME,
    JOINT_PREFIX,
    Rule,
    check_keys,
    integer,
    is_bool,
    number,
    strings,
)
from eha_sim.model.sensors import SENSOR_KEYS, SensorSpec, sensor_specs

FRICTION_MODELS = ("viscous", "stribeck_sign", "stribeck_tanh")
PLANT_MODELS = ("nonlinear", "linear")  # the paper's model, or the conventional linear one
CLOCK_MODES = ("lockstep", "realtime")
# The keys of the eha_plant section that configure the node, not the model, with their rules.
PLANT_NODE_RULES: dict[str, Rule] = {
    "rate": (number(lambda x: x > 0), "> 0 Hz"),
    "clock_mode": (lambda x: x in CLOCK_MODES, f"one of {CLOCK_MODES}"),
    "real_time_factor": (number(lambda x: x >= 0), ">= 0"),
    "wait_for_load": (is_bool, "true or false"),
    "stop_time": (number(lambda x: x >= 0), ">= 0 s"),
    "model": (lambda x: x in PLANT_MODELS, f"one of {PLANT_MODELS}"),
    "initial_position": (number(math.isfinite), "within the stroke, -stroke/2 to stroke/2 (m)"),
    "republish_period": (number(lambda x: x > 0), "> 0 s"),
    "start_subscribers": (integer(0), "an integer >= 0"),
    "start_recorders": (integer(0), "an integer >= 0"),
    "clock_divider": (integer(1), "an integer >= 1"),
    "command_timeout": (number(lambda x: x >= 0), ">= 0 s (0 = off)"),
    "max_external_force": (number(lambda x: x > 0), "> 0 N"),
    "discovery_time": (number(lambda x: x >= 0), ">= 0 s"),
    "recorder_timeout": (number(lambda x: x > 0), "> 0 s"),
    "joint_prefix": JOINT_PREFIX,
    "actuators": (lambda x: strings(lambda t: re.fullmatch(ACTUATOR_NAME, t) is not None)(x)
                  and len(set(x)) == len(x), "distinct names (letters, digits, _), or empty"),
    "faults": (strings(), "a list of '[ACTUATOR/]NAME size=X [start=T] [ramp=R] [end=E]' (model/faults.py)"),
}
PLANT_NODE_KEYS = tuple(PLANT_NODE_RULES)
# The keys of eha_plant that are not model parameters: the node's and the sensors'.
NOT_MODEL_KEYS = (*PLANT_NODE_KEYS, *SENSOR_KEYS)



def _f(unit: str, rule: str, doc: str, index: str | None = None) -> Any:
    """A parameter: unit, rule, meaning, and its name in ParamIndex (None: not packed)."""
    return field(metadata={"unit": unit, "rule": rule, "doc": doc, "index": index})


@dataclass(frozen=True)
class EhaParams:
    """Parameters of the FPVM-EHA model (paper eqs. 1-10), SI units.

    Rules: `positive` (> 0), `nonnegative` (>= 0), `range:lo:hi` (closed), `bool`,
    `choice` (see FRICTION_MODELS), `table` (check-valve look-up, see `validate`).
    """

    # Motor, eq. (1) and the current protection of Fig. 2
    supply_voltage: float = _f("V", "positive", "voltage limit U_max of the drive", "U_MAX")
    winding_resistance: float = _f("ohm", "positive", "R", "R")
    winding_inductance: float = _f("H", "positive", "L", "L")
    back_emf_constant: float = _f("V s/rad", "positive", "K_c", "KC")
    torque_constant: float = _f("N m/A", "positive", "K_i", "KI")
    rotor_inertia: float = _f("kg m^2", "positive", "J, motor plus pump", "J")
    motor_viscous_friction: float = _f("N m s/rad", "nonnegative", "k_fric, motor plus pump", "KFRIC")
    current_limit: float = _f("A", "positive", "I_max of the current protection", "I_MAX")
    # Pump, eqs. (2)-(3)
    pump_displacement: float = _f("m^3/rad", "positive", "D", "D")
    pump_internal_leakage: float = _f("m^3/(s Pa)", "nonnegative", "K_ip", "KIP")
    pump_external_leakage: float = _f("m^3/(s Pa)", "nonnegative", "K_ep", "KEP")
    # Refeeding circuit and accumulator, eqs. (4)-(5)
    refeeding: bool = _f("-", "bool", "with the refeeding circuit (check valves, accumulator)", "REFEED")
    accumulator_initial_pressure: float = _f("Pa", "positive", "P_aci", "PACI")
    accumulator_initial_gas_volume: float = _f("m^3", "positive", "V_gasi", "VGASI")
    polytropic_exponent: float = _f("-", "range:1.0:1.4", "k", "KPOLY")
    check_valve_pressure: tuple[float, ...] = _f("Pa", "table", "P_ac - P_line breakpoints")
    check_valve_flow: tuple[float, ...] = _f("m^3/s", "table", "flow at each breakpoint")
    # Hydraulic jack, eqs. (6)-(8)
    piston_area: float = _f("m^2", "positive", "A", "A")
    stroke: float = _f("m", "positive", "usable stroke, x in [-stroke/2, +stroke/2]", "X_MAX")
    chamber1_volume: float = _f("m^3", "positive", "V_10, chamber 1 plus line at x = 0", "V10")
    chamber2_volume: float = _f("m^3", "positive", "V_20, chamber 2 plus line at x = 0", "V20")
    bulk_modulus: float = _f("Pa", "positive", "B, effective bulk modulus of the oil", "B")
    jack_internal_leakage: float = _f("m^3/(s Pa)", "nonnegative", "K_ij", "KIJ")
    moving_mass: float = _f("kg", "positive", "M, piston plus load", "M")
    # Friction, eqs. (9)-(10)
    friction_model: str = _f("-", "choice", "viscous | stribeck_sign (eq. 9) | stribeck_tanh (eq. 10)",
                             "FRIC_MODEL")
    coulomb_friction: float = _f("N", "nonnegative", "F_c", "FC")
    static_friction: float = _f("N", "nonnegative", "F_s, at least F_c", "FS")
    viscous_friction: float = _f("N s/m", "nonnegative", "K_vis", "KVIS")
    stribeck_velocity: float = _f("m/s", "positive", "alpha of eqs. (9)-(10)", "ALPHA")
    tanh_velocity: float = _f("m/s", "positive", "beta of eq. (10)", "BETA")
    stick_velocity: float = _f("m/s", "positive", "stick band of eq. (9) (Karnopp)", "V_STICK")
    # Physical limits the paper leaves out
    vapour_pressure: float = _f("Pa", "nonnegative", "the oil cannot fall below it", "P_VAP")
    cavitation_pressure: float = _f("Pa", "positive", "below it gas comes out of the oil", "P_CAV")
    end_stop_stiffness: float = _f("N/m", "positive", "contact stiffness at the stroke ends", "K_STOP")
    end_stop_damping: float = _f("N s/m", "nonnegative", "contact damping at the stroke ends", "C_STOP")
    relief_pressure: float = _f("Pa", "positive", "the relief valves open above it", "P_RELIEF")
    relief_flow_gain: float = _f("m^3/(s Pa)", "nonnegative", "relief flow per Pa above it", "K_RELIEF")

    def __post_init__(self) -> None:
        validate(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> EhaParams:
        """Build from a flat key -> value mapping; unknown or missing keys are errors."""
        check_keys(values, [f.name for f in fields(cls)], "parameter", ParameterError)
        return cls(**{k: _coerce(k, v) for k, v in values.items()})

    def with_(self, **changes: Any) -> EhaParams:
        """A copy with some values changed (validated)."""
        return replace(self, **{k: _coerce(k, v) for k, v in changes.items()})


def _coerce(key: str, value: Any) -> Any:
    if key in ("check_valve_pressure", "check_valve_flow"):
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f"{key}={value!r}: expected a list of numbers")
        return tuple(float(v) for v in value)
    if key == "refeeding":
        if not isinstance(value, bool):
            raise ParameterError(f"refeeding={value!r}: expected true or false")
        return value
    if key == "friction_model":
        return str(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{key}={value!r}: expected a number")
    return float(value)


def validate(p: EhaParams) -> None:
    """Raise ParameterError naming the key, the value and what is allowed."""
    for f in fields(p):
        v = getattr(p, f.name)
        rule = f.metadata["rule"]
        if isinstance(v, float) and not math.isfinite(v):
            raise ParameterError(f"{f.name}={v!r}: must be a finite number ({f.metadata['unit']})")
        if rule == "positive" and not v > 0:
            raise ParameterError(f"{f.name}={v!r}: must be > 0 ({f.metadata['unit']})")
        if rule == "nonnegative" and not v >= 0:
            raise ParameterError(f"{f.name}={v!r}: must be >= 0 ({f.metadata['unit']})")
        if rule.startswith("range:"):
            lo, hi = (float(s) for s in rule.split(":")[1:])
            if not lo <= v <= hi:
                raise ParameterError(f"{f.name}={v!r}: must be within [{lo}, {hi}]")
    if p.friction_model not in FRICTION_MODELS:
        raise ParameterError(f"friction_model={p.friction_model!r}: must be one of {FRICTION_MODELS}")
    if p.static_friction < p.coulomb_friction:
        raise ParameterError(
            f"static_friction={p.static_friction!r}: must be >= coulomb_friction={p.coulomb_friction!r}"
        )
    if p.cavitation_pressure <= p.vapour_pressure:
        raise ParameterError(
            f"cavitation_pressure={p.cavitation_pressure!r}: must be > vapour_pressure={p.vapour_pressure!r}"
        )
    half = p.piston_area * p.stroke / 2
    for key in ("chamber1_volume", "chamber2_volume"):
        if getattr(p, key) <= half:
            raise ParameterError(
                f"{key}={getattr(p, key)!r}: must exceed piston_area*stroke/2={half!r} m^3 "
                "so the chamber keeps a positive volume at the stroke end"
            )
    dp, q = np.asarray(p.check_valve_pressure), np.asarray(p.check_valve_flow)
    if len(dp) < 2 or len(dp) != len(q):
        raise ParameterError(
            f"check_valve_pressure/check_valve_flow: need two lists of equal length >= 2, "
            f"got {len(dp)} and {len(q)}"
        )
    if not (np.all(np.isfinite(dp)) and np.all(np.isfinite(q))):
        raise ParameterError("check_valve_pressure/check_valve_flow: values must be finite")
    if dp[0] < 0 or np.any(np.diff(dp) <= 0):
        raise ParameterError(
            f"check_valve_pressure={list(dp)}: must start at >= 0 Pa and increase strictly"
        )
    if q[0] != 0 or np.any(np.diff(q) < 0):
        raise ParameterError(
            f"check_valve_flow={list(q)}: must start at 0 (closed) and never decrease"
        )


CHECK_VALVE_SPAN = 1e8  # Pa: the packed tables reach this far back (beyond any pressure here)
# How a value goes into the packed array (float by default).
_PACKERS = {"refeeding": float, "stroke": lambda x: x / 2,
            "friction_model": FRICTION_MODELS.index}
_PACKED = tuple(f for f in fields(EhaParams) if f.metadata["index"])
# Index of each value in the packed array the compiled model reads (field order).
ParamIndex = IntEnum("ParamIndex", [(f.metadata["index"], i) for i, f in enumerate(_PACKED)])
P = ParamIndex  # the short name the compiled sub-models use


def pack(p: EhaParams) -> tuple[np.ndarray, np.ndarray]:
    """(parameter array indexed by ParamIndex, check-valve tables as a 2 x 2 x (n + 1) array:
    per valve (line 1, line 2) the rows dp and flow, led by a closed breakpoint at
    -CHECK_VALVE_SPAN (the same flows; where a valve stuck open leaks back: faults.py))."""
    a = np.array([_PACKERS.get(f.name, float)(getattr(p, f.name)) for f in _PACKED])
    valve = [[-CHECK_VALVE_SPAN, *p.check_valve_pressure], [0.0, *p.check_valve_flow]]
    table = np.array([valve] * 2, dtype=float)
    return a, table


def config_dir() -> Path:
    """The project's config/ folder: the source tree's, else share/eha/config of the install
    (found through the ament index in a ROS workspace, else under this Python's prefix)."""
    here = Path(__file__).resolve().parents[2] / "config"
    if (here / "eha.yaml").is_file():
        return here
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        return Path(get_package_share_directory("eha")) / "config"
    except (ImportError, PackageNotFoundError, ValueError):
        return Path(sys.prefix) / "share" / "eha" / "config"


class _RosYamlLoader(yaml.SafeLoader):
    """YAML as ROS 2 reads params files: `1.0e6` is a float (YAML 1.1 would make it a string)."""


_RosYamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?$|^[-+]?\.(inf|Inf|INF)$|^\.(nan|NaN|NAN)$"),
    list("-+0123456789."),
)


def read_yaml(text: str) -> Any:
    """YAML with its numbers read as rclpy reads them (1e6 is a float, not a string)."""
    return yaml.load(text, Loader=_RosYamlLoader)


def read_ros_file(path: Path | str) -> dict[str, Any]:
    """A whole ROS 2 params file (or a study, tune or datasheet file), numbers as read_yaml;
    ParameterError if it is not YAML or not a mapping."""
    try:
        doc = read_yaml(Path(path).read_text()) or {}
    except yaml.YAMLError as exc:
        raise ParameterError(f"{path}: not YAML: {exc}") from None
    if not isinstance(doc, dict):
        raise ParameterError(f"{path}: must be a mapping of keys to values")
    return doc


def write_ros_file(source: Path | str | None, dest: Path | str, node: str,
                   values: dict[str, Any], header: str) -> None:
    """A copy of the params file `source` (default: config/eha.yaml) with `values` in the
    `ros__parameters` of `node`, under a `header` comment: a file the nodes load as it is.
    The copy keeps the source's text, its comments included: each value is replaced on its
    line (a key the section lacks is added at its end); a file whose lines do not allow that
    (a value over several lines) is written anew from its parsed content."""
    source = Path(source or config_dir() / "eha.yaml")
    text = source.read_text()
    doc = read_ros_file(source)
    doc.setdefault(node, {}).setdefault("ros__parameters", {}).update(values)
    edited = _edited(text, node, values)
    try:
        kept = edited is not None and read_yaml(edited) == doc
    except yaml.YAMLError:
        kept = False
    if not kept:
        edited = yaml.safe_dump(doc, sort_keys=False)
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.write_text("".join(f"# {line}\n" for line in header.splitlines()) + edited)


def _flow(value: Any) -> str:
    """A value as one line of YAML that read_yaml reads back equal."""
    return yaml.safe_dump(value, default_flow_style=True, width=10**6).strip().removesuffix("...").strip()


def _edited(text: str, node: str, values: dict[str, Any]) -> str | None:
    """`text` with each of `values` replaced on its line of `node: ros__parameters:`, the
    comment after it kept (None: the section is not laid out one key per line)."""
    lines = text.splitlines(keepends=True)
    start = next((i for i, ln in enumerate(lines) if re.match(rf"{re.escape(node)}:\s*(#.*)?$", ln)), None)
    if start is None:
        return None
    end = next((i for i in range(start + 1, len(lines)) if re.match(r"[^\s#]", lines[i])), len(lines))
    params = next((i for i in range(start + 1, end) if lines[i].strip().startswith("ros__parameters:")), None)
    if params is None:
        return None
    todo = dict(values)
    indent = None
    last = params
    for i in range(params + 1, end):
        m = re.match(r"(\s+)([A-Za-z_][\w.]*):(\s*)(.*?)(\s+#.*)?\n?$", lines[i])
        if not m:
            continue
        indent = indent or m.group(1)
        if m.group(1) != indent:
            continue
        last = i
        key = m.group(2)
        if key in todo:
            line = f"{indent}{key}: {_flow(todo.pop(key))}"
            if m.group(5):  # the comment in its column, or one space after the value
                column = len(lines[i].rstrip("\n")) - len(m.group(5).lstrip())
                line = line.ljust(column - 1) + " " + m.group(5).lstrip()
            lines[i] = line + "\n"
    indent = indent or "    "
    extra = [f"{indent}{k}: {_flow(v)}\n" for k, v in todo.items()]
    if extra and not lines[last].endswith("\n"):
        lines[last] += "\n"
    return "".join(lines[: last + 1] + extra + lines[last + 1:])


def read_ros_params(path: Path | str, node: str) -> dict[str, Any]:
    """The `ros__parameters` mapping of one node in a ROS 2 params file."""
    path = Path(path)
    doc = read_ros_file(path)
    try:
        section = doc[node]["ros__parameters"]
    except (KeyError, TypeError):
        raise ParameterError(f"{path}: no '{node}: ros__parameters:' section") from None
    if not isinstance(section, dict):
        raise ParameterError(f"{path}: '{node}: ros__parameters:' is not a mapping")
    return dict(section)


def rule_texts() -> dict[str, str]:
    """What each model parameter allows, as its refusal says it (for the ROS descriptors)."""
    out = {}
    for f in fields(EhaParams):
        rule, unit = f.metadata["rule"], f.metadata["unit"]
        text = {"positive": "> 0", "nonnegative": ">= 0", "bool": "true or false",
                "table": "a list of numbers"}.get(rule, "")
        if rule.startswith("range:"):
            lo, hi = rule.split(":")[1:]
            text = f"within [{float(lo)}, {float(hi)}]"
        out[f.name] = f"{text} ({unit})" if text and unit != "-" else text
    out["friction_model"] = f"one of {FRICTION_MODELS}"
    return out


def section_notes(node: str) -> dict[str, str]:
    """The comment of each key in a node's section of config/eha.yaml (flat names): its line's
    own comment, else the comment lines just above it. The descriptions of the ROS parameters."""
    notes, above, inside = {}, [], False
    for line in (config_dir() / "eha.yaml").read_text().splitlines():
        if line and not line[0].isspace():
            inside = line.rstrip(":") == node
            continue
        stripped = line.strip()
        if not inside or stripped == "ros__parameters:":
            continue
        if stripped.startswith("#"):
            above.append(stripped.lstrip("# "))
            continue
        m = re.match(r"(\w+):\s*(\{.*\}|[^#]*?)\s*(?:#\s*(.*))?$", stripped)
        if m:
            key, value, comment = m.groups()
            note = comment or " ".join(above)
            subkeys = re.findall(r"(\w+):", value) if value.startswith("{") else [""]
            for sub in subkeys:
                notes[f"{key}.{sub}" if sub else key] = note
        above = []
    return notes


def default_section(node: str) -> dict[str, Any]:
    """A node's section of config/eha.yaml: the defaults its node declares."""
    return read_section(None, node)


def node_section(node: str) -> tuple[dict[str, Any], dict[str, str]]:
    """(default_section, section_notes) of a node: what it declares, and the descriptions."""
    return default_section(node), section_notes(node)


def texts(rules: dict[str, Rule]) -> dict[str, str]:
    """The allowed-value texts of rules."""
    return {k: text for k, (_, text) in rules.items()}


def read_section(path: Path | str | None, node: str, node_keys=(), **overrides: Any) -> dict[str, Any]:
    """A node's section of a params file (default: config/eha.yaml) without its node keys,
    with overrides: the values of a core config (EhaParams, PidConfig)."""
    values = read_ros_params(path or config_dir() / "eha.yaml", node)
    for key in node_keys:
        values.pop(key, None)
    values.update(overrides)
    return values


def load_params(path: Path | str | None = None, **overrides: Any) -> EhaParams:
    """EhaParams from the `eha_plant` section of a params file (default: config/eha.yaml)."""
    return EhaParams.from_dict(read_section(path, "eha_plant", NOT_MODEL_KEYS, **overrides))


def load_sensors(path: Path | str | None = None, **overrides: Any
                 ) -> tuple[dict[str, SensorSpec], int]:
    """The sensors (by channel) and their seed in the `eha_plant` section of a params file
    (default: config/eha.yaml), a sensor's overrides given as a mapping of its keys."""
    section = read_ros_params(path or config_dir() / "eha.yaml", "eha_plant")
    for key, value in overrides.items():
        section[key] = {**section.get(key, {}), **value} if isinstance(value, dict) else value
    flat = {f"{k}.{sub}" if isinstance(v, dict) else k: x
            for k, v in section.items() if k in SENSOR_KEYS
            for sub, x in (v.items() if isinstance(v, dict) else [(None, v)])}
    return sensor_specs(flat)
