"""What a plant does not send for a sensor dropout, as recorders and bag readers tell it from
the ground truth (eha_msgs_py/dropouts.py), and the receipt that does not wait for it."""

import math

import pytest

from eha_msgs_py import dropouts, topics
from eha_msgs_py.dropouts import Silences, silent_topics
from eha_msgs_py.receipt import Receipt
from eha_sim.bags.io import BagError, check_grid
from eha_sim.model.sensors import CHANNELS, PISTON_CHANNELS

MS = 1_000_000


def test_the_contract_names_the_sensors_channels():
    assert dropouts.CHANNELS == CHANNELS and dropouts.FRAMES["piston"] == PISTON_CHANNELS


def test_each_dropout_silences_its_topic_and_the_joint_state_needs_both_joints_out():
    assert silent_topics({"p2"}) == {topics.CHAMBER2_PRESSURE}
    assert silent_topics({"current"}) == {topics.MOTOR_CURRENT}
    # the piston out: its joint left out, and no command answers that state
    assert silent_topics({"velocity"}) == {topics.VOLTAGE_COMMAND}
    assert silent_topics({"motor_angle"}) == set()  # the piston still there
    assert silent_topics({"position", "motor_speed"}) == {topics.VOLTAGE_COMMAND, topics.JOINT_STATES}


def truth(*faults):
    return [(name, {"size": 1.0, **values}) for name, values in faults]


def test_spans_follow_start_ramp_end_and_a_later_truth_cuts_what_it_no_longer_holds():
    s = Silences()
    s.truth(0, truth(("p1_dropout", {"start": 0.1, "end": 0.2}),
                     ("p2_dropout", {"start": 0.3, "ramp": 0.1}),  # in full from 0.4 s
                     ("p1_bias", {"start": 0.0})))
    assert [s.silent(topics.CHAMBER1_PRESSURE, t * MS) for t in (99, 100, 199, 200)] == [
        False, True, True, False]
    assert not s.silent(topics.CHAMBER2_PRESSURE, 399 * MS) and s.silent(topics.CHAMBER2_PRESSURE, 400 * MS)
    s.truth(500 * MS, [])  # healed at 0.5 s
    assert s.silent(topics.CHAMBER2_PRESSURE, 499 * MS) and not s.silent(topics.CHAMBER2_PRESSURE, 500 * MS)
    assert s.silent_until(topics.CHAMBER1_PRESSURE, 150 * MS) == 200 * MS - 1
    assert s.silent_until(topics.CHAMBER1_PRESSURE, 250 * MS) == 250 * MS  # not silent then
    s.truth(600 * MS, truth(("position_dropout", {"start": 0.0})))  # from its truth on, for good
    assert not s.silent(topics.VOLTAGE_COMMAND, 599 * MS)
    assert s.silent_until(topics.VOLTAGE_COMMAND, 700 * MS) == math.inf


def test_a_receipt_does_not_wait_for_a_topic_the_plant_does_not_send():
    s = Silences()
    r = Receipt([topics.JOINT_STATES, topics.CHAMBER2_PRESSURE], s)
    for k in range(10):
        r.hold(topics.JOINT_STATES, k * MS)
        r.hold(topics.CHAMBER2_PRESSURE, k * MS)
    for k in range(10, 100):
        r.hold(topics.JOINT_STATES, k * MS)
    assert r.holds_before() == 9 * MS + 1  # P2 stopped at 9 ms: waited for
    s.truth(0, truth(("p2_dropout", {"start": 0.01, "end": 0.2})))
    assert r.holds_before() == 99 * MS + 1  # not sent from 10 ms to 0.2 s: the states decide
    s.truth(0, truth(("p2_dropout", {"start": 0.011, "end": 0.2})))
    assert r.holds_before() == 9 * MS + 1  # tick 10 of P2 is still due


def test_the_grid_check_takes_the_silent_ticks_and_no_others():
    stamps = [k * MS for k in (*range(5), *range(8, 12))]
    with pytest.raises(BagError, match="3 ticks missing"):
        check_grid("bag", "/eha/p", stamps, MS)
    check_grid("bag", "/eha/p", stamps, MS, silent=lambda t: 5 * MS <= t < 8 * MS)
    with pytest.raises(BagError, match="gap from 0.004 s to 0.008 s"):
        check_grid("bag", "/eha/p", stamps, MS, silent=lambda t: 5 * MS <= t < 7 * MS)


def test_a_dropout_from_tick_0_is_not_waited_for_and_one_for_good_only_as_far_as_the_rest():
    s = Silences()
    s.truth(0, truth(("p2_dropout", {"start": 0.0})))
    r = Receipt([topics.JOINT_STATES, topics.CHAMBER2_PRESSURE], s)
    r.hold(topics.JOINT_STATES, 0)
    assert r.holds_before() == 1  # tick 0 held (the plant sends it again until then)
    for k in range(1, 100):
        r.hold(topics.JOINT_STATES, k * MS)
    assert r.holds_before() == 99 * MS + 1  # P2 for good: as far as the states, not "gone"


def test_a_stray_truth_with_words_for_numbers_is_read_without_them():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray(status=[DiagnosticStatus(name="p1_dropout", values=[
        KeyValue(key="size", value="1.0"), KeyValue(key="start", value="soon"),
        KeyValue(key="colour", value="red")])])
    assert dropouts.faults_of(msg) == (0, [("p1_dropout", {"size": 1.0})])


@pytest.mark.parametrize("start, ramp", [(0.1, 0.2), (1.1, 0.2), (2.2, 0.013), (1.1, 0.0)])
def test_the_silences_start_on_the_tick_the_sensor_drops_out(start, ramp):
    from eha_sim.model.faults import Fault

    fault, s = Fault("p1_dropout", 1.0, start=start, ramp=ramp), Silences()
    s.truth(0, truth(("p1_dropout", {"start": start, "ramp": ramp})))
    ticks = range(round((start + ramp) * 1000) - 3, round((start + ramp) * 1000) + 3)
    assert [fault.progress(k * MS * 1e-9) >= 1.0 for k in ticks] == [
        s.silent(topics.CHAMBER1_PRESSURE, k * MS) for k in ticks]
