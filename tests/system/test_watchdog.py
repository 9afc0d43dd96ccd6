"""Lost controller: SIGKILL it mid-run; the plant goes to its safe state, says so, and the run
goes on to the setpoint once a controller is started again."""

import signal
import time

import pytest
from process_helpers import DOMAIN, output, start, stop
from ros_helpers import ros_context, spin_for

from eha_msgs_py import contract
from eha_sim.tools.probe import DiagnosticsProbe

pytestmark = pytest.mark.realtime("the watchdog's reaction in ticks of wall time")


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
    """The controller process stopped for 130 ms while it drives a 5 mm sine: the plant holds
    the last command for command_timeout (10 ticks), then 0 V; the piston stays near the
    setpoint instead of running off at full voltage (before: -27 to +19.5 mm)."""
    plant = start("plant_node", "clock_mode:=realtime")
    ctrl = start("controller_node", "setpoint.kind:=sine", "setpoint.amplitude:=0.005",
                 "setpoint.frequency:=2.0")
    x, trips = [], []
    try:
        with ros_context(DOMAIN, events=True) as (ctx, ex):
            probe = DiagnosticsProbe(context=ctx)
            contract.subscription(probe, contract.JOINT_STATES,
                                  lambda m: x.append(m.position[0]))
            ex.add_node(probe)
            deadline = time.monotonic() + 30
            while len(x) < 2000 and time.monotonic() < deadline:  # the loop runs
                spin_for(ex, 0.1)
            for _ in range(5):
                ctrl.send_signal(signal.SIGSTOP)
                spin_for(ex, 0.13)
                ctrl.send_signal(signal.SIGCONT)
                spin_for(ex, 0.4)
            spin_for(ex, 1.2)
            trips.append(probe.status["eha_plant: status"]["watchdog_trips_count"])
    finally:
        ctrl.send_signal(signal.SIGCONT)
        codes = stop(plant, ctrl)
    assert codes == [0, 0], [output(p) for p in (plant, ctrl)]
    assert int(trips[0]) >= 5  # each stall tripped it
    assert max(abs(v) for v in x[2000:]) < 0.0065  # no run-off: within 1.5 mm of the sine's peak
