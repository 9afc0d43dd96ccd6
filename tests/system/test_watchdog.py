"""Lost controller: SIGKILL it mid-run; the plant goes to its safe state, says so, and the run
goes on to the setpoint once a controller is started again."""

import signal
import time

import numpy as np
import pytest
from process_helpers import DOMAIN, PARAMS, output, start, stop
from ros_helpers import ros_context, spin_for

from eha_controller import PositionController
from eha_msgs_py import contract
from eha_sim import EhaPlant, load_params
from eha_sim.experiments.closed_loop import run_closed_loop
from eha_sim.experiments.profiles import Profile
from eha_sim.experiments.scenarios import controller_config
from eha_sim.model.params import read_ros_params
from eha_sim.nodes.realtime import RESYNC_TICKS
from eha_sim.tools.probe import DiagnosticsProbe

pytestmark = pytest.mark.realtime("the watchdog's reaction in ticks of wall time")
SINE = Profile(kind="sine", amplitude=0.005, frequency=2.0)


RESTARTED = ("setpoint.kind:=step", "setpoint.value:=0.008")


CONTROLLER = "eha_controller: status"


def cut_off(probe) -> bool:
    """Whether the controller running now says its states are silent though the plant
    publishes them (`eha_msgs_py.silence`), or has said nothing at all."""
    return CONTROLLER not in probe.status or probe.silent(CONTROLLER)


def test_realtime_plant_survives_a_killed_controller():
    ctrl_args = ("setpoint.kind:=step", "setpoint.value:=0.005")
    plant = start("plant_node", "clock_mode:=realtime", "command_timeout:=0.3")
    ctrl = start("controller_node", *ctrl_args)
    x = []
    try:
        with ros_context(DOMAIN, events=True) as (ctx, ex):
            probe = DiagnosticsProbe(context=ctx)
            contract.subscription(probe, contract.JOINT_STATES,
                                  lambda m: x.append((m.position[0], m.velocity[1])))
            ex.add_node(probe)
            history = []  # (s since the probe's start, sim s, level, watchdog, commands taken)
            t_start = time.monotonic()

            def on_status(msg):
                for s in msg.status:
                    if s.name == "eha_plant: status":
                        v = {kv.key: kv.value for kv in s.values}
                        history.append((round(time.monotonic() - t_start, 2), v["sim_time_s"],
                                        s.level, v["watchdog"], v["voltage_count"]))
            contract.subscription(probe, contract.DIAGNOSTICS, on_status, contract.QOS_KEEP)

            def status():
                return probe.status.get("eha_plant: status", {})

            deadline = time.monotonic() + 30
            while not (x and abs(x[-1][0] - 0.005) < 1e-4) and time.monotonic() < deadline:
                spin_for(ex, 0.2)
            assert abs(x[-1][0] - 0.005) < 1e-4, "the first controller did not reach the setpoint"
            # a healthy plant first (in the safe state until the first command)
            while status().get("watchdog") != "ok" and time.monotonic() < deadline:
                spin_for(ex, 0.2)
            assert status()["level"] != "ERROR", (status(), output(plant), output(ctrl))
            ctrl.send_signal(signal.SIGKILL)
            ctrl.wait(timeout=10)
            history.append((round(time.monotonic() - t_start, 2), "killed"))
            # The trip shows within command_timeout and a diagnostics period, unless the
            # killed reader's shared-memory port holds the plant first (3 kills in 93): Fast
            # DDS's health check of it takes 1 s with the GIL held, every plant thread stopped,
            # and once /diagnostics stayed away 3 s more (docs/nodes.md). 10 s: a backstop
            assert spin_for(ex, 10, lambda: status().get("watchdog") == "active"), (
                str(status()), history)
            assert status()["level"] == "ERROR"
            # the safe state brakes the motor to a stop and keeps it there (rad/s); the state
            # of the trip's first report can be before that: the chambers' pressure back-drives
            # the pump for a moment after the voltage goes (2.1 rad/s seen then)
            assert spin_for(ex, 2, lambda: abs(x[-1][1]) < 1.0), x[-5:]
            braked = len(x)
            spin_for(ex, 0.5)
            assert len(x) > braked + 100 and max(abs(v) for _, v in x[braked:]) < 1.0, x[-5:]
            assert plant.poll() is None  # still up
            # another setpoint: the piston's reaching it is the new controller's doing
            probe.status.pop(CONTROLLER, None)  # the killed one's
            ctrl = start("controller_node", *RESTARTED)
            # the new process's start-up and discovery take 5 s beside two busy loops, longer
            # on a slower machine: the wait is for the outcome, the deadline only a backstop
            history.append((round(time.monotonic() - t_start, 2), "restarted"))

            def back():
                st = status()
                return st["watchdog"] == "ok" and abs(x[-1][0] - 0.008) < 1e-4

            def graph():  # (publishers, subscribers) of the state and voltage topics
                return {t: (probe.count_publishers(t), probe.count_subscribers(t))
                        for t in (contract.JOINT_STATES, contract.VOLTAGE_COMMAND)}

            at_restart = graph()
            spin_for(ex, 30, lambda: back() or probe.silent(CONTROLLER))
            if not back() and cut_off(probe):
                # Fast DDS, not the plant: a node started after a SIGKILLed one got no data
                # though matched in 6 of 388 restarts here (docs/nodes.md); it says so, and
                # as users are told, it is started once more
                history.append((round(time.monotonic() - t_start, 2), "cut off: restarted again",
                                probe.status.get(CONTROLLER, {}).get("message")))
                stop(ctrl)
                spin_for(ex, 0.5)  # the stopped one's last statuses
                probe.status.pop(CONTROLLER, None)
                ctrl = start("controller_node", *RESTARTED)
                spin_for(ex, 60, back)
            assert back(), (
                "no recovery", history, output(ctrl),
                "graph at the restart and now", at_restart, graph(), status(), output(plant))
            assert status()["level"] != "ERROR", status()
    finally:
        codes = stop(plant, ctrl)
    assert codes[0] == 0, output(plant)


def test_a_stalled_controller_puts_the_realtime_plant_in_its_safe_state_within_ticks(realtime_over):
    """The controller process stopped for 130 ms, five times, while it drives a 5 mm sine at
    2 Hz: the plant holds the last command for command_timeout (10 ticks), then applies 0 V,
    and the piston stops instead of running off at the last command's voltage. Allowed: 5
    ticks more for the commands in flight at the stop; how far the piston goes on is bounded
    by the headless plant's own stopping distance with the last command held that long, then
    0 V, the worst over the sine's phases (held for the whole 130 ms the same gives several
    times that). What the controller does once it runs again is its own recovery, not the
    watchdog's (test_a_controller_stalled_under_a_load_resumes_without_overshoot)."""
    plant = start("plant_node", "clock_mode:=realtime")
    ctrl = start("controller_node", "setpoint.kind:=sine", f"setpoint.amplitude:={SINE.amplitude}",
                 f"setpoint.frequency:={SINE.frequency}")
    x, applied, stalls, trips = [], [], [], []  # (stamp s, m), (stamp s, V); (SIGSTOP, SIGCONT) s
    try:
        with ros_context(DOMAIN, events=True) as (ctx, ex):
            probe = DiagnosticsProbe(context=ctx)
            contract.subscription(probe, contract.JOINT_STATES, lambda m: x.append(
                (contract.time_ns(m.header.stamp) * 1e-9, m.position[0])))
            contract.subscription(probe, contract.APPLIED_INPUT, lambda m: applied.append(
                (contract.time_ns(m.header.stamp) * 1e-9, m.effort[-1])))
            ex.add_node(probe)
            deadline = time.monotonic() + 30
            while len(x) < 2000 and time.monotonic() < deadline:  # the loop runs
                spin_for(ex, 0.1)
            for _ in range(5):
                t_stop = time.time()
                ctrl.send_signal(signal.SIGSTOP)
                spin_for(ex, 0.13)
                stalls.append((t_stop, time.time()))
                ctrl.send_signal(signal.SIGCONT)
                spin_for(ex, 0.4)
            spin_for(ex, 1.2)
            trips.append(dict(probe.status["eha_plant: status"]))
    finally:
        ctrl.send_signal(signal.SIGCONT)
        codes = stop(plant, ctrl)
        realtime_over()
    assert codes == [0, 0], [output(p) for p in (plant, ctrl)]
    after = trips[0]  # the status 1.2 s after the last stall: each trip counted, the last shown
    assert int(after["watchdog_trips_count"]) >= 5, after
    assert after["level"] == "WARN" and "watchdog tripped" in after["message"], after
    assert 0 < float(after["watchdog_last_trip_s"]) < 0.5, after  # a stall's (or a later one's)
    cfg = read_ros_params(PARAMS, "eha_plant")
    dt = 1.0 / cfg["rate"]
    hold = round(cfg["command_timeout"] / dt) + 5
    bound = stopping_distance(SINE, hold, dt)
    t, pos = np.array(x).T  # the plant's stamps are its wall clock, as time.time()
    t_in, volts = np.array(applied).T
    ran_on = 0
    for t_stop, t_cont in stalls:
        within = (t >= t_stop) & (t <= t_cont)
        held = pos[within]
        # the plant ran on through the stall, or the middleware held the plant itself: a
        # stopped reader's full shared-memory port makes Fast DDS's send wait for its health
        # check (1 s, the GIL held: no tick runs; seen in 1 window of ~40 beside the suite),
        # which shows as a hole in the plant's tick grid (docs/nodes.md)
        around = t[max(np.searchsorted(t, t_stop) - 1, 0):np.searchsorted(t, t_cont) + 1]
        hole = np.diff(around).max() if len(around) > 1 else 0.0
        # ran on: the grid goes on through the window, a hole of ticks skipped or of states
        # the probe missed at most (94 states of a 156 ms window seen, 31 ms the longest hole)
        ran = hole < 0.5
        assert not ran or len(held) > 50, (t_stop, t_cont, len(held), hole)
        ran_on += ran
        # a tick is stamped with its deadline and takes the commands in by the time it runs:
        # one run late (the tick thread behind by a few ms on a loaded machine; the benchmark's
        # longest period is 6.6 ms) takes the controller's first answer after SIGCONT (seen
        # once beside another system test). Beyond RESYNC_TICKS the ticker skips deadlines.
        safe = volts[(t_in >= t_stop + hold * dt) & (t_in <= t_cont - RESYNC_TICKS * dt)]
        assert (len(safe) > 30 or not ran) and not safe.any(), (t_stop, safe)
        assert np.ptp(held) < bound, (t_stop, bound, [round(v * 1e3, 2) for v in held[::10]])
    assert ran_on >= 3, ran_on  # the watchdog was seen at work in most stalls


def stopping_distance(setpoint, hold_ticks: int, dt: float) -> float:
    """How far the headless plant's piston goes on from a tick of the default PID's loop on
    the sine `setpoint` with that tick's voltage held `hold_ticks`, then 0 V (at rest 50 ticks
    after it): the most over every 10th tick of one period after the first second."""
    plant, pid = EhaPlant(load_params()), PositionController(controller_config({}))
    run_closed_loop(plant, pid, setpoint, Profile(), 1.0, dt)
    worst = 0.0
    for _ in range(round(1.0 / (setpoint.frequency * dt * 10))):
        branch = EhaPlant(load_params(), initial=plant.state)  # at this tick
        voltage = run_closed_loop(plant, pid, setpoint, Profile(), 10 * dt, dt)["voltage"][0]
        x0, xs = branch.position, []
        for i in range(hold_ticks + 100):
            branch.step(dt, voltage if i < hold_ticks else 0.0, 0.0)
            xs.append(branch.position)
        worst = max(worst, float(np.max(np.abs(np.array(xs) - x0))))
    return worst


def test_a_controller_stalled_under_a_load_resumes_without_overshoot(realtime_over):
    """Holding 10 mm under 10 kN in real time, the controller stopped 0.5 s, then 0.9 s: the
    piston sags in the safe state (the shorted winding does not hold the load) and comes back
    to the setpoint without overshooting it by more than 0.5 mm (0.05-0.28 mm in 7 runs
    beside two busy loops). Before the loop stepped over a stall (PositionController.step_over),
    its integral took the whole gap as one step: 0.5-2.3 mm in the runs measured, and once
    beside two busy loops a run to the end stop. Before the plant took the newest command only
    and the controller the newest state (contract.QOS_LATEST), their executors' backlogs after
    the stall (histories of 100) closed the loop over 30-150 ms: 0.75 mm, and in 5 of 7 runs
    on a slow 2-core machine a limit cycle of +/-35 mm to the end stop."""
    plant = start("plant_node", "clock_mode:=realtime")
    ctrl = start("controller_node", "setpoint.kind:=step", "setpoint.value:=0.01")
    load = start("load_node", "use_sim_time:=true", "profile.start:=1.0")
    x, marks = [], []  # (wall s, m); (SIGSTOP, SIGCONT) wall s
    try:
        with ros_context(DOMAIN, events=True) as (ctx, ex):
            probe = DiagnosticsProbe(context=ctx)
            contract.subscription(probe, contract.JOINT_STATES, lambda m: x.append(
                (contract.time_ns(m.header.stamp) * 1e-9, m.position[0])))
            ex.add_node(probe)
            loaded = lambda: len(x) > 3000 and abs(x[-1][1] - 0.01) < 1e-4 and \
                probe.status.get("eha_plant: status", {}).get("watchdog") == "ok"  # noqa: E731
            assert spin_for(ex, 60, loaded), [output(p) for p in (plant, ctrl, load)]
            spin_for(ex, 1.0)
            for stall in (0.5, 0.9):
                t_stop = time.time()
                ctrl.send_signal(signal.SIGSTOP)
                spin_for(ex, stall)
                marks.append((t_stop, time.time()))
                ctrl.send_signal(signal.SIGCONT)
                spin_for(ex, 3.0)
    finally:
        ctrl.send_signal(signal.SIGCONT)
        codes = stop(plant, ctrl, load)
        realtime_over()
    assert codes == [0, 0, 0], [output(p) for p in (plant, ctrl, load)]
    t, pos = np.array(x).T
    for t_stop, t_cont in marks:
        sag = pos[(t >= t_stop) & (t <= t_cont + 0.5)].min()
        assert sag < 0.0095, (t_stop, sag)  # it did sag: the stall was real
        after = pos[(t > t_cont) & (t < t_cont + 3.0)]
        assert after.max() < 0.0105, (t_cont - t_stop, after.max())
        assert abs(after[-500:] - 0.01).max() < 2e-4, (t_cont - t_stop, after[-500:].min())
