"""bag_player: recorded plant states replayed into a controller give its recorded commands
back (open-loop controller test); a recorded setpoint stream replayed into a live controller
and plant reproduces the recorded run."""

import gc
import struct
import time

import numpy as np
import pytest
from ros_helpers import overrides, ros_context, spin_until
from std_msgs.msg import Float64

from eha_controller.controller_node import ControllerNode
from eha_msgs_py import contract
from eha_sim.bags.io import read_messages
from eha_sim.bags.reference import bags_dir
from eha_sim.nodes.load_node import LoadNode
from eha_sim.nodes.plant_node import PlantNode
from eha_sim.nodes.player_node import PlayerNode
from eha_sim.nodes.recorder_node import RecorderNode
from eha_sim.tools.probe import StateProbe


@pytest.fixture
def frozen_heap():
    """The test process's heap left out of collections while the test runs: a full collection
    over it stalls one executor for tens of ms, at 4x more states than a subscriber's queue
    holds. The nodes' own processes freeze their start-up heap the same way (run_node)."""
    gc.collect()
    gc.freeze()
    yield
    gc.unfreeze()


@pytest.mark.realtime("a replay at the recording's own rate into readers of depth 100: an "
                      "executor 100 ms behind loses answers (it did beside four CPU-bound "
                      "processes on 2 cores)")
def test_replayed_states_give_the_recorded_commands_back(frozen_heap):
    bag = bags_dir() / "step_load"
    recorded = {t: m.effort[0] for _, t, m in read_messages(bag, ["/eha/voltage_command"])}
    with ros_context(events=True) as (ctx, ex):
        probe = StateProbe(context=ctx, pressures=False)  # keeps the controller's answers
        ctrl = ControllerNode(context=ctx, parameter_overrides=overrides(
            setpoint__kind="step", setpoint__value=0.01))
        for n in (probe, ctrl):
            ex.add_node(n)
        # at the recording's own rate: a real-time replay into reliable readers of depth 100
        # loses nothing while the executor is never 100 ticks (here 100 ms) behind; at 4x
        # (25 ms) a loaded 2-core machine lost answers
        player = PlayerNode(context=ctx, parameter_overrides=overrides(
            bag=str(bag), topics=[contract.JOINT_STATES], wait_for_subscribers=2))
        ex.add_node(player)
        spin_until(ex, lambda: player.finished, 60)
        spin_until(ex, lambda: len([s for s in probe.samples.values() if "voltage" in s]) >= 5001, 10)
    answers = {t: s["voltage"] for t, s in probe.samples.items() if "voltage" in s}
    assert player.published == player.bag_messages == 5001  # the states only, not the commands
    assert len(answers) == len(recorded) == 5001
    assert sorted(answers) == sorted(recorded)
    assert all(answers[t] == recorded[t] for t in recorded)  # bit for bit


def test_replayed_setpoints_reproduce_the_recorded_run(tmp_path):
    steps = [(0.0, 0.0), (0.2, 0.005), (0.7, 0.008)]  # (s, m): the scripted operator
    duration = 1.2
    bag = tmp_path / "original"

    def run(record: bool, player_bag=None):
        with ros_context(events=True) as (ctx, ex):
            probe = StateProbe(context=ctx, pressures=False, voltage=False)
            ctrl = ControllerNode(context=ctx, parameter_overrides=overrides(use_sim_time=True))
            nodes = [probe, ctrl]
            if record:
                rec = RecorderNode(context=ctx, parameter_overrides=overrides(
                    use_sim_time=True, output=str(bag),
                    topics=[contract.POSITION_COMMAND, contract.JOINT_STATES]))
                op = rclpy_node(ctx)
                pub = op.create_publisher(Float64, contract.POSITION_COMMAND, contract.QOS)
                sent = []

                def operate():
                    t = op.get_clock().now().nanoseconds * 1e-9
                    for t_s, x in steps:
                        if t >= t_s and (t_s, x) not in sent:
                            sent.append((t_s, x))
                            pub.publish(Float64(data=x))

                op.create_timer(1e-3, operate)
                nodes += [rec, op]
            else:
                nodes.append(PlayerNode(context=ctx, parameter_overrides=overrides(
                    use_sim_time=True, bag=str(player_bag), topics=[contract.POSITION_COMMAND])))
            load = LoadNode(context=ctx, parameter_overrides=overrides(use_sim_time=True,
                                                                       profile__kind="off"))
            nodes.append(load)
            for n in nodes:
                ex.add_node(n)
            plant = PlantNode(context=ctx, parameter_overrides=overrides(
                stop_time=duration, start_subscribers=3 if record else 2, clock_divider=1))
            ex.add_node(plant)
            spin_until(ex, lambda: probe.complete(round(duration * 1e9)), 120)
            return probe.trajectory()

    original = run(record=True)
    commands = [m.data for _, _, m in read_messages(bag, [contract.POSITION_COMMAND])]
    assert commands == [x for _, x in steps]
    replayed = run(record=False, player_bag=bag)
    x0, x1 = original["position"], replayed["position"]
    assert len(x0) == len(x1) == round(duration * 1000) + 1
    # the setpoints (Float64, unstamped) land within a tick or two of their recorded ticks: the
    # runs agree within 0.1 mm during the steps and within 20 um once settled (the stick-slip
    # hunting around the setpoint shifts with a tick's difference)
    assert np.abs(x0 - x1).max() < 1e-4
    settled = (original["t"] > 0.6) & (original["t"] < 0.7) | (original["t"] > 1.15)
    assert np.abs(x0 - x1)[settled].max() < 2e-5
    assert abs(x1[-1] - 0.008) < 2e-4


def rclpy_node(ctx):
    from rclpy.node import Node

    return Node("operator", context=ctx, parameter_overrides=overrides(use_sim_time=True))


def test_player_options_remap_offset_clock_rate_and_loop(tmp_path):
    """Remapping, start offset, /clock from the bag's time, rate and loop, on a 1 s bag at
    100 Hz played at twice its speed."""
    from eha_sim.bags.io import BagWriter

    bag = tmp_path / "cmds"
    w = BagWriter(bag)
    w.add_topic(contract.POSITION_COMMAND, "std_msgs/msg/Float64")
    for k in range(100):  # 0.00, 0.01, ... 0.99 s; data = k
        w.write(contract.POSITION_COMMAND, 5 * 10**9 + k * 10**7, b"\x00\x01\x00\x00" + struct.pack("<d", k))
    w.close()
    with ros_context(events=True) as (ctx, ex):
        from rclpy.node import Node

        sink = Node("sink", context=ctx)
        got, arrived, clocks = [], [], []

        def on_cmd(m):
            got.append(m.data)
            arrived.append(time.monotonic())

        sink.create_subscription(Float64, "/other/cmd", on_cmd, contract.QOS)
        contract.subscription(sink, contract.CLOCK, lambda m: clocks.append(contract.time_ns(m.clock)))
        ex.add_node(sink)
        player = PlayerNode(context=ctx, parameter_overrides=overrides(
            bag=str(bag), remap=[f"{contract.POSITION_COMMAND}:=/other/cmd"], start_offset=0.5,
            clock=50.0, loop=True, rate=2.0))
        spin_until(ex, lambda: sink.count_publishers("/other/cmd") == 1, 10)
        ex.add_node(player)
        spin_until(ex, lambda: len(got) >= 120, 30)  # past the end: it looped
    assert got[:50] == [float(k) for k in range(50, 100)]  # the first 0.5 s skipped
    assert got[50:70] == [float(k) for k in range(50, 70)]  # and again from the offset
    # 49 intervals of 10 ms of bag time at rate 2: 0.245 s of wall time (at rate 1: 0.49 s)
    assert 0.18 < arrived[49] - arrived[0] < 0.40, arrived[49] - arrived[0]
    # /clock: the bag's time from the offset on, at 50 Hz of wall time as `ros2 bag play
    # --clock 50` (at rate 2: every 40 ms of bag time)
    assert clocks and min(clocks) >= 5_500_000_000 and max(clocks) < 6_000_000_000 + 10**8
    first_pass = clocks[:next((i for i in range(1, len(clocks)) if clocks[i] < clocks[i - 1]),
                              len(clocks))]
    steps = np.diff(first_pass)
    assert len(steps) >= 5 and (steps > 0).all() and 30e6 < np.median(steps) < 50e6, steps


def test_a_bag_filed_on_two_clocks_plays_through_its_jump_and_finishes(tmp_path):
    """Setpoints filed at 0-0.2 s of simulated time, then at a wall-clock epoch (a bag of
    nodes on two clocks): the player plays the first part with its timing, jumps the 1.8e9 s
    between them with a WARN, plays on and finishes."""
    from eha_sim.bags.io import BagWriter
    from eha_sim.nodes.player_node import played_out

    bag = tmp_path / "two_clocks"
    w = BagWriter(bag)
    w.add_topic(contract.POSITION_COMMAND, "std_msgs/msg/Float64")
    times = [k * 10**8 for k in range(3)] + [1_766_000_000 * 10**9 + k * 10**8 for k in range(3)]
    for k, t in enumerate(times):
        w.write(contract.POSITION_COMMAND, t, b"\x00\x01\x00\x00" + struct.pack("<d", k))
    w.close()
    with ros_context(events=True) as (ctx, ex):
        from rclpy.node import Node

        sink = Node("sink", context=ctx)
        got, arrived = [], []
        sink.create_subscription(Float64, contract.POSITION_COMMAND, lambda m: (
            got.append(m.data), arrived.append(time.monotonic())), contract.QOS)
        ex.add_node(sink)
        player = PlayerNode(context=ctx, parameter_overrides=overrides(bag=str(bag), wait_for_subscribers=1))
        ex.add_node(player)
        spin_until(ex, lambda: played_out(player) is not None, 10)
    assert got == [float(k) for k in range(6)] and played_out(player) == 0
    steps = np.diff(arrived)  # 0.1 s apart on each side of the jump, none across it
    assert (abs(steps[[0, 1, 3, 4]] - 0.1) < 0.05).all() and steps[2] < 0.05, steps


def test_the_player_streams_a_long_bag_with_flat_memory(tmp_path):
    """300 000 messages (~40 MB): the player reads them from disk as it plays, READ_AHEAD at
    a time, instead of loading the bag."""
    from eha_sim.bags.io import BagWriter
    from eha_sim.nodes.player_node import READ_AHEAD  # 10 000: a thirtieth of this bag
    from eha_sim.tools.ros_run import rss_mb

    for name, n in (("short", 10), ("long", 300_000)):
        w = BagWriter(tmp_path / name)
        w.add_topic(contract.JOINT_STATES, "sensor_msgs/msg/JointState")
        for k in range(n):
            w.write(contract.JOINT_STATES, k * 10**6, bytes(120))
        w.close()

    def player_memory_mb(name):
        gc.collect()
        before = rss_mb()
        with ros_context() as (ctx, _):
            player = PlayerNode(context=ctx, parameter_overrides=overrides(
                bag=str(tmp_path / name), wait_for_subscribers=1))  # nobody listens: it waits
            deadline = time.monotonic() + 30
            ahead = min(READ_AHEAD, player.bag_messages + 1)  # + the end mark
            while player._queue.qsize() < ahead and time.monotonic() < deadline:
                time.sleep(0.05)
            assert player._queue.qsize() == ahead
            return rss_mb() - before

    player_memory_mb("short")  # the first node of the process loads its libraries
    assert player_memory_mb("long") < 12  # the bag is 40 MB
