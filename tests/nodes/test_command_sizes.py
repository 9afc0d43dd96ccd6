"""A controller that behaves at every size of step: a 45 mm command from the topic arrives
with a small overshoot (shaped in rate and acceleration; unshaped it overshot by 4.5 mm), a
setpoint of 1e300 stops 5 mm inside the stroke end, not on the end stop, and the switch to
the gain-variable PID at run time with the default K_1 does not make the piston hunt."""

import numpy as np
from rclpy.parameter import Parameter
from ros_helpers import overrides, ros_context, spin_until
from std_msgs.msg import Float64

from eha_controller.controller_node import ControllerNode
from eha_msgs_py import contract
from eha_sim.nodes.plant_node import PlantNode
from eha_sim.tools.probe import StateProbe


def test_large_and_huge_commands_and_the_gain_variable_switch():
    with ros_context() as (ctx, ex):
        probe = StateProbe(context=ctx, pressures=False, voltage=False)
        ctrl = ControllerNode(context=ctx)
        plant = PlantNode(context=ctx, parameter_overrides=overrides(wait_for_load=False))
        cmd = probe.create_publisher(Float64, contract.POSITION_COMMAND, contract.QOS)
        for n in (probe, ctrl, plant):
            ex.add_node(n)

        def x(t0, t1):
            keys = sorted(k for k in probe.samples if t0 * 1e9 <= k <= t1 * 1e9)
            return np.array([probe.samples[k]["position"] for k in keys])

        spin_until(ex, lambda: plant.tick >= 100, 60)
        cmd.publish(Float64(data=0.045))
        spin_until(ex, lambda: plant.tick >= 1100, 60)
        big = x(0.1, 1.1)
        cmd.publish(Float64(data=1e300))
        spin_until(ex, lambda: plant.tick >= 1600, 60)
        huge = x(1.1, 1.6)
        assert ctrl.set_parameters([Parameter("mode", value="gain_variable")])[0].successful
        spin_until(ex, lambda: plant.tick >= 3100, 60)
        still = x(2.6, 3.1)
    assert abs(big[-1] - 0.045) < 1e-3 and big.max() - 0.045 < 1.5e-3, big.max()
    assert ctrl.command == 0.045 and huge.max() < 0.047  # clamped 5 mm inside the end stop
    assert np.ptp(still) < 8e-5, np.ptp(still)  # at standstill, no hunting (K_1 = 9: 0.27 mm)
