"""The soak's check of its recording: plant states published but not in the bag, by the
plant's own tick counts on /diagnostics."""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from eha_msgs_py import contract
from eha_sim.bags.io import BagWriter
from eha_sim.tools.soak import TICK_SLACK, missed_states

MS = 1_000_000


def soak_like_bag(path, dropped=()):
    """Plant statuses at 1 s (100 ticks) and 2 s (1100 ticks), a state every ms between."""
    w = BagWriter(path)
    w.add_topic(contract.DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray")
    w.add_topic(contract.JOINT_STATES, "sensor_msgs/msg/JointState")
    for t_ms, ticks in ((1000, 100), (2000, 1100)):
        arr = DiagnosticArray(status=[DiagnosticStatus(
            name="eha_plant: status", values=[KeyValue(key="ticks", value=str(ticks))])])
        arr.header.stamp = contract.to_stamp(t_ms / 1000)
        w.write(contract.DIAGNOSTICS, t_ms * MS, serialize_message(arr))
    for t_ms in range(990, 2011):
        if t_ms not in dropped:
            js = JointState()
            js.header.stamp = contract.to_stamp(t_ms / 1000)
            w.write(contract.JOINT_STATES, t_ms * MS, serialize_message(js))
    w.close()
    return path


def test_a_complete_recording_misses_nothing(tmp_path):
    assert missed_states(soak_like_bag(tmp_path / "full")) == 0


def test_states_lost_on_the_way_are_counted(tmp_path):
    bag = soak_like_bag(tmp_path / "holes", dropped=set(range(1400, 1410)))
    assert missed_states(bag) == 10 - TICK_SLACK
