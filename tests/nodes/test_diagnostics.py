"""/diagnostics: every node reports about once a second; the plant at its physical limits says
which, with a level and finite values."""

import math

import pytest
from bag_helpers import clock_bag, clock_cdr
from ros_helpers import overrides, ros_context, spin_until

from eha_controller.controller_node import ControllerNode
from eha_msgs_py.diagnostics import ERROR, OK, WARN
from eha_sim.nodes.load_node import LoadNode
from eha_sim.nodes.plant_node import PlantNode
from eha_sim.nodes.player_node import PlayerNode
from eha_sim.nodes.recorder_node import RecorderNode
from eha_sim.tools.probe import DiagnosticsProbe

NODES = ("eha_plant", "eha_controller", "eha_load", "eha_bag_recorder", "eha_bag_player")


def test_every_node_reports_on_diagnostics(tmp_path):
    bag = clock_bag(tmp_path / "clock", 100, 10**7)
    with ros_context(events=True) as (ctx, ex):
        probe = DiagnosticsProbe(context=ctx)
        ex.add_node(probe)
        sim = overrides(use_sim_time=True)
        nodes = [ControllerNode(context=ctx, parameter_overrides=sim),
                 LoadNode(context=ctx, parameter_overrides=sim),
                 RecorderNode(context=ctx, parameter_overrides=overrides(
                     use_sim_time=True, output=str(tmp_path / "rec"), topics=["/eha/joint_states"])),
                 PlayerNode(context=ctx, parameter_overrides=overrides(
                     bag=str(bag), remap=["/clock:=/played_clock"])),
                 PlantNode(context=ctx, parameter_overrides=overrides(
                     start_subscribers=2, stop_time=3.0))]
        for n in nodes:
            ex.add_node(n)
        status = probe.status
        spin_until(ex, lambda: all(f"{n}: status" in status for n in NODES)
                   and int(status["eha_bag_recorder: status"]["written_count"]) > 0, 10)
        spin_until(ex, lambda: nodes[-1].stopped, 60)
        spin_until(ex, lambda: status["eha_plant: status"]["message"] == "stopped at stop_time", 3)
    plant, load = status["eha_plant: status"], status["eha_load: status"]
    assert plant["level"] == "OK" and plant["ticks"] == "3000" and plant["watchdog"] == "ok"
    assert load["profile"] == "step" and int(load["clock_count"]) > 0
    assert int(load["published_count"]) >= int(load["clock_count"])  # one force per /clock or more
    rec = status["eha_bag_recorder: status"]
    on_disk = next((tmp_path / "rec").glob("*.mcap")).stat().st_size
    assert rec["level"] == "OK" and rec["lost_count"] == "0"
    assert 0 <= int(rec["bytes_on_disk"]) <= on_disk  # the file as it was then (maybe still buffered)
    player = status["eha_bag_player: status"]
    assert player["bag"] == str(bag) and int(player["bag_messages"]) == 100
    ctrl = status["eha_controller: status"]
    assert ctrl["level"] == "OK" and int(ctrl["states_count"]) > 0


def test_the_recorder_reports_a_failing_disk(tmp_path):
    with ros_context() as (ctx, _):
        rec = RecorderNode(context=ctx, parameter_overrides=overrides(output=str(tmp_path / "r")))

        def full(*_):
            raise OSError(28, "No space left on device")

        rec.writer.write = full
        for k in range(3):  # the first fails, the others are not tried
            rec._write("/clock", k * 10**9, clock_cdr(k))
        level, message, values = rec.status()
        rec.destroy_node()
    assert level == ERROR and "No space left" in message and values["lost_count"] == 3


@pytest.mark.parametrize("sim_time, stamp_s, check", [
    (True, 1.0, "ok"),  # lockstep plant, recorder on /clock
    (False, None, "ok"),  # real-time plant, recorder on the wall clock
    (False, 1.0, "far from this recorder's wall clock"),  # lockstep plant, recorder on the wall
    (True, None, "wall-clock times, this recorder runs on simulated time"),
])
def test_the_recorder_says_when_its_clock_is_not_the_plants(tmp_path, sim_time, stamp_s, check):
    """Unstamped topics are filed on the recorder's clock: a clock unlike the plant's stamps
    is reported (WARN) on the first state."""
    import time

    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from eha_msgs_py import contract

    js = JointState()
    js.header.stamp = contract.to_stamp(time.time() if stamp_s is None else stamp_s)
    with ros_context() as (ctx, _):
        rec = RecorderNode(context=ctx, parameter_overrides=overrides(
            output=str(tmp_path / "r"), use_sim_time=sim_time))
        assert rec.status()[2]["clock_check"] == "not yet"
        rec._take(contract.JOINT_STATES, None, True, serialize_message(js), {})
        level, message, values = rec.status()
        rec.destroy_node()
    assert check in values["clock_check"]
    assert level == (OK if check == "ok" else WARN)


def plant_at(ctx, volts: float, force: float, ticks: int, **extra) -> PlantNode:
    node = PlantNode(context=ctx, parameter_overrides=overrides(start_subscribers=1, **extra))
    a = node.actuators[0]
    a.voltage, a.force = volts, force
    for _ in range(ticks):
        assert node.step()
    return node


def test_limits_are_reported_with_a_level_and_values():
    with ros_context() as (ctx, _):
        # full voltage from rest: the current protection of Fig. 2 (normal, so level OK)
        start = plant_at(ctx, 270.0, 0.0, 3)
        # then into the end stop: the relief valve opens
        stall = plant_at(ctx, 270.0, 0.0, 800)
        # 100 kN (the clamp) against full voltage: far beyond the stall force, the piston is
        # pushed back into the other end stop
        pulled = plant_at(ctx, 270.0, 1.0e5, 800)
        # the paper's 10 kN step applied at once, no refeeding: the low side cavitates
        cav = plant_at(ctx, 0.0, 1.0e4, 5, refeeding=False)
        checks = [(start, {"current_limited"}, OK), (stall, {"end_stop", "relief_open"}, WARN),
                  (pulled, {"end_stop"}, WARN), (cav, {"cavitation"}, WARN)]
        for node, expected, expected_level in checks:
            level, message, values = node.status(node.actuators[0])
            active = set(values["conditions"].split(","))
            assert expected <= active, (expected, active)
            assert level == expected_level
            assert level == OK or all(w in message for w in expected)
            s = node.actuators[0].plant.state
            assert all(math.isfinite(v) for v in (s.position, s.p1, s.p2, s.p_acc, s.current))
            p = node.params  # inside the stroke, but for the end stops' give under the largest force
            f_max = node.cfg["max_external_force"]
            give = (f_max + p.relief_pressure * p.piston_area) / p.end_stop_stiffness
            assert abs(s.position) < p.stroke / 2 + give
            assert min(s.p1, s.p2) >= p.vapour_pressure - 1.0  # never below vapour pressure


def test_forces_on_another_clock_are_named_while_the_tick_waits_for_the_load():
    """A load node on the wall clock (before it finds the plant's /clock): its forces are not
    bad input, so they do not make the plant WARN; while the tick waits for the load, the
    ERROR says what came instead."""
    from rclpy.node import Node

    from eha_msgs_py import contract

    with ros_context() as (ctx, ex):
        ctrl = ControllerNode(context=ctx)
        plant = PlantNode(context=ctx, parameter_overrides=overrides(discovery_time=0.0))
        wall = Node("wall_load", context=ctx)
        pub = contract.publisher(wall, contract.EXTERNAL_FORCE)
        for n in (ctrl, plant, wall):
            ex.add_node(n)
        spin_until(ex, lambda: plant.mode.started and pub.get_subscription_count(), 30)
        wall.create_timer(0.01, lambda: pub.publish(contract.force_message(
            1.0e4, contract.to_stamp(1.8e9))))  # stamped with a wall clock's seconds
        spin_until(ex, lambda: plant.status(plant.actuators[0])[0] == ERROR, 10)
        level, message, values = plant.status(plant.actuators[0])
    assert "eha/external_force (" in message and "forces stamped more than 1 s ahead" in message
    assert values["rejected_count"] == 0 and values["other_clock_count"] > 0


def test_the_recorder_says_a_tick_topic_is_cut_off_and_its_bag_is_refused(tmp_path):
    """Nothing more of a tick topic, nor of its plant's status, for CUT_OFF_S while its
    publisher is matched: cut off (WARN, and in the bag, which the readers refuse); not so
    while the plant's status comes (lockstep time standing still) or once it said it stopped."""
    import time

    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.node import Node
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from eha_msgs_py import contract
    from eha_sim.bags.io import BagError, check_recorded
    from eha_sim.nodes.recorder_node import CUT_OFF_S

    def plant_status(stopped: str):
        values = {"state_topic": "/eha/joint_states", "stopped": stopped, "clock_mode": "realtime"}
        return serialize_message(DiagnosticArray(status=[DiagnosticStatus(
            name="eha_plant: status", values=[KeyValue(key=k, value=v) for k, v in values.items()])]))

    bag = tmp_path / "r"
    with ros_context() as (ctx, ex):
        rec = RecorderNode(context=ctx, parameter_overrides=overrides(output=str(bag)))
        plant = Node("plant", context=ctx)
        contract.publisher(plant, contract.JOINT_STATES)
        handle = next(h for t, h, _, _ in rec._subs if t == contract.JOINT_STATES)
        spin_until(ex, lambda: handle.get_publisher_count() == 1, timeout=10)
        js = JointState()
        js.header.stamp = contract.to_stamp(time.time())
        rec._take(contract.JOINT_STATES, handle, True, serialize_message(js), {})
        assert rec.cut_off() == []
        rec.last_seen[contract.JOINT_STATES] -= CUT_OFF_S + 0.5  # silent since
        level, message, values = rec.status()
        assert (level, values["cut_off"]) == (WARN, "/eha/joint_states"), message
        rec._take(contract.DIAGNOSTICS, None, False, plant_status("false"), {})
        assert rec.cut_off() == []  # the plant speaks: time stands still
        (ns,) = rec.plants_heard
        rec.plants_heard[ns] -= CUT_OFF_S + 0.5
        assert rec.cut_off() == ["/eha/joint_states"]
        rec._take(contract.DIAGNOSTICS, None, False, plant_status("true"), {})
        assert rec.cut_off() == []  # it stopped: no more to come
        rec.stopped_plants.clear()  # not said after all, and not heard since
        rec.plants_heard[ns] -= CUT_OFF_S + 0.5
        rec.destroy_node()  # closes the bag, the publisher still there
        plant.destroy_node()
    with pytest.raises(BagError, match="nothing more of /eha/joint_states"):
        check_recorded(bag)
