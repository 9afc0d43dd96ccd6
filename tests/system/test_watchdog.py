"""Lost controller: SIGKILL it mid-run; the plant goes to its safe state, says so, and the run
goes on to the setpoint once a controller is started again."""

import signal
import time

import numpy as np
import pytest
from process_helpers import DOMAIN, output, start, stop
from ros_helpers import ros_context, spin_for

from eha_controller import PositionController
from eha_msgs_py import contract
from eha_sim import EhaPlant, load_params
from eha_sim.experiments.closed_loop import run_closed_loop
from eha_sim.experiments.profiles import Profile
from eha_sim.experiments.scenarios import controller_config
from eha_sim.tools.probe import DiagnosticsProbe

pytestmark = pytest.mark.realtime("the watchdog's reaction in ticks of wall time")
SINE = Profile(kind="sine", amplitude=0.005, frequency=2.0)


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

            def status():
                return probe.status.get("eha_plant: status", {})

            deadline = time.monotonic() + 30
            while not (x and abs(x[-1][0] - 0.005) < 1e-4) and time.monotonic() < deadline:
                spin_for(ex, 0.2)
            assert abs(x[-1][0] - 0.005) < 1e-4, "the first controller did not reach the setpoint"
            # a healthy plant first (the watchdog trips while the controller is discovered)
            while status().get("watchdog") != "ok" and time.monotonic() < deadline:
                spin_for(ex, 0.2)
            assert status()["level"] != "ERROR", (status(), output(plant), output(ctrl))
            ctrl.send_signal(signal.SIGKILL)
            ctrl.wait(timeout=10)
            spin_for(ex, 2.5)  # > command_timeout + a diagnostics period
            st = status()
            assert st["level"] == "ERROR" and st["watchdog"] == "active", st
            assert abs(x[-1][1]) < 1.0  # motor braked to a stop (rad/s)
            assert plant.poll() is None  # still up
            # another setpoint: the piston's reaching it is the new controller's doing
            ctrl = start("controller_node", "setpoint.kind:=step", "setpoint.value:=0.008")
            # the new process's start-up and discovery take 5 s beside two busy loops, longer
            # on a slower machine: the wait is for the outcome, the deadline only a backstop
            t0, seen = time.monotonic(), []

            def back():
                st = status()
                if not seen or seen[-1][1:3] != (st["watchdog"], st["watchdog_trips_count"]):
                    seen.append((round(time.monotonic() - t0, 1), st["watchdog"],
                                 st["watchdog_trips_count"]))
                return st["watchdog"] == "ok" and abs(x[-1][0] - 0.008) < 1e-4

            assert spin_for(ex, 90, back), ("no recovery (s after restart, watchdog, trips)",
                                            seen, output(ctrl))
            assert status()["level"] != "ERROR", status()
    finally:
        codes = stop(plant, ctrl)
    assert codes[0] == 0, output(plant)


def test_a_stalled_controller_puts_the_realtime_plant_in_its_safe_state_within_ticks():
    """The controller process stopped for 130 ms, five times, while it drives a 5 mm sine at
    2 Hz: the plant holds the last command for command_timeout (10 ticks), then 0 V, and the
    piston stops (before the watchdog it ran off at full voltage: -27 to +19.5 mm). Bound:
    how far the headless plant goes on from the sine's top speed with the last command held
    for 15 ticks (the timeout and 5 of the commands in flight at the stop), then 0 V: 1.96
    mm; held for the 130 ms (no watchdog) the same gives 8.7 mm. What the controller does
    once it runs again (it answers the states of the stall late, and its first commands
    overshoot the setpoint by up to 3 mm) is its own recovery, not the watchdog's."""
    plant = start("plant_node", "clock_mode:=realtime")
    ctrl = start("controller_node", "setpoint.kind:=sine", f"setpoint.amplitude:={SINE.amplitude}",
                 f"setpoint.frequency:={SINE.frequency}")
    x, stalls, trips = [], [], []  # (stamp s, position m); (SIGSTOP, SIGCONT) wall times
    try:
        with ros_context(DOMAIN, events=True) as (ctx, ex):
            probe = DiagnosticsProbe(context=ctx)
            contract.subscription(probe, contract.JOINT_STATES, lambda m: x.append(
                (contract.time_ns(m.header.stamp) * 1e-9, m.position[0])))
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
            trips.append(probe.status["eha_plant: status"]["watchdog_trips_count"])
    finally:
        ctrl.send_signal(signal.SIGCONT)
        codes = stop(plant, ctrl)
    assert codes == [0, 0], [output(p) for p in (plant, ctrl)]
    assert int(trips[0]) >= 5  # each stall tripped it
    t, pos = np.array(x).T  # the plant's stamps are its wall clock
    for t_stop, t_cont in stalls:
        held = pos[(t >= t_stop) & (t <= t_cont)]
        assert len(held) > 100, (t_stop, t_cont, t[0], t[-1])  # the plant ran on through it
        assert np.ptp(held) < stopping_distance(SINE, hold_ticks=15), (
            t_stop, [round(v * 1e3, 2) for v in held[::10]])


def stopping_distance(setpoint, hold_ticks: int, dt: float = 1e-3) -> float:
    """How far the headless plant's piston goes on from its top speed on `setpoint` (the
    default PID in the loop) with the last voltage held `hold_ticks`, then 0 V."""
    def loop(plant, duration):
        return run_closed_loop(plant, PositionController(controller_config({})), setpoint,
                               Profile(), duration, dt)

    tr = loop(EhaPlant(load_params()), 1.5)
    k = int(np.argmax(np.abs(tr["velocity"])))
    plant = EhaPlant(load_params())
    voltage = loop(plant, k * dt)["voltage"][-2]  # the voltage of the tick at the top speed
    x0, xs = plant.position, []
    for i in range(300):
        plant.step(dt, voltage if i < hold_ticks else 0.0, 0.0)
        xs.append(plant.position)
    return float(np.max(np.abs(np.array(xs) - x0)))
