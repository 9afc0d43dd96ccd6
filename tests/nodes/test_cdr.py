"""The contract's messages serialized by eha_msgs_py.cdr are rclpy's (read back by rclpy as the
same message; the bytes may differ in padding, which rclpy leaves unset), and rclpy's are read
back by it, for any names, lengths and values."""

from array import array

from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Float64

from eha_msgs_py import cdr, contract

finite = st.floats(allow_nan=False, allow_infinity=False)
stamps = st.integers(0, 2**31 * 10**9 - 1)
names = st.lists(st.text(st.characters(codec="utf-8", exclude_characters="\0"), max_size=9), max_size=4)


@settings(max_examples=300, deadline=None, derandomize=True)  # the same examples every run
@given(stamps, names, st.lists(finite, max_size=3), st.lists(finite, max_size=3),
       st.lists(finite, max_size=3), st.text(st.characters(codec="ascii", exclude_characters="\0")))
def test_joint_state_both_ways(t, joints, pos, vel, eff, frame):
    js = JointState()
    js.header.stamp.sec, js.header.stamp.nanosec = t // 10**9, t % 10**9
    js.header.frame_id = frame
    js.name = joints
    js.position, js.velocity, js.effort = array("d", pos), array("d", vel), array("d", eff)
    data = cdr.joint_state(t, pos, vel, eff, joints, frame)
    assert deserialize_message(data, JointState) == js  # (rclpy's may have 8 bytes more at the end)
    assert cdr.read_joint_state(serialize_message(js)) == (t, joints, tuple(pos), tuple(vel), tuple(eff))


@given(stamps, finite)
def test_fluid_pressure_float64_and_clock(t, p):
    fp = FluidPressure()
    fp.header.stamp.sec, fp.header.stamp.nanosec = t // 10**9, t % 10**9
    fp.header.frame_id = contract.FRAME_ID
    fp.fluid_pressure = p
    data = cdr.fluid_pressure(t, p, contract.FRAME_ID)
    assert len(data) == len(serialize_message(fp)) and deserialize_message(data, FluidPressure) == fp
    assert cdr.float64(p) == serialize_message(Float64(data=p))  # no padding in it
    assert cdr.stamp_ns(data) == t
    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = t // 10**9, t % 10**9
    assert cdr.clock(t) == serialize_message(clock)


def test_bad_content_is_a_message_error():
    import pytest

    with pytest.raises(contract.MessageError, match="without a motor effort"):
        contract.voltage_of(cdr.joint_state(0, [], [], [1.0], ["pump"], ""))
    with pytest.raises(contract.MessageError, match="non-finite"):
        contract.voltage_of(contract.voltage_message(float("nan"), 0))
    with pytest.raises(contract.MessageError, match="without piston"):
        contract.piston_measurement(cdr.joint_state(0, [0.0], [], [], ["piston"], ""))
    with pytest.raises(contract.MessageError, match="not a JointState"):
        contract.piston_measurement(b"\x00\x01\x00\x00\x01")
