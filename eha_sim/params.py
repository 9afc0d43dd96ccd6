"""The EHA's physical parameters: one typed structure in SI units, loaded from a ROS params file.

`config/eha.yaml` is the one source of values (section `eha_plant: ros__parameters:`); this
module only says what each key means, its unit and what is allowed. `pack()` turns a parameter
set into the flat float array the compiled model reads, indexed by `P`.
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

FRICTION_MODELS = ("viscous", "stribeck_sign", "stribeck_tanh")
PLANT_MODELS = ("nonlinear", "linear")  # the paper's model, or the conventional linear one
# Keys of the eha_plant section that configure the node, not the model.
PLANT_NODE_KEYS = ("rate", "clock_mode", "real_time_factor", "wait_for_load", "stop_time", "model",
                   "initial_position", "republish_period", "start_subscribers",
                   "clock_divider", "command_timeout", "max_external_force", "discovery_time",
                   "recorder_timeout")


class ParameterError(ValueError):
    """A parameter value (or key) that the model cannot take."""


def _f(unit: str, rule: str, doc: str) -> Any:
    return field(metadata={"unit": unit, "rule": rule, "doc": doc})


@dataclass(frozen=True)
class EhaParams:
    """Parameters of the FPVM-EHA model (paper eqs. 1-10), SI units.

    Rules: `positive` (> 0), `nonnegative` (>= 0), `range:lo:hi` (closed), `bool`,
    `choice` (see FRICTION_MODELS), `table` (check-valve look-up, see `validate`).
    """

    # Motor, eq. (1) and the current protection of Fig. 2
    supply_voltage: float = _f("V", "positive", "voltage limit U_max of the drive")
    winding_resistance: float = _f("ohm", "positive", "R")
    winding_inductance: float = _f("H", "positive", "L")
    back_emf_constant: float = _f("V s/rad", "positive", "K_c")
    torque_constant: float = _f("N m/A", "positive", "K_i")
    rotor_inertia: float = _f("kg m^2", "positive", "J, motor plus pump")
    motor_viscous_friction: float = _f("N m s/rad", "nonnegative", "k_fric, motor plus pump")
    current_limit: float = _f("A", "positive", "I_max of the current protection")
    # Pump, eqs. (2)-(3)
    pump_displacement: float = _f("m^3/rad", "positive", "D")
    pump_internal_leakage: float = _f("m^3/(s Pa)", "nonnegative", "K_ip")
    pump_external_leakage: float = _f("m^3/(s Pa)", "nonnegative", "K_ep")
    # Refeeding circuit and accumulator, eqs. (4)-(5)
    refeeding: bool = _f("-", "bool", "with the refeeding circuit (check valves, accumulator)")
    accumulator_initial_pressure: float = _f("Pa", "positive", "P_aci")
    accumulator_initial_gas_volume: float = _f("m^3", "positive", "V_gasi")
    polytropic_exponent: float = _f("-", "range:1.0:1.4", "k")
    check_valve_pressure: tuple[float, ...] = _f("Pa", "table", "P_ac - P_line breakpoints")
    check_valve_flow: tuple[float, ...] = _f("m^3/s", "table", "flow at each breakpoint")
    # Hydraulic jack, eqs. (6)-(8)
    piston_area: float = _f("m^2", "positive", "A")
    stroke: float = _f("m", "positive", "usable stroke, x in [-stroke/2, +stroke/2]")
    chamber1_volume: float = _f("m^3", "positive", "V_10, chamber 1 plus line at x = 0")
    chamber2_volume: float = _f("m^3", "positive", "V_20, chamber 2 plus line at x = 0")
    bulk_modulus: float = _f("Pa", "positive", "B, effective bulk modulus of the oil")
    jack_internal_leakage: float = _f("m^3/(s Pa)", "nonnegative", "K_ij")
    moving_mass: float = _f("kg", "positive", "M, piston plus load")
    # Friction, eqs. (9)-(10)
    friction_model: str = _f("-", "choice", "viscous | stribeck_sign (eq. 9) | stribeck_tanh (eq. 10)")
    coulomb_friction: float = _f("N", "nonnegative", "F_c")
    static_friction: float = _f("N", "nonnegative", "F_s, at least F_c")
    viscous_friction: float = _f("N s/m", "nonnegative", "K_vis")
    stribeck_velocity: float = _f("m/s", "positive", "alpha of eqs. (9)-(10)")
    tanh_velocity: float = _f("m/s", "positive", "beta of eq. (10)")
    stick_velocity: float = _f("m/s", "positive", "stick band of eq. (9) (Karnopp)")
    # Physical limits the paper leaves out
    vapour_pressure: float = _f("Pa", "nonnegative", "the oil cannot fall below it")
    cavitation_pressure: float = _f("Pa", "positive", "below it gas comes out of the oil")
    end_stop_stiffness: float = _f("N/m", "positive", "contact stiffness at the stroke ends")
    end_stop_damping: float = _f("N s/m", "nonnegative", "contact damping at the stroke ends")
    relief_pressure: float = _f("Pa", "positive", "the relief valves open above it")
    relief_flow_gain: float = _f("m^3/(s Pa)", "nonnegative", "relief flow per Pa above it")

    def __post_init__(self) -> None:
        validate(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> EhaParams:
        """Build from a flat key -> value mapping; unknown or missing keys are errors."""
        check_keys(values, [f.name for f in fields(cls)], "parameter")
        return cls(**{k: _coerce(k, v) for k, v in values.items()})

    def with_(self, **changes: Any) -> EhaParams:
        """A copy with some values changed (validated)."""
        return replace(self, **{k: _coerce(k, v) for k, v in changes.items()})


def check_keys(values: dict[str, Any], known, what: str, error: type[Exception] = ParameterError,
               required: bool = True) -> None:
    """Raise `error` for keys of `values` not in `known` (and, if required, for missing ones)."""
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise error(f"unknown {what} key(s) {unknown}; allowed keys: {sorted(known)}")
    missing = sorted(set(known) - set(values))
    if required and missing:
        raise error(f"missing {what} key(s) {missing}")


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
        if rule in ("positive", "nonnegative", "range:1.0:1.4") and not math.isfinite(v):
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


class P(IntEnum):
    """Index of each value in the packed parameter array read by the compiled model."""

    U_MAX = 0
    R = 1
    L = 2
    KC = 3
    KI = 4
    J = 5
    KFRIC = 6
    I_MAX = 7
    D = 8
    KIP = 9
    KEP = 10
    REFEED = 11
    PACI = 12
    VGASI = 13
    KPOLY = 14
    A = 15
    X_MAX = 16
    V10 = 17
    V20 = 18
    B = 19
    KIJ = 20
    M = 21
    FRIC_MODEL = 22
    FC = 23
    FS = 24
    KVIS = 25
    ALPHA = 26
    BETA = 27
    V_STICK = 28
    P_VAP = 29
    P_CAV = 30
    K_STOP = 31
    C_STOP = 32
    P_RELIEF = 33
    K_RELIEF = 34


def pack(p: EhaParams) -> tuple[np.ndarray, np.ndarray]:
    """(parameter array indexed by P, check-valve table as a 2 x n array)."""
    a = np.zeros(len(P))
    a[P.U_MAX] = p.supply_voltage
    a[P.R] = p.winding_resistance
    a[P.L] = p.winding_inductance
    a[P.KC] = p.back_emf_constant
    a[P.KI] = p.torque_constant
    a[P.J] = p.rotor_inertia
    a[P.KFRIC] = p.motor_viscous_friction
    a[P.I_MAX] = p.current_limit
    a[P.D] = p.pump_displacement
    a[P.KIP] = p.pump_internal_leakage
    a[P.KEP] = p.pump_external_leakage
    a[P.REFEED] = 1.0 if p.refeeding else 0.0
    a[P.PACI] = p.accumulator_initial_pressure
    a[P.VGASI] = p.accumulator_initial_gas_volume
    a[P.KPOLY] = p.polytropic_exponent
    a[P.A] = p.piston_area
    a[P.X_MAX] = p.stroke / 2
    a[P.V10] = p.chamber1_volume
    a[P.V20] = p.chamber2_volume
    a[P.B] = p.bulk_modulus
    a[P.KIJ] = p.jack_internal_leakage
    a[P.M] = p.moving_mass
    a[P.FRIC_MODEL] = FRICTION_MODELS.index(p.friction_model)
    a[P.FC] = p.coulomb_friction
    a[P.FS] = p.static_friction
    a[P.KVIS] = p.viscous_friction
    a[P.ALPHA] = p.stribeck_velocity
    a[P.BETA] = p.tanh_velocity
    a[P.V_STICK] = p.stick_velocity
    a[P.P_VAP] = p.vapour_pressure
    a[P.P_CAV] = p.cavitation_pressure
    a[P.K_STOP] = p.end_stop_stiffness
    a[P.C_STOP] = p.end_stop_damping
    a[P.P_RELIEF] = p.relief_pressure
    a[P.K_RELIEF] = p.relief_flow_gain
    table = np.array([p.check_valve_pressure, p.check_valve_flow], dtype=float)
    return a, table


def config_dir() -> Path:
    """The project's config/ folder: the source tree's, else share/eha/config of the install
    (found through the ament index in a ROS workspace, else under this Python's prefix)."""
    here = Path(__file__).resolve().parents[1] / "config"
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


def read_ros_params(path: Path | str, node: str) -> dict[str, Any]:
    """The `ros__parameters` mapping of one node in a ROS 2 params file."""
    path = Path(path)
    with path.open() as fh:
        doc = yaml.load(fh, Loader=_RosYamlLoader) or {}
    try:
        section = doc[node]["ros__parameters"]
    except (KeyError, TypeError):
        raise ParameterError(f"{path}: no '{node}: ros__parameters:' section") from None
    if not isinstance(section, dict):
        raise ParameterError(f"{path}: '{node}: ros__parameters:' is not a mapping")
    return dict(section)


def load_params(path: Path | str | None = None, **overrides: Any) -> EhaParams:
    """EhaParams from the `eha_plant` section of a params file (default: config/eha.yaml)."""
    values = read_ros_params(path or config_dir() / "eha.yaml", "eha_plant")
    for key in PLANT_NODE_KEYS:
        values.pop(key, None)
    values.update(overrides)
    return EhaParams.from_dict(values)
