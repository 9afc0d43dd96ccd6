"""The bag player as a user starts it: its installed command with the params file."""

import struct
import time

from process_helpers import DOMAIN, output, start, stop
from rclpy.node import Node
from ros_helpers import ros_context, spin_until

from eha_msgs_py import contract
from eha_sim.bags.io import BagWriter


def command_bag(path, n: int):
    """A bag of n position commands 0, 1, ... n - 1, 10 ms apart."""
    w = BagWriter(path)
    w.add_topic(contract.POSITION_COMMAND, "std_msgs/msg/Float64")
    for k in range(n):
        w.write(contract.POSITION_COMMAND, k * 10**7, b"\x00\x01\x00\x00" + struct.pack("<d", k))
    w.close()
    return path


def test_the_player_command_with_the_params_file_plays_a_bag(tmp_path):
    """As a user starts it: the installed command, config/eha.yaml and the bag (`topics: []`
    and `remap: []` of the file mean all topics, unchanged)."""
    bag = command_bag(tmp_path / "cmds", 50)
    with ros_context(DOMAIN) as (ctx, ex):
        sink = Node("sink", context=ctx)
        got = []
        contract.subscription(sink, contract.POSITION_COMMAND, lambda m: got.append(m.data))
        ex.add_node(sink)
        p = start("bag_player", f"bag:={bag}", "loop:=true")
        try:
            spin_until(ex, lambda: p.poll() is not None or (
                0.0 in got and len(got) - got.index(0.0) >= 50), 30)
        finally:
            codes = stop(p)
    assert codes == [0], output(p)
    k0 = got.index(0.0)  # joined mid-bag, then it looped
    assert got[k0:k0 + 50] == [float(k) for k in range(50)]


def test_the_player_command_exits_at_the_end_of_its_bag(tmp_path):
    """As `ros2 bag play`: without loop the command plays the bag once and exits with 0."""
    bag = command_bag(tmp_path / "short", 20)
    t0 = time.monotonic()
    p = start("bag_player", f"bag:={bag}")
    try:
        code = p.wait(timeout=60)
    finally:
        stop(p)
    assert code == 0, output(p)
    assert "played 20 messages" in output(p)
    assert time.monotonic() - t0 < 30  # start-up, 0.19 s of bag, END_GRACE_S
