"""Real-time mode: the plant holds its rate on the wall clock with the controller in the loop,
on real-time priority (SCHED_FIFO: root, CAP_SYS_NICE or an rtprio limit), beside whatever
else the machine runs: the suite's pure tests, or two CPU-bound processes on 2 cores (without
the priority the controller answered 72-86 % of the ticks beside those)."""

import time

import pytest
from process_helpers import DOMAIN, output, start, stop
from ros_helpers import ros_context

from eha_msgs_py import contract
from eha_sim.tools.probe import DiagnosticsProbe

pytestmark = pytest.mark.realtime("a real-time plant at 1 kHz of wall time")

RUN_S = 10.0


@pytest.mark.slow("10 s of real time")
def test_plant_holds_1khz_for_10s_with_the_controller():
    """Over 10 s from the first status that counts a command (the ticks before the controller
    has discovered the plant, up to 2.2 s of them, are not its to answer)."""
    procs = [start("controller_node", "setpoint.kind:=step", "setpoint.value:=0.005"),
             start("plant_node", "clock_mode:=realtime")]
    states = []
    try:
        with ros_context(DOMAIN, events=True) as (ctx, ex):
            probe = DiagnosticsProbe(context=ctx)
            ex.add_node(probe)
            contract.subscription(probe, contract.JOINT_STATES,
                                  lambda d: states.append(contract.piston_measurement(d)[:2]), raw=True)
            first = t_end = first_at = None
            status, at = {}, 0.0  # the latest status and when it came (monotonic s)
            deadline = time.monotonic() + RUN_S + 60
            while time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.05)
                latest = probe.status.get("eha_plant: status", status)
                if latest is not status:
                    status, at = latest, time.monotonic()
                if first is None and int(status.get("voltage_count", 0)) > 0:
                    first, first_at = status, at
                    t_end = time.monotonic() + RUN_S + 1.5  # + one diagnostics period
                if t_end and time.monotonic() > t_end:
                    break
            controller = probe.status.get("eha_controller: status", {})
    finally:
        codes = stop(*procs)
    assert codes == [0, 0], [output(p) for p in procs]
    assert first is not None, "no voltage command counted"
    assert status["realtime_priority"] == "true", "this machine refuses SCHED_FIFO: " + output(procs[1])
    assert controller.get("realtime_priority") == "true", (controller, output(procs[0]))
    ticks = int(status["ticks"]) - int(first["ticks"])
    wall = at - first_at  # between the two statuses' arrivals
    assert wall >= RUN_S and ticks >= (wall - 0.05) * 1000 * 0.98, (wall, first, status)
    assert abs(float(status["period_mean_ms"]) - 1.0) < 0.02, str(status)
    answered = int(status["voltage_count"]) - int(first["voltage_count"])
    assert answered > 0.9 * ticks, (first, status)  # the controller answered the ticks
    assert abs(states[-1][1] - 0.005) < 2e-4  # and moved the piston to its setpoint
    # each state stamped with its tick's deadline: all on one 1 ms grid of the wall clock,
    # however late the tick thread read the clock (a skipped tick is a hole in it)
    stamps = [t for t, _ in states]
    assert abs(stamps[0] - time.time_ns()) < 60e9
    assert all((t - stamps[0]) % 1_000_000 == 0 for t in stamps), sorted(
        {(t - stamps[0]) % 1_000_000 for t in stamps})[:10]
