"""The README's quick start as a user runs it, with a recorder: the three nodes with the params
file and no clock flags (controller and load stamp their /diagnostics on the wall clock), the
bag recorder started likewise, setpoints from a node of our own; the bag is on one clock, its
duration the run's, and the player command plays it to the end and exits."""

import json
import time

import pytest
import yaml
from bag_helpers import check_metadata
from process_helpers import DOMAIN, output, start, stop
from rclpy.node import Node
from ros_helpers import ros_context, spin_for
from std_msgs.msg import Float64

from eha_msgs_py import cdr, contract
from eha_sim.bags.io import read_raw

TICKS = 3000  # 3 s of simulated time


@pytest.mark.slow("three nodes, a recorder and then the player, as processes")
def test_the_quick_start_with_a_recorder_makes_a_bag_the_player_plays_through(tmp_path):
    bag = tmp_path / "quick"
    procs = [start("bag_recorder", f"output:={bag}")] + [
        start(n) for n in ("controller_node", "load_node", "plant_node")]
    latest = [-1]
    try:
        with ros_context(DOMAIN) as (ctx, ex):
            node = Node("operator", context=ctx)
            pub = node.create_publisher(Float64, contract.POSITION_COMMAND, contract.QOS)
            node.create_subscription(contract.TYPES[contract.JOINT_STATES], contract.JOINT_STATES,
                                     lambda d: latest.__setitem__(0, cdr.stamp_ns(d)), contract.QOS,
                                     raw=True)
            ex.add_node(node)
            deadline = time.monotonic() + 120
            while latest[0] < TICKS * 1_000_000:  # a setpoint every 0.2 s of wall time
                assert all(p.poll() is None for p in procs), [output(p) for p in procs]
                assert time.monotonic() < deadline, f"tick {TICKS} not reached: {latest[0]} ns"
                pub.publish(Float64(data=0.01))
                spin_for(ex, 0.2)
    finally:
        codes = stop(*procs)
    assert codes == [0] * 4, [output(p) for p in procs]
    check_metadata(bag, "mcap")
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    end = latest[0] + 60 * 10**9  # the plant ran on while the nodes were stopped
    times = {}
    for topic, _, t_ns, _ in read_raw(bag):
        times.setdefault(topic, []).append(t_ns)
    assert all(0 <= t < end for ts in times.values() for t in ts), {
        k: (min(v), max(v)) for k, v in times.items()}  # all on simulated time
    assert info["duration"]["nanoseconds"] < end, info["duration"]
    assert len(times[contract.POSITION_COMMAND]) > 5 and len(times[contract.JOINT_STATES]) > TICKS
    # the controller's and the load's statuses, stamped on the wall clock, filed on the plant's
    refiled = json.loads(info["custom_data"]["eha.refiled"])
    assert refiled.get(contract.DIAGNOSTICS, 0) > 0, info["custom_data"]
    messages = info["message_count"]
    t0 = time.monotonic()
    player = start("bag_player", f"bag:={bag}")
    try:
        code = player.wait(timeout=info["duration"]["nanoseconds"] * 1e-9 + 60)
    finally:
        stop(player)
    assert code == 0, output(player)
    assert f"played {messages} messages" in output(player), output(player)
    assert time.monotonic() - t0 < info["duration"]["nanoseconds"] * 1e-9 + 30
