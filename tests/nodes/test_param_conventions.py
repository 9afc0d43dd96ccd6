"""ROS parameter conventions, through the parameter services as `ros2 param` uses them: each
parameter is described (meaning and unit, its rule, a range where the rule is one, read-only
where a restart is needed); an integer for a float keeps the float type; `off` survives YAML;
a start value that makes no physical sense is refused at start."""


import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from ros_helpers import overrides, ros_context, spin_until

from eha_controller.controller_node import ControllerNode
from eha_sim.nodes.plant_node import PlantNode


def call(ex, future):
    spin_until(ex, future.done, 10)
    return future.result()


def test_parameters_are_described_typed_and_coerced_over_the_services():
    with ros_context() as (ctx, ex):
        plant = PlantNode(context=ctx, parameter_overrides=overrides(start_subscribers=1))
        ctrl = ControllerNode(context=ctx)
        tool = Node("param_tool", context=ctx)  # another node, as `ros2 param` is
        for n in (plant, ctrl, tool):
            ex.add_node(n)
        plant_params = AsyncParameterClient(tool, "eha_plant")
        ctrl_params = AsyncParameterClient(tool, "eha_controller")
        assert plant_params.wait_for_services(10) and ctrl_params.wait_for_services(10)

        rate, mass, divider, poly = call(ex, plant_params.describe_parameters(
            ["rate", "moving_mass", "clock_divider", "polytropic_exponent"])).descriptors
        assert "Hz" in rate.description and rate.additional_constraints == "> 0 Hz"
        assert rate.read_only and rate.type == ParameterType.PARAMETER_DOUBLE
        assert rate.floating_point_range[0].from_value == 0.0
        assert "kg" in mass.description and mass.additional_constraints == "> 0 (kg)"
        assert divider.integer_range[0].from_value == 1
        assert (poly.floating_point_range[0].from_value, poly.floating_point_range[0].to_value) == (1.0, 1.4)
        kp, = call(ex, ctrl_params.describe_parameters(["kp"])).descriptors
        assert not kp.read_only and "V/m" in kp.description

        # `ros2 param set /eha_controller kp 30000` sends an integer; `... setpoint.kind off`
        # a YAML 1.1 boolean
        results = call(ex, ctrl_params.set_parameters([
            Parameter("kp", value=30000), Parameter("setpoint.kind", value=False)])).results
        assert all(r.successful for r in results), results
        kp_value, kind = call(ex, ctrl_params.get_parameters(["kp", "setpoint.kind"])).values
        assert kp_value.type == ParameterType.PARAMETER_DOUBLE and kp_value.double_value == 30000.0
        assert kind.string_value == "off" and ctrl.controller.config.kp == 30000.0
        # a restart-only parameter is refused as read-only
        res, = call(ex, plant_params.set_parameters([Parameter("rate", value=500.0)])).results
        assert not res.successful and "read-only" in res.reason


def test_an_integer_for_a_float_at_start_keeps_the_float_and_a_bad_start_value_is_refused():
    with ros_context() as (ctx, _):
        plant = PlantNode(context=ctx, parameter_overrides=overrides(rate=500, start_subscribers=1))
        assert plant.get_parameter("rate").type_ == Parameter.Type.DOUBLE and plant.dt == 1 / 500
        with pytest.raises(ValueError, match=r"initial_position=0.2: must be within the stroke"):
            PlantNode(context=ctx, parameter_overrides=overrides(initial_position=0.2))
        with pytest.raises(ValueError, match=r"moving_mass=-1.0: must be > 0 \(kg\)"):
            PlantNode(context=ctx, parameter_overrides=overrides(moving_mass=-1.0))


def test_a_rule_with_an_upper_bound_is_the_descriptors_range():
    """The load node's `rate` (> 0 and <= 100000 Hz): `ros2 param describe` shows the range the
    rule enforces, not one up to 1.8e308."""
    from eha_msgs_py.node_params import descriptor
    from eha_sim.nodes.load_node import RULES

    d = descriptor("rate", RULES["rate"][1], 100.0, False)
    r = d.floating_point_range[0]
    assert (r.from_value, r.to_value) == (0.0, 1e5) and d.additional_constraints == RULES["rate"][1]
    n = descriptor("n", "an integer >= 1 and <= 8", 2, False).integer_range[0]
    assert (n.from_value, n.to_value) == (1, 8)


def test_each_profile_key_has_its_own_description_and_rule():
    """`ros2 param describe /eha_load profile.kind` lists the kinds; each profile key says what
    it is, in the unit of its node (N for the load, m for the setpoint)."""
    from eha_sim.experiments.profiles import KINDS
    from eha_sim.nodes.load_node import LoadNode

    with ros_context() as (ctx, ex):
        load, ctrl = LoadNode(context=ctx), ControllerNode(context=ctx)
        tool = Node("param_tool", context=ctx)
        for n in (load, ctrl, tool):
            ex.add_node(n)
        load_params = AsyncParameterClient(tool, "eha_load")
        ctrl_params = AsyncParameterClient(tool, "eha_controller")
        assert load_params.wait_for_services(10) and ctrl_params.wait_for_services(10)
        kind, value, freq = call(ex, load_params.describe_parameters(
            ["profile.kind", "profile.value", "profile.frequency"])).descriptors
        sp_value, = call(ex, ctrl_params.describe_parameters(["setpoint.value"])).descriptors
    assert kind.additional_constraints == f"one of {KINDS}" and "step" in kind.description
    assert value.description.startswith("N:") and sp_value.description.startswith("m:")
    assert len({kind.description, value.description, freq.description}) == 3
    assert freq.floating_point_range[0].from_value == 0.0
