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


def test_a_node_matched_to_a_silent_publisher_says_so():
    """A publisher matched and silent, as a node cut off by the middleware sees its plant
    (docs/nodes.md): the controller (states) and the load node (/clock) say which input, for
    how long and from how many publishers, at WARN; a message ends it."""
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from eha_msgs_py import contract

    with ros_context() as (ctx, ex):
        ctrl = ControllerNode(context=ctx, parameter_overrides=overrides(use_sim_time=True))
        load = LoadNode(context=ctx, parameter_overrides=overrides(use_sim_time=True))
        quiet = Node("quiet_plant", context=ctx)
        states = contract.publisher(quiet, contract.JOINT_STATES)
        clock = contract.publisher(quiet, contract.CLOCK)
        for n in (ctrl, load, quiet):
            ex.add_node(n)
        ctrl.silence.after_s = load.silence.after_s = 1.0
        spin_until(ex, lambda: ctrl.status()[0] == WARN and load.status()[0] == WARN, 15)
        for node, topic in ((ctrl, contract.JOINT_STATES), (load, contract.CLOCK)):
            level, message, values = node.status()
            assert message == f"silent input: {values['silent_inputs']}", message
            assert values["silent_inputs"].startswith(f"{topic}: nothing for "), values
            assert values["silent_inputs"].endswith(" s from 1 publisher(s)"), values
        states.publish(JointState(name=list(contract.JOINTS), position=[0.0, 0.0],
                                  velocity=[0.0, 0.0], effort=[0.0, 0.0]))
        clock.publish(Clock(clock=contract.to_stamp(1.0)))
        spin_until(ex, lambda: ctrl.counts["states"] and load.counts["clock"], 10)
        for node in (ctrl, load):
            level, message, values = node.status()
            assert (level, values["silent_inputs"]) == (OK, "none"), message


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


@pytest.mark.parametrize("sim_time", [True, False])
@pytest.mark.parametrize("plant", ["lockstep", "realtime"])
def test_the_recorder_files_every_message_on_the_plants_clock(tmp_path, sim_time, plant):
    """Whatever the recorder's use_sim_time: /diagnostics stamped on the wall clock (a node
    started without use_sim_time) before the plant is seen are held, then filed on its clock;
    in lockstep at the /clock before they were sent, as unstamped messages are, and counted."""
    import time

    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from eha_msgs_py import contract
    from eha_sim.bags.io import read_raw

    def stamped(cls, t_ns):
        msg = cls()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 10**9)
        return serialize_message(msg)

    wall = time.time_ns()
    state_ns = 1_000_000_000 if plant == "lockstep" else wall
    out = tmp_path / "r"
    with ros_context() as (ctx, _):
        rec = RecorderNode(context=ctx, parameter_overrides=overrides(
            output=str(out), use_sim_time=sim_time))
        take = rec._take
        take(contract.DIAGNOSTICS, None, True, stamped(DiagnosticArray, wall), {"source_timestamp": wall})
        assert rec.status()[2]["clock"] == "not yet"
        if plant == "lockstep":  # the plant's /clock, then its state
            take(contract.CLOCK, None, True, serialize_message(Clock(clock=contract.to_stamp(1.0))),
                 {"source_timestamp": wall + 1000})
        take(contract.JOINT_STATES, None, True, stamped(JointState, state_ns), {})
        take(contract.DIAGNOSTICS, None, True, stamped(DiagnosticArray, wall + 2000),
             {"source_timestamp": wall + 2000})
        take(contract.MOTOR_CURRENT, None, False, serialize_message(Float64()),
             {"source_timestamp": wall + 3000})
        level, _, values = rec.status()
        rec.destroy_node()
    filed = {}
    for topic, _, t_ns, _ in read_raw(out):
        filed.setdefault(topic, []).append(t_ns)
    filed.pop(contract.CLOCK, None)
    if plant == "lockstep":
        assert values["clock"] == "simulated" and level == OK
        assert filed == {contract.DIAGNOSTICS: [state_ns] * 2, contract.JOINT_STATES: [state_ns],
                         contract.MOTOR_CURRENT: [state_ns]}
        assert values["refiled"] == '{"/diagnostics": 2}'
    else:
        assert values["clock"] == "wall" and values["refiled"] == "{}"
        assert filed == {contract.DIAGNOSTICS: [wall, wall + 2000], contract.JOINT_STATES: [wall],
                         contract.MOTOR_CURRENT: [wall + 3000]}


def test_the_recorder_learns_the_clock_without_states_and_files_by_states_without_a_clock(
        tmp_path, monkeypatch):
    """A recorder of the commands only learns a real-time plant's wall clock from its latched
    ground truth; one beside states on simulated time and no /clock files the unstamped by the
    last state sent before them; one that sees no plant in a queue's worth of messages files
    them on its own clock rather than hold more."""
    import time

    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from eha_msgs_py import contract
    from eha_sim.nodes import recorder_node

    def stamped(cls, t_ns):
        msg = cls()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 10**9)
        return serialize_message(msg)

    wall = time.time_ns()
    command = serialize_message(Float64(data=0.01))
    runs = {"commands": [contract.POSITION_COMMAND],
            "states": [contract.JOINT_STATES, contract.MOTOR_CURRENT],
            "no plant": [contract.POSITION_COMMAND]}
    filed = {}
    with ros_context() as (ctx, _):
        for name, topics in runs.items():
            rec = RecorderNode(context=ctx, parameter_overrides=overrides(
                output=str(tmp_path / name.replace(" ", "_")), topics=topics))
            take = rec._take
            if name == "commands":
                take(contract.POSITION_COMMAND, None, False, command, {"source_timestamp": wall})
                take(contract.INJECTED_FAULTS, None, True, stamped(DiagnosticArray, wall + 10), {})
            elif name == "states":
                for k in (1, 2):  # ticks 1 and 2 of a drive counting from its boot, 1 ms apart
                    take(contract.JOINT_STATES, None, True, stamped(JointState, k * 10**6),
                         {"source_timestamp": wall + k * 10**6})
                    take(contract.MOTOR_CURRENT, None, False, command,
                         {"source_timestamp": wall + k * 10**6 + 100})
            else:  # held up to a queue's worth, here 3
                monkeypatch.setattr(recorder_node, "QUEUE_MESSAGES", 3)
                for k in range(3):
                    take(contract.POSITION_COMMAND, None, False, command, {"source_timestamp": wall + k})
            filed[name] = (rec.clock, sorted((t, ns) for t, _, ns, _ in read_raw_after(rec)))
    assert filed["commands"] == ("wall", [(contract.POSITION_COMMAND, wall)])
    assert filed["states"] == ("simulated", sorted([
        (contract.JOINT_STATES, 10**6), (contract.MOTOR_CURRENT, 10**6),
        (contract.JOINT_STATES, 2 * 10**6), (contract.MOTOR_CURRENT, 2 * 10**6)]))
    assert filed["no plant"] == ("wall", [(contract.POSITION_COMMAND, wall + k) for k in range(3)])


def read_raw_after(rec):
    """The recorder destroyed (its bag closed), the bag's (topic, msgtype, ns, data)."""
    from eha_sim.bags.io import read_raw

    path = rec.writer.path
    rec.destroy_node()
    return list(read_raw(path))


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
    while the plant's status comes or once it said it stopped. Once cut off, a lockstep
    plant's status (time stood still) or a message of the topic clears it; a real-time
    plant's stop does not bring back what never came."""
    import time

    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.node import Node
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from eha_msgs_py import contract
    from eha_sim.bags.io import BagError, check_recorded
    from eha_sim.nodes.recorder_node import CUT_OFF_S

    def plant_status(stopped: str, mode: str = "realtime"):
        values = {"state_topic": "/eha/joint_states", "stopped": stopped, "clock_mode": mode}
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
        rec._take(contract.DIAGNOSTICS, None, False, plant_status("false", "lockstep"), {})
        assert rec.cut_off() == []  # the plant speaks: time stands still
        (ns,) = rec.plants_heard
        rec.plants_heard[ns] -= CUT_OFF_S + 0.5
        assert rec.cut_off() == ["/eha/joint_states"]
        rec._take(contract.DIAGNOSTICS, None, False, plant_status("true"), {})
        assert rec.cut_off() == ["/eha/joint_states"]  # real time: what did not come is lost
        rec._take(contract.JOINT_STATES, handle, True, serialize_message(js), {})
        assert rec.cut_off() == []  # delivered again
        rec.last_seen[contract.JOINT_STATES] -= CUT_OFF_S + 0.5
        assert rec.cut_off() == []  # it stopped: no more to come
        rec.stopped_plants.clear()  # not said after all, and not heard since
        rec.plants_heard[ns] -= CUT_OFF_S + 0.5
        rec.destroy_node()  # closes the bag, the publisher still there
        plant.destroy_node()
    with pytest.raises(BagError, match="nothing more of /eha/joint_states"):
        check_recorded(bag)


def test_a_recent_watchdog_trip_is_said_beside_the_other_warnings():
    """The WARN after a trip joins the others (rejected inputs here), an active trip is ERROR
    over them: no reason hides another."""
    import time

    from eha_sim.nodes.watchdog import Watchdog

    with ros_context() as (ctx, _):
        node = plant_at(ctx, 0.0, 0.0, 1)
        a = node.actuators[0]
        a.watchdog = w = Watchdog(0.01)
        now = time.monotonic()
        w.command(now - 2.0)
        w.check(now - 2.0, 1.0)
        w.check(now - 1.5, 1.5)  # tripped 0.5 s after the last command
        w.command(now - 1.2)
        w.check(now - 1.2, 1.8)  # commands back: 0.3 s
        a.counts["rejected"] = 1
        level, message, values = node.status(a)
        assert level == WARN and message == ("running; 1 input(s) rejected, watchdog tripped 1 "
                                             "time(s), the last for 0.300 s at t=1.500 s"), message
        w.check(now + 1.0, 3.0)  # no command since: tripped again
        level, message, _ = node.status(a)
        node.destroy_node()
    assert (level, message) == (ERROR, "watchdog: no voltage command; safe state (0 V, motor "
                                       "braked)")
