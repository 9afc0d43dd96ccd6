"""Nothing lost: a lockstep recorder that stalls makes simulated time wait, one gone for good is
dropped and reported, a real-time recorder counts exactly what it misses, and a bag with a gap
is an error that names it."""

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

import pytest
import yaml
from process_helpers import DOMAIN, EHA, output, recorder_status, start, stop, wait_for_tick
from ros_helpers import overrides

from eha_sim.bags.io import BagError, BagWriter, check_recorded, read_raw, recorded_losses

DURATION = 4.0
TICKS = round(DURATION * 1000) + 1
TICK_TOPICS = ("/eha/joint_states", "/eha/chamber1_pressure", "/eha/chamber2_pressure",
               "/eha/accumulator_pressure", "/eha/voltage_command")
# a plain subscriber to every topic, as `ros2 topic echo` joins a running graph
ECHO = """
import rclpy, sys
from eha_msgs_py import contract
rclpy.init()
node = rclpy.create_node("echo")
for t, cls in contract.TYPES.items():
    node.create_subscription(cls, t, lambda m: print(type(m).__name__, flush=False), 10)
rclpy.spin(node)
"""


def wait_for(log, text, proc, timeout=60.0):
    deadline = time.monotonic() + timeout
    while text not in log.read_text():
        assert proc.poll() is None and time.monotonic() < deadline, log.read_text()[-3000:]
        time.sleep(0.02)


def wait_for_output(proc, text, timeout=30.0):
    deadline = time.monotonic() + timeout
    while text not in output(proc):
        assert proc.poll() is None and time.monotonic() < deadline, output(proc)
        time.sleep(0.05)


def lockstep_nodes(tmp_path, *plant_overrides):
    """Controller, load and plant (the step and load over DURATION s, 1 kHz lockstep, paced at
    real time so that there is a middle of the run to stall in)."""
    log = tmp_path / "plant.log"
    nodes = [start("controller_node", "use_sim_time:=true", "setpoint.kind:=step",
                   "setpoint.value:=0.01"),
             start("load_node", "use_sim_time:=true", "profile.start:=2.0"),
             start("plant_node", f"stop_time:={DURATION}", "real_time_factor:=1.0",
                   *plant_overrides, log=log)]
    return nodes, log


def longest_hold(log) -> float:
    """The longest time (s) the plant held a tick back for a recorder, from its last line."""
    return float(log.read_text().split("held back by recorders ")[1].split("longest ")[1].split()[0])


def run_wall(log) -> float:
    """The wall time (s) of the plant's run, tick 0 to stop_time, from its last line."""
    return float(log.read_text().split(" s wall")[0].rsplit(" in ", 1)[1])


def bag_messages(bag):
    out = {}
    for topic, _, t_ns, data in read_raw(bag):
        out.setdefault(topic, []).append((t_ns, bytes(data)))
    return out


def custom_data(bag) -> dict:
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return {k: json.loads(v) for k, v in meta["custom_data"].items()}


def assert_every_tick_once(bag):
    got = bag_messages(bag)
    every = [k * 1_000_000 for k in range(TICKS)]
    data = custom_data(bag)  # first: a loss DDS showed (sequence numbers) or one never sent
    assert data["eha.lost_messages"] == {} and data["eha.joined_after"] == {}, data
    for topic in TICK_TOPICS:
        assert [t for t, _ in got[topic]] == every, topic  # each tick, once, in order
    assert len(got["/eha/motor_current"]) == TICKS
    clocks = [t for t, _ in got["/clock"]]  # every 10th tick, and a tick sent again if it waited
    assert set(every[::10]) <= set(clocks) and clocks == sorted(set(clocks)), clocks
    forces = got["/eha/external_force"]
    assert len(set(forces)) == len(forces)  # an announcement repeated is filtered out


def test_a_stopped_recorder_makes_lockstep_wait_and_loses_nothing(tmp_path):
    bag = tmp_path / "bag"
    # started before the plant, with nothing set: it gets tick 0 and every tick after it
    rec = start("bag_recorder", f"output:={bag}", "use_sim_time:=true")
    wait_for_output(rec, "recording [")
    nodes, log = lockstep_nodes(tmp_path)
    echo = None
    try:
        wait_for(log, "tick 0;", nodes[-1])
        assert "eha_bag_recorder" in log.read_text().split("tick 0;")[1].splitlines()[0]
        time.sleep(1.0)
        rec.send_signal(signal.SIGSTOP)
        time.sleep(2.0)
        rec.send_signal(signal.SIGCONT)
        env = {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN)}
        echo = subprocess.Popen([sys.executable, "-c", ECHO], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)  # a new subscriber joins mid-run
        wait_for(log, "stop_time", nodes[-1], timeout=60)
        # every state accounted for, or the recorder says the plant's topics are cut off
        recorder_status(lambda s: counted(s) == TICKS or "/eha/joint_states" in s.get(
            "cut_off", ""))
        assert stop(rec) == [0], output(rec)
    finally:
        stop(rec, *nodes)
        if echo is not None:
            echo.kill()
            echo.wait()
    if refused_as_cut_off(bag):
        # Fast DDS delivered nothing more to the recorder once it ran again (as in the
        # real-time case below): the plant waited recorder_timeout, dropped it and went on
        assert "dropped from the handshake" in log.read_text(), log.read_text()[-2000:]
        return
    # the 2 s stall made simulated time (paced at real time) wait: held back by the receipts
    # (the plant's longest hold), or before the window is used up by the publisher itself (DDS
    # blocks a reliable writer whose stopped reader's shared-memory port is full: the run takes
    # longer). The run's wall time alone does not show a receipt hold: the pacing is absolute,
    # so a fast lockstep catches the stall up (4.9 s of wall for a 1.96 s hold, 2026-12-16)
    assert longest_hold(log) > 1.5 or run_wall(log) > DURATION + 1.5, log.read_text()[-500:]
    assert_every_tick_once(bag)


def test_a_blocked_bag_writer_makes_lockstep_wait(tmp_path, monkeypatch):
    """The recorder in this process, its bag writer blocking 2 s once mid-run: the plant runs
    on until it is WINDOW ticks ahead of the last receipt, then holds simulated time for the
    rest (under two busy loops a 0.5 s block gave a 0.394 s hold: the window is used up in
    less time the slower the ticks, so the hold's bound is half the block, not near it)."""
    import rclpy
    from rclpy.context import Context

    from eha_msgs_py.node_main import make_executor
    from eha_sim.nodes import recorder_node

    write = BagWriter.write
    calls = {"n": 0}
    BLOCK_S = 2.0

    def blocking(self, topic, t_ns, data):
        calls["n"] += 1
        if calls["n"] == 8000:  # about 1 s into the run
            time.sleep(BLOCK_S)
        write(self, topic, t_ns, data)

    monkeypatch.setattr(BagWriter, "write", blocking)
    bag = tmp_path / "bag"
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    ex = make_executor(ctx)
    rec = recorder_node.RecorderNode(context=ctx, parameter_overrides=overrides(
        output=str(bag), use_sim_time=True))
    ex.add_node(rec)
    stopped = threading.Event()

    def spin():
        while not stopped.is_set():
            ex.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin)
    spinner.start()
    nodes, log = lockstep_nodes(tmp_path)
    try:
        wait_for(log, "stop_time", nodes[-1], timeout=90)
        time.sleep(1.0)
    finally:
        stopped.set()
        spinner.join()
        stop(*nodes)
        ex.shutdown()
        rec.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert calls["n"] > 8000
    assert longest_hold(log) > BLOCK_S / 2  # the blocked writer made simulated time wait
    assert_every_tick_once(bag)


@pytest.mark.slow("waits out the plant's recorder_timeout")
@pytest.mark.realtime("the plant's 1 s recorder_timeout of wall time")
def test_a_recorder_gone_for_good_is_dropped_and_its_loss_counted(tmp_path):
    bag = tmp_path / "bag"
    rec = start("bag_recorder", f"output:={bag}", "use_sim_time:=true")
    nodes, log = lockstep_nodes(tmp_path, "recorder_timeout:=1.0", "real_time_factor:=0.0")
    try:
        wait_for(log, "tick 0;", nodes[-1])
        time.sleep(0.5)
        rec.send_signal(signal.SIGSTOP)
        wait_for(log, "stop_time", nodes[-1], timeout=60)  # the plant went on without it
        rec.send_signal(signal.SIGCONT)
        # what the publishers still hold comes with their next heartbeat (Fast DDS: 3 s, more
        # on a loaded machine), and with it the gap before it: stopped once every tick topic
        # has shown its gap
        recorder_status(lambda s: set(TICK_TOPICS) <= set(json.loads(s.get("lost", "{}"))))
        assert stop(rec) == [0], output(rec)
    finally:
        rec.send_signal(signal.SIGCONT)
        stop(rec, *nodes)
    assert "eha_bag_recorder silent for 1.0 s" in log.read_text()
    got = bag_messages(bag)
    lost = custom_data(bag)["eha.lost_messages"]
    for topic in TICK_TOPICS:  # what is not in the bag, the recorder says it lost (a tick
        # sent again for a node that joined is a message more)
        extra = lost.get(topic, 0) - (TICKS - len(got[topic]))
        assert 0 <= extra <= 10, (topic, len(got[topic]), lost)
    assert lost["/eha/joint_states"] > 0
    assert "[WARN]" in output(rec) and "; lost {'/eha/joint_states'" in output(rec)


RT_STOP_S = 12.0


@pytest.mark.realtime("a real-time plant at 1 kHz of wall time")
def test_a_stopped_realtime_recorder_counts_exactly_what_it_misses(tmp_path):
    bag, log = tmp_path / "bag", tmp_path / "plant.log"
    rec = start("bag_recorder", f"output:={bag}")
    nodes = [start("controller_node", "setpoint.kind:=step", "setpoint.value:=0.01"),
             start("plant_node", "clock_mode:=realtime", f"stop_time:={RT_STOP_S}", log=log)]
    try:
        # stopped once it has a second of states: the real-time plant does not wait for it,
        # and on a loaded machine it can match the states seconds after the plant's first tick
        # (4.2 s beside two busy loops); RT_STOP_S leaves room for that and the stop after it
        recorder_status(lambda s: json.loads(s.get("written", "{}")).get("/eha/joint_states", 0) > 1000)
        rec.send_signal(signal.SIGSTOP)
        time.sleep(2.0)  # longer than what the transports' buffers hold of 1 kHz x 5 topics
        rec.send_signal(signal.SIGCONT)
        # a publisher whose reader's process stopped for longer than Fast DDS's shared-memory
        # health check reopens the reader's port at each send, waiting on the port's lock: the
        # real-time plant (rclpy's publish holds the GIL) then crawls, 9 s of ticks in 35 s
        # beside two busy loops (docs/nothing_lost.md): a backstop, not the claim
        wait_for(log, "stop_time", nodes[-1], timeout=120)
        ticks = int(re.search(r"reached after (\d+) ticks", log.read_text())[1])  # states published
        wall = float(re.search(r"ticks in ([\d.]+) s wall", log.read_text())[1])
        # what the publisher held back comes with its repair of the gap, at its next heartbeats
        # (Fast DDS: every 3 s, longer on a loaded machine): stopped once it has all arrived, or
        # once the recorder says the plant's topics are cut off (Fast DDS delivers nothing more
        # of the plant's, its status included; in 1 run of 4 beside two busy loops) and still
        # says so 20 s after the plant's end, long after any repair
        ended = time.monotonic()
        status = recorder_status(lambda s: counted(s) == ticks or "/eha/joint_states" in s.get(
            "cut_off", "") and time.monotonic() - ended > 20.0)
        assert stop(rec) == [0], output(rec)
    finally:
        rec.send_signal(signal.SIGCONT)
        stop(rec, *nodes)
    if refused_as_cut_off(bag):
        assert counted(status) < ticks
        return
    data = custom_data(bag)
    assert counted(status) == ticks, (status, ticks)
    recorded = len(bag_messages(bag)["/eha/joint_states"])
    lost = data["eha.lost_messages"].get("/eha/joint_states", 0)
    before = data["eha.joined_after"].get("/eha/joint_states", 0)
    # the stop cost messages, or held the plant itself: a reliable writer whose stopped
    # reader's shared-memory port is full blocks (Fast DDS), and the real-time plant's ticks
    # wait with it (then its 9 s took 2 s more); either way the count is exact
    assert lost > 100 or wall > RT_STOP_S + 1.5, (lost, recorded, before, ticks, wall)
    assert recorded + lost + before == ticks
    # the gaps in the publisher's sequence, each with the stamps around it; what the bag's
    # full write queue dropped has none (recorded_losses: (topic, n, 0, 0)): beside two busy
    # loops 2024 of 4071 were, the writer behind the burst that comes after SIGCONT
    spans = [s for s in data["eha.lost_spans"] if s[0] == "/eha/joint_states"]
    assert sum(s[1] for s in spans) <= lost and all(s[2] < s[3] for s in spans)
    assert sum(n for t, n, _, _ in recorded_losses(bag) if t == "/eha/joint_states") == lost


def refused_as_cut_off(bag) -> bool:
    """Whether the bag says the plant's tick topics were cut off (then its readers refuse
    it, naming them, and the plant's counts are short); False for a bag that says nothing
    was, or only the controller's voltage command: a cut-off is per writer (Fast DDS
    delivers nothing more of one writer after the reader's process stood still), the plant's
    five topics together or the controller's one (seen once in five runs), and the plant's
    counts are whole then."""
    cut = set(custom_data(bag)["eha.cut_off"])
    if not cut:
        return False
    plant = set(TICK_TOPICS) - {"/eha/voltage_command"}
    assert plant <= cut or cut == {"/eha/voltage_command"}, cut
    with pytest.raises(BagError, match=f"nothing more of {sorted(cut)[0]}"):
        check_recorded(bag)
    return plant <= cut


def counted(status) -> int:
    """The joint states a recorder's status accounts for: written, lost, or sent before it."""
    return sum(json.loads(status.get(k, "{}")).get("/eha/joint_states", 0)
               for k in ("written", "lost", "joined_after"))


def test_eha_ros_waits_for_its_stopped_probe(tmp_path):
    from eha_sim.model.params import config_dir

    scenarios = yaml.safe_load((config_dir() / "scenarios.yaml").read_text())
    scenarios["step_load"]["duration"] = 12.0  # a run long enough to stop it in the middle
    path = tmp_path / "scenarios.yaml"
    path.write_text(yaml.safe_dump({"step_load": scenarios["step_load"]}))
    run = subprocess.Popen([EHA, "ros", "step_load", "--scenarios", str(path)],
                           stdout=subprocess.PIPE, text=True, env={
                               **os.environ, "ROS_DOMAIN_ID": str(DOMAIN), "PYTHONUNBUFFERED": "1"})
    try:
        assert "== step_load" in run.stdout.readline()  # the nodes start now
        wait_for_tick(2000, [run])  # into the run (the probe is in the handshake)
        run.send_signal(signal.SIGSTOP)
        time.sleep(2.0)
        run.send_signal(signal.SIGCONT)
        out, _ = run.communicate(timeout=180)
    finally:
        run.kill()
    assert run.returncode == 0, out
    assert "12001 of 12001 ticks received" in out and "missing: none" in out, out


def gapped_copy(src, dest, topic, start_s, end_s, lost=None):
    """A copy of a bag without the messages of `topic` stamped in [start_s, end_s)."""
    from eha_sim.bags.io import bag_index

    w = BagWriter(dest)
    for t, (msgtype, _) in bag_index(src)[0].items():
        w.add_topic(t, msgtype)
    for t, _, t_ns, data in read_raw(src):
        if not (t == topic and start_s * 1e9 <= t_ns < end_s * 1e9):
            w.write(t, t_ns, data)
    if lost is not None:
        w.set_custom_data("eha.lost_messages", json.dumps(lost[0]))
        w.set_custom_data("eha.lost_spans", json.dumps(lost[1]))
    w.close()


@pytest.mark.parametrize("topic", ["/eha/joint_states", "/eha/chamber2_pressure"])
def test_a_bag_with_a_gap_is_an_error_that_names_it(tmp_path, topic):
    from eha_sim.bags.reference import bags_dir

    bags = tmp_path / "bags"
    bags.mkdir()
    for name in ("step_load", "low_velocity_fixed", "low_velocity_gain_variable"):
        (bags / name).symlink_to(bags_dir() / name)
    gapped_copy(bags_dir() / "refeeding", bags / "refeeding", "/linear" + topic, 1.147, 1.487)
    r = subprocess.run([EHA, "report", "--bags", str(bags), "--out", str(tmp_path / "fig")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert f"/linear{topic} has a gap from 1.146 s to 1.487 s (340 ticks missing)" in r.stderr


def test_the_player_refuses_a_bag_the_recorder_says_has_a_gap(tmp_path):
    from eha_sim.bags.reference import bags_dir

    bag = tmp_path / "gap"
    span = ["/eha/joint_states", 340, 1_146_000_000, 1_487_000_000]
    gapped_copy(bags_dir() / "step_load", bag, "/eha/joint_states", 1.147, 1.487,
                lost=({"/eha/joint_states": 340}, [span]))
    player = start("bag_player", f"bag:={bag}")
    assert player.wait(timeout=30) == 2
    text = output(player)
    assert "/eha/joint_states 340 messages between 1.146 s and 1.487 s" in text, text
    assert "Traceback" not in text
