"""A 10 kHz setpoint flood from another process stalls neither the plant's tick nor grows
the controller's memory."""

import subprocess
import sys
import time

import pytest
from process_helpers import DOMAIN, start, stop
from ros_helpers import ros_context, spin_for

from eha_sim.tools.probe import DiagnosticsProbe
from eha_sim.tools.ros_run import rss_mb

pytestmark = pytest.mark.realtime("a 10 kHz flood of wall time")

FLOOD_S = 6.0
FLOOD_PRIORITY = 40  # SCHED_FIFO of the flooder, below the nodes' (eha_msgs_py.priority)
FLOODER = f"""
import os, time, rclpy
from std_msgs.msg import Float64
from eha_msgs_py import contract
from eha_msgs_py.priority import realtime_priority

realtime_priority(0, {FLOOD_PRIORITY})  # and every thread it starts
rclpy.init(domain_id={DOMAIN})
n = rclpy.create_node("flooder")
pub = n.create_publisher(Float64, contract.POSITION_COMMAND, contract.QOS)
time.sleep(1.0)
sent, t0 = 0, time.perf_counter()
while time.perf_counter() - t0 < {FLOOD_S}:
    pub.publish(Float64(data=0.005 if sent % 2 else 0.004))
    sent += 1
    while time.perf_counter() - t0 < sent * 1e-4:
        pass
print(sent / (time.perf_counter() - t0))
"""


@pytest.mark.slow("seconds of real time under a 10 kHz flood")
def test_setpoint_flood_at_10khz():
    plant = start("plant_node", "clock_mode:=realtime")
    ctrl = start("controller_node")
    try:
        with ros_context(DOMAIN, events=True) as (ctx, ex):
            probe = DiagnosticsProbe(context=ctx)
            ex.add_node(probe)

            deadline = time.monotonic() + 60  # start-up and discovery, then a status of each
            while not {"eha_plant: status", "eha_controller: status"} <= set(probe.status) \
                    and time.monotonic() < deadline:
                spin_for(ex, 0.2)
            spin_for(ex, 1.0)
            rss0 = rss_mb(ctrl.pid)
            ticks0 = int(probe.status["eha_plant: status"]["ticks"])
            t0 = time.monotonic()
            flooder = subprocess.Popen([sys.executable, "-c", FLOODER], stdout=subprocess.PIPE,
                                       text=True)
            rate = float(flooder.communicate(timeout=60)[0].strip().splitlines()[-1])
            spin_for(ex, 1.2)
            elapsed = time.monotonic() - t0
            st = probe.status["eha_plant: status"]
            ctrl_st = probe.status["eha_controller: status"]
            rss1 = rss_mb(ctrl.pid)
    finally:
        stop(ctrl, plant)
    # a flood: several times the plant's 1 kHz sent (7-10 kHz from Python on a 2-core
    # machine beside the plant and controller; the flooder on real-time priority, as the
    # nodes are: on the default scheduler beside two CPU-bound processes it sent 4.3 kHz),
    # and the controller took more of it than one setpoint per tick (it takes 40-60 % of it
    # there: a message costs it about 0.4 ms)
    assert rate > 5000
    assert int(ctrl_st["commands_count"]) > 1000 * FLOOD_S
    ticks = int(st["ticks"]) - ticks0
    assert ticks > 0.95 * 1000 * (elapsed - 1.2)  # the plant kept its 1 kHz through it
    assert rss1 - rss0 < 20  # MB
