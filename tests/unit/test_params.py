"""Parameters: loaded from the ROS params file, invalid values refused with a clear reason."""

import textwrap

import pytest
import yaml

from eha_sim.model.params import (
    NOT_MODEL_KEYS,
    EhaParams,
    ParameterError,
    config_dir,
    load_params,
    read_ros_file,
    read_ros_params,
    write_ros_file,
)


def test_defaults_load_from_the_ros_params_file(params):
    assert params.supply_voltage == 270.0
    assert params.accumulator_initial_pressure == 1.0e6  # written 1.0e6: a float, as ROS reads it
    assert params.friction_model == "stribeck_tanh"
    assert params.refeeding is True
    assert params.check_valve_pressure == (0.0, 2.0e4, 1.0e5, 5.0e5)


def test_params_file_has_ros_layout():
    doc = yaml.safe_load((config_dir() / "eha.yaml").read_text())
    assert set(doc) == {"eha_plant", "eha_controller", "eha_load", "eha_bag_recorder",
                         "eha_bag_player"}
    assert all(set(v) == {"ros__parameters"} for v in doc.values())


@pytest.mark.parametrize("key,value,allowed", [
    ("chamber1_volume", 0.0, "> 0"),
    ("chamber2_volume", -1e-4, "> 0"),
    ("piston_area", 0.0, "> 0"),
    ("moving_mass", -20.0, "> 0"),
    ("bulk_modulus", 0.0, "> 0"),
    ("polytropic_exponent", 1.6, "[1.0, 1.4]"),
    ("polytropic_exponent", 0.9, "[1.0, 1.4]"),
    ("pump_internal_leakage", -1e-13, ">= 0"),
    ("bulk_modulus", float("nan"), "finite"),
    ("chamber1_volume", 4e-5, "piston_area*stroke/2"),
])
def test_invalid_values_name_key_value_and_rule(params, key, value, allowed):
    with pytest.raises(ParameterError) as err:
        params.with_(**{key: value})
    msg = str(err.value)
    assert key in msg and repr(value) in msg and allowed in msg


def test_check_valve_table_must_be_monotonic(params):
    with pytest.raises(ParameterError, match="increase strictly"):
        params.with_(check_valve_pressure=[0.0, 1e5, 5e4, 5e5])
    with pytest.raises(ParameterError, match="never decrease"):
        params.with_(check_valve_flow=[0.0, 1e-4, 5e-5, 6e-4])
    with pytest.raises(ParameterError, match="equal length"):
        params.with_(check_valve_flow=[0.0, 1e-4])


def test_unknown_and_missing_keys_are_errors(params, tmp_path):
    values = read_ros_params(config_dir() / "eha.yaml", "eha_plant")
    values = {k: v for k, v in values.items() if k not in NOT_MODEL_KEYS}
    with pytest.raises(ParameterError, match=r"unknown parameter key\(s\) \['piston_aera'\]"):
        EhaParams.from_dict({**values, "piston_aera": 1e-3})
    del values["stroke"]
    with pytest.raises(ParameterError, match="missing.*stroke"):
        EhaParams.from_dict(values)


def test_wrong_types_are_errors(params):
    with pytest.raises(ParameterError, match="expected a number"):
        params.with_(moving_mass="heavy")
    with pytest.raises(ParameterError, match="expected true or false"):
        params.with_(refeeding="yes")
    with pytest.raises(ParameterError, match="friction_model"):
        params.with_(friction_model="coulomb")


def test_a_params_file_of_the_user(tmp_path):
    src = (config_dir() / "eha.yaml").read_text().replace("moving_mass: 20.0", "moving_mass: 35")
    f = tmp_path / "mine.yaml"
    f.write_text(src)
    assert load_params(f).moving_mass == 35.0
    bad = tmp_path / "bad.yaml"
    bad.write_text(textwrap.dedent("""\
        other_node:
          ros__parameters: {a: 1}
        """))
    with pytest.raises(ParameterError, match="no 'eha_plant: ros__parameters:' section"):
        load_params(bad)


def test_every_plant_model_has_its_plant_class():
    from eha_sim.model.params import PLANT_MODELS
    from eha_sim.solvers import PLANT_CLASSES

    assert tuple(PLANT_CLASSES) == PLANT_MODELS


def test_a_written_params_file_keeps_the_comments_of_its_source(tmp_path):
    """eha tune and eha fit write a copy of the user's file: every comment stays, each new
    value on its key's line, a key the section lacks added to it."""
    src = config_dir() / "eha.yaml"
    out = tmp_path / "tuned.yaml"
    write_ros_file(src, out, "eha_controller", {"kp": 47935.123, "ki": 1e-05, "gain_k1": 2},
                   "Written by a test.")
    text = out.read_text()
    comments = [ln.split("#", 1)[1] for ln in src.read_text().splitlines() if "#" in ln]
    assert all(c in text for c in comments)
    assert text.startswith("# Written by a test.\n")
    written = read_ros_file(out)
    expected = read_ros_file(src)
    expected["eha_controller"]["ros__parameters"].update(kp=47935.123, ki=1e-05, gain_k1=2)
    assert written == expected
    line = next(ln for ln in text.splitlines() if ln.strip().startswith("kp:"))
    assert line.split("#")[0].split() == ["kp:", "47935.123"] and line.endswith("# V/m")


def test_a_params_file_laid_out_otherwise_is_written_from_its_content(tmp_path):
    src = tmp_path / "mine.yaml"
    src.write_text("eha_controller:\n  ros__parameters:\n    kp:\n      40000.0\n")
    write_ros_file(src, tmp_path / "out.yaml", "eha_controller", {"kp": 1.0, "kd": 2.0}, "h")
    assert read_ros_file(tmp_path / "out.yaml") == {
        "eha_controller": {"ros__parameters": {"kp": 1.0, "kd": 2.0}}}
