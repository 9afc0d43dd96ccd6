"""Node parameters: params files, refused values with reasons, changes while running."""

import pytest
from rclpy.parameter import Parameter
from ros_helpers import overrides, ros_context, spin_until

from eha_controller.controller_node import ControllerNode
from eha_sim.model.params import config_dir
from eha_sim.nodes.load_node import LoadNode
from eha_sim.nodes.plant_node import PlantNode


def user_params(tmp_path, old, new):
    f = tmp_path / "mine.yaml"
    f.write_text((config_dir() / "eha.yaml").read_text().replace(old, new))
    return ["--ros-args", "--params-file", str(f)]


def test_params_file_is_taken_and_unknown_keys_reported(tmp_path):
    args = user_params(tmp_path, "    kp: 40000.0", "    kp: 12345.0\n    kq: 1.0")
    with ros_context() as (ctx, _):
        node = ControllerNode(context=ctx, cli_args=args)
        assert node.controller.config.kp == 12345.0
        assert node.get_parameter("kp").value == 12345.0
        assert node.unknown_parameters == ["kq"]


def test_integer_values_in_a_params_file_are_taken(tmp_path):
    args = user_params(tmp_path, "moving_mass: 20.0", "moving_mass: 35")
    with ros_context() as (ctx, _):
        node = PlantNode(context=ctx, cli_args=args)
        assert node.params.moving_mass == 35.0


def test_bad_controller_value_is_refused_with_reason_and_old_value_kept():
    with ros_context() as (ctx, _):
        node = ControllerNode(context=ctx)
        old = node.get_parameter("kp").value
        res = node.set_parameters([Parameter("kp", value=-1.0)])[0]
        # the descriptor's range is the rule: rclpy refuses with it (`ros2 param set` shows it)
        assert not res.successful and "kp out of range Min: 0.0" in res.reason, res.reason
        res = node.set_parameters([Parameter("output_limit", value=0.0)])[0]  # > 0: the rule's
        assert not res.successful and "output_limit=0.0: must be > 0 V" in res.reason
        assert node.get_parameter("kp").value == old and node.controller.config.kp == old
        res = node.set_parameters([Parameter("mode", value="adaptive")])[0]
        assert not res.successful and "mode='adaptive'" in res.reason
        res = node.set_parameters([Parameter("setpoint.kind", value="square")])[0]
        assert not res.successful and "kind='square'" in res.reason
        res = node.set_parameters([Parameter("ki", value=123.0)])[0]
        assert res.successful and node.controller.config.ki == 123.0


def test_the_controller_keeps_its_limits_within_the_actuator_it_drives(tmp_path):
    """A setpoint limit beyond the end stops, an output beyond the supply: refused at run time
    with the reason (the old value kept); the joints it reads only with a restart. The limits
    come from the plant's section of the params file given (here a 0.15 m stroke)."""
    with ros_context() as (ctx, _):
        node = ControllerNode(context=ctx)
        # the descriptor's range is the rule (rclpy refuses with it), its words say why
        for key, value, why in (("position_limit", 0.2, "out of range Min: 0.0, Max: 0.05"),
                                ("output_limit", 1000.0, "out of range Min: 0.0, Max: 270.0"),
                                ("joint_prefix", "left_", "fixed while eha_controller runs; "
                                 "restart the node")):
            old = node.get_parameter(key).value
            res = node.set_parameters([Parameter(key, value=value)])[0]
            assert not res.successful and why in res.reason, res.reason
            assert node.get_parameter(key).value == old
        assert node.set_parameters([Parameter("position_limit", value=0.04)])[0].successful
        assert node.get_parameter_or("joint_prefix").value == ""
        for key, words in (("position_limit", "< 0.05 m (inside the end stops"),
                           ("output_limit", "<= 270 V (eha_plant supply_voltage)")):
            assert words in node.describe_parameter(key).additional_constraints
    args = user_params(tmp_path, "    stroke: 0.1 ", "    stroke: 0.15 ")
    args += ["-p", "position_limit:=0.07"]
    with ros_context() as (ctx, _):
        node = ControllerNode(context=ctx, cli_args=args)
        assert node.values["position_limit"] == 0.07


def test_bad_plant_or_load_value_stops_the_start_with_reason():
    with ros_context() as (ctx, _):
        with pytest.raises(ValueError, match=r"clock_mode='warp': must be one of"):
            PlantNode(context=ctx, parameter_overrides=overrides(clock_mode="warp"))
        with pytest.raises(ValueError, match=r"rate='fast': must be > 0 Hz"):
            PlantNode(context=ctx, parameter_overrides=overrides(rate="fast"))
        with pytest.raises(ValueError, match=r"clock_divider=0: must be an integer >= 1"):
            PlantNode(context=ctx, parameter_overrides=overrides(clock_divider=0))
        with pytest.raises(ValueError, match=r"bulk_modulus=-1.0: must be > 0"):
            PlantNode(context=ctx, parameter_overrides=overrides(bulk_modulus=-1.0))
        with pytest.raises(ValueError, match="profile kind='pulse'"):
            LoadNode(context=ctx, parameter_overrides=overrides(profile__kind="pulse"))
        plant = PlantNode(context=ctx, parameter_overrides=overrides(start_subscribers=1))
        res = plant.set_parameters([Parameter("moving_mass", value=50.0)])[0]
        assert not res.successful and "read-only parameter: moving_mass" in res.reason  # described so


def test_switch_between_fixed_and_gain_variable_while_running():
    ramp = dict(setpoint__kind="ramp", setpoint__slope=7.5e-5, kp=3000.0, ki=3000.0, kd=0.0)
    with ros_context() as (ctx, ex):
        ctrl = ControllerNode(context=ctx, parameter_overrides=overrides(use_sim_time=True, **ramp))
        plant = PlantNode(context=ctx, parameter_overrides=overrides(wait_for_load=False))
        for n in (ctrl, plant):
            ex.add_node(n)
        spin_until(ex, lambda: plant.tick >= 500, 60)
        assert ctrl.controller.kv == 1.0
        assert ctrl.set_parameters([Parameter("mode", value="gain_variable")])[0].successful
        spin_until(ex, lambda: plant.tick >= 520, 60)
        assert ctrl.controller.config.mode == "gain_variable" and ctrl.controller.kv > 1.5
        assert ctrl.set_parameters([Parameter("mode", value="fixed")])[0].successful
        spin_until(ex, lambda: plant.tick >= 540, 60)
        assert ctrl.controller.kv == 1.0
        assert plant.actuators[0].counts["rejected"] == 0


def test_bad_load_value_is_refused_with_reason_and_old_value_kept():
    with ros_context() as (ctx, _):
        load = LoadNode(context=ctx)
        old = load.profile
        # a value outside the range `ros2 param describe` shows is refused by rclpy, as for kp
        for name, value, reason in (("profile.frequency", -1.0, "profile.frequency out of range Min: 0.0"),
                                    ("profile.value", "big", "expected 'Type.DOUBLE'"),
                                    ("profile.kind", "pulse", "kind='pulse'"),
                                    ("rate", 500.0, "fixed while the node runs")):
            res = load.set_parameters([Parameter(name, value=value)])[0]
            assert not res.successful and reason in res.reason, res.reason
            assert load.profile == old
        assert load.get_parameter("profile.frequency").value == 0.0
        res = load.set_parameters([Parameter("profile.value", value=5.0e3)])[0]
        assert res.successful and load.profile(3.0) == 5.0e3


def test_recorder_and_player_settings_are_fixed_while_they_run(tmp_path):
    from bag_helpers import clock_bag

    from eha_sim.nodes.player_node import PlayerNode
    from eha_sim.nodes.recorder_node import RecorderNode

    clock_bag(tmp_path / "b", 1)
    with ros_context() as (ctx, _):
        rec = RecorderNode(context=ctx, parameter_overrides=overrides(output=str(tmp_path / "r")))
        player = PlayerNode(context=ctx, parameter_overrides=overrides(bag=str(tmp_path / "b")))
        for node, name, value in ((rec, "topics", ["/clock"]), (player, "rate", 2.0)):
            old = node.get_parameter(name).value
            res = node.set_parameters([Parameter(name, value=value)])[0]
            assert not res.successful and "read-only parameter" in res.reason
            assert node.get_parameter(name).value == old


@pytest.mark.parametrize("node, key, value, reason", [
    ("recorder", "storage", "zip", "storage='zip': must be one of ['mcap', 'sqlite3']"),
    ("recorder", "compress", 1, "compress=1: must be true or false"),
    ("recorder", "topics", ["/eha/typo"], "topics=['/eha/typo']: must be topics of the contract"),
    ("player", "rate", 0.0, "rate=0.0: must be > 0"),
    ("player", "wait_for_subscribers", -1, "wait_for_subscribers=-1: must be an integer >= 0"),
    ("player", "loop", "yes", "loop='yes': must be true or false"),
    ("player", "topics", [5], "topics=[5]: must be a list of topic names"),
    ("player", "clock", float("inf"), "clock=inf: must be 0 to 1000 Hz"),
    ("player", "clock", 50.0, "clock=50.0: must be 0 with use_sim_time"),
    ("load", "lookahead", 0.0, "lookahead=0.0: must be > 0 s"),
    ("load", "rate", float("inf"), "rate=inf: must be > 0 and <= 100000 Hz"),
    ("load", "rate", 1e10, "rate=10000000000.0: must be > 0 and <= 100000 Hz"),
    ("controller", "position_limit", -0.05, "position_limit=-0.05: must be > 0 and < 0.05 m"),
    ("controller", "position_limit", 0.06, "position_limit=0.06: must be > 0 and < 0.05 m "
     "(inside the end stops"),
    ("controller", "output_limit", 300.0, "output_limit=300.0: must be > 0 and <= 270 V"),
])
def test_every_node_refuses_a_bad_start_value_with_its_rule(tmp_path, node, key, value, reason):
    from eha_sim.nodes.player_node import PlayerNode
    from eha_sim.nodes.recorder_node import RecorderNode

    cls = {"recorder": RecorderNode, "player": PlayerNode, "load": LoadNode,
           "controller": ControllerNode}[node]
    given = {"recorder": {"output": str(tmp_path / "r")}, "player": {"bag": "somewhere"}}
    if (key, value) == ("clock", 50.0):
        given["player"]["use_sim_time"] = True
    with ros_context() as (ctx, _):
        with pytest.raises(ValueError) as err:
            cls(context=ctx, parameter_overrides=overrides(**given.get(node, {}), **{key: value}))
    assert reason in str(err.value)
    if node == "recorder":
        assert not (tmp_path / "r").exists()  # no bag from a recorder that did not start


def test_an_empty_list_on_the_command_line_means_its_default_meaning(tmp_path):
    """`-p topics:=[]` (no ROS type) reaches the node as [], here: record every topic."""
    from eha_msgs_py import contract
    from eha_sim.nodes.recorder_node import RecorderNode

    with ros_context() as (ctx, _):
        rec = RecorderNode(context=ctx, cli_args=[
            "--ros-args", "-p", "topics:=[]", "-p", f"output:={tmp_path / 'all'}"])
        assert sorted(rec.writer.counts) == sorted(contract.TYPES)


def test_the_player_refuses_topics_its_bag_does_not_have(tmp_path):
    from bag_helpers import clock_bag

    from eha_sim.bags.io import BagError
    from eha_sim.nodes.player_node import PlayerNode

    clock_bag(tmp_path / "b", 1)
    with ros_context() as (ctx, _):
        with pytest.raises(BagError, match=r"no topic \['/nope'\]; it has \['/clock'\]"):
            PlayerNode(context=ctx, parameter_overrides=overrides(bag=str(tmp_path / "b"),
                                                                  topics=["/nope"]))


@pytest.mark.parametrize("given, ignored", [
    ({"use_sim_time": True, "rate": 2.0, "loop": True}, "rate, loop"),
    ({"use_sim_time": True}, "none"),
    ({"rate": 2.0, "loop": True}, "none"),  # on the wall clock both apply
])
def test_the_player_says_what_simulated_time_overrides(tmp_path, given, ignored):
    from bag_helpers import clock_bag

    from eha_sim.nodes.player_node import PlayerNode

    clock_bag(tmp_path / "b", 1)
    with ros_context() as (ctx, _):
        player = PlayerNode(context=ctx, parameter_overrides=overrides(bag=str(tmp_path / "b"), **given))
        assert player.status()[2]["ignored"] == ignored
        player.destroy_node()
