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
