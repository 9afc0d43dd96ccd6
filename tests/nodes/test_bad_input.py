"""Bad input: refused or clamped as documented, counted, never integrated into the state."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.node import Node
from ros_helpers import overrides, ros_context, spin_for, spin_until
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

import eha_sim.solvers.plant
from eha_controller.controller_node import ControllerNode
from eha_msgs_py import contract
from eha_sim.nodes.load_node import LoadNode
from eha_sim.nodes.plant_node import PlantNode
from eha_sim.solvers.plant import IntegrationError

floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.sampled_from([0.0, 1e300, -1e300, 1e-300, 0.01, -0.3]))
names = st.lists(st.sampled_from(["piston", "motor", "rod", ""]), max_size=3)
joint_states = st.builds(lambda n, p, v, e: (n, p, v, e), names, st.lists(floats, max_size=3),
                         st.lists(floats, max_size=3), st.lists(floats, max_size=3))


def test_setpoint_beyond_the_stroke_and_huge_force_are_clamped():
    with ros_context() as (ctx, ex):
        ctrl = ControllerNode(context=ctx)
        plant = PlantNode(context=ctx, parameter_overrides=overrides(start_subscribers=5))
        src = Node("src", context=ctx)
        for n in (ctrl, plant, src):
            ex.add_node(n)
        cmd = src.create_publisher(Float64, contract.POSITION_COMMAND, contract.QOS)
        force = src.create_publisher(WrenchStamped, contract.EXTERNAL_FORCE, contract.QOS)
        spin_until(ex, lambda: cmd.get_subscription_count() and force.get_subscription_count(), 10)
        cmd.publish(Float64(data=0.2))
        force.publish(contract.force_message(-1e12, contract.to_stamp(0.0)))
        spin_until(ex, lambda: ctrl.counts["clamped"] and plant.actuators[0].counts["clamped"], 10)
        assert ctrl.command == 0.045
        assert plant.mode.lock.inputs[0].forces[-1][1] == -1e5


def test_a_failed_tick_is_retried_in_parts(monkeypatch):
    """The integrator gives up on whole ticks for a while (injected); the plant retries each
    in parts and goes on as if nothing happened."""
    real = eha_sim.solvers.plant.EhaPlant._advance

    def flaky(self, dt):
        if 0.1 <= self._t < 0.11 and dt > 5e-4:
            raise IntegrationError(f"injected failure over dt={dt} s at t={self._t} s")
        real(self, dt)

    monkeypatch.setattr(eha_sim.solvers.plant.EhaPlant, "_advance", flaky)
    with ros_context() as (ctx, ex):
        ctrl = ControllerNode(context=ctx, parameter_overrides=overrides(
            use_sim_time=True, setpoint__kind="step", setpoint__value=0.01))
        plant = PlantNode(context=ctx, parameter_overrides=overrides(
            wait_for_load=False, stop_time=0.3))
        for n in (ctrl, plant):
            ex.add_node(n)
        spin_until(ex, lambda: plant.stopped, 60)
    assert plant.actuators[0].counts["retried_ticks"] == 10 and not plant.failed
    assert plant.tick == 300
    assert abs(plant.actuators[0].plant.state.position - 0.01) < 1e-3


@pytest.fixture(scope="module")
def live_loop():
    """A lockstep loop (plant, controller, load) and a node to throw messages from."""
    with ros_context() as (ctx, ex):
        ctrl = ControllerNode(context=ctx, parameter_overrides=overrides(use_sim_time=True))
        load = LoadNode(context=ctx, parameter_overrides=overrides(use_sim_time=True))
        plant = PlantNode(context=ctx, parameter_overrides=overrides(start_subscribers=1))
        src = Node("chaos", context=ctx)
        for n in (ctrl, load, plant, src):
            ex.add_node(n)
        pubs = {t: src.create_publisher(contract.TYPES[t], t, contract.QOS)
                for t in (contract.POSITION_COMMAND, contract.VOLTAGE_COMMAND, contract.EXTERNAL_FORCE,
                          contract.JOINT_STATES)}
        spin_until(ex, lambda: plant.tick > 50, 30)
        yield ex, plant, ctrl, pubs


# derandomize: the same 150 examples every run (a suite that passes every time; a new draw is
# a change to the test)
@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(sp=floats, volt=joint_states, force=floats, js=joint_states,
       stamp=st.integers(min_value=0, max_value=10**10))
def test_random_messages_never_break_the_plant(live_loop, sp, volt, force, js, stamp):
    ex, plant, ctrl, pubs = live_loop
    pubs[contract.POSITION_COMMAND].publish(Float64(data=sp))
    n, _, _, e = volt
    pubs[contract.VOLTAGE_COMMAND].publish(JointState(name=n, effort=e))
    w = contract.force_message(0.0, contract.to_stamp(plant.tick * plant.dt))
    w.wrench.force.x = force
    pubs[contract.EXTERNAL_FORCE].publish(w)
    n, p, v, e = js
    junk = JointState(name=n, position=p, velocity=v, effort=e)
    junk.header.stamp = contract.to_stamp(stamp * 1e-9)  # the controller takes it as a new state
    pubs[contract.JOINT_STATES].publish(junk)
    tick = plant.tick
    spin_until(ex, lambda: plant.tick > tick + 5, 10)  # the loop goes on
    s, params = plant.actuators[0].plant.state, plant.params
    y = plant.actuators[0].plant.y
    assert np.all(np.isfinite(y))
    f_max = plant.cfg["max_external_force"]
    # inside the stroke but for the stops' give under the largest load plus the relief force
    give = (f_max + params.relief_pressure * params.piston_area) / params.end_stop_stiffness
    assert abs(s.position) < params.stroke / 2 + 4 * give
    assert min(s.p1, s.p2) >= params.vapour_pressure - 1.0
    # no more than the relief valves and the largest load can make: a step of it onto the
    # oil's stiffness overshoots up to twice its static pressure (a random draw of 112.5 MPa
    # against 100 MPa static, with the motor driving into the loaded chamber)
    assert max(s.p1, s.p2) < params.relief_pressure + 2 * f_max / params.piston_area
    assert abs(s.current) <= params.current_limit * (1 + 1e-6)
    assert math.isfinite(plant.actuators[0].force) and abs(plant.actuators[0].force) <= f_max
    assert not plant.failed


def test_a_real_time_controller_acts_on_the_newest_state_not_a_backlog():
    """States on the wall clock: the controller switches to a subscription of the newest
    state (one subscriber left on the topic, no state taken twice or as a restart); a burst
    of 50 states sent at once then gets far fewer answers than 50, the newest among them,
    where a history of 100 would answer each in turn (contract.QOS_LATEST)."""
    import time

    from eha_msgs_py import cdr

    with ros_context() as (ctx, ex):
        ctrl = ControllerNode(context=ctx, parameter_overrides=overrides(
            setpoint__kind="step", setpoint__value=0.001))
        user = Node("user", context=ctx)
        pub = user.create_publisher(JointState, contract.JOINT_STATES, contract.QOS)
        answers = []
        contract.subscription(user, contract.VOLTAGE_COMMAND, lambda d: answers.append(
            contract.voltage_of(d)[0]), contract.QOS_KEEP, raw=True)
        for n in (ctrl, user):
            ex.add_node(n)
        spin_until(ex, lambda: pub.get_subscription_count() >= 1, 10)

        def state(ns: int) -> bytes:
            return cdr.joint_state(ns, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], contract.JOINTS, "")

        topic = ctrl.resolve_topic_name(contract.JOINT_STATES)

        def readers() -> int:  # the controller's own: another node of the domain may read too
            return sum(s.topic_name == topic for s in ctrl.subscriptions)

        def switched() -> bool:  # the newest-only reader delivered, the other one is gone
            return ctrl._backlog is None and readers() == 1

        ns, sent, end = time.time_ns(), 0, time.monotonic() + 10
        # 1 kHz for 0.3 s at least, and on until the switch is done: the new reader matches
        # when DDS gets to it (seen later than 0.3 s under load), and only a state sent after
        # that completes the switch
        while (sent < 300 or not switched()) and time.monotonic() < end:
            ns = max(ns + 1_000_000, time.time_ns())
            pub.publish(state(ns))
            sent += 1
            ex.spin_once(timeout_sec=0.001)
        assert switched(), ("the newest-only reader never delivered", ctrl._backlog is None,
                            readers(), pub.get_subscription_count(), sent)
        assert ctrl.counts["held"] == 0 and ctrl.counts["states"] > 100, ctrl.counts
        burst = [ns + 100_000 * (k + 1) for k in range(50)]
        for t in burst:
            pub.publish(state(t))
        spin_until(ex, lambda: burst[-1] in answers, 10)
        spin_for(ex, 0.3)  # nothing more comes
    taken = [t for t in answers if t in burst]
    assert len(taken) < 25, len(taken)
    assert ctrl.counts["held"] == 0, ctrl.counts


@pytest.mark.parametrize("raised, code, shown", [
    ("ParameterError('rate=-1.0: must be > 0 Hz')", 2, "cannot start: rate=-1.0: must be > 0 Hz"),
    ("KeyError('rate')", 1, "Traceback"),  # a bug, not the user's input
])
def test_a_node_that_cannot_start_says_why_and_a_bug_shows_its_traceback(raised, code, shown):
    """run_node (every node's main): an EhaError at the start is bad input, said in one line
    with exit 2; any other exception is a bug and keeps its traceback (not "cannot start")."""
    import subprocess
    import sys

    program = ("from eha_msgs_py.node_main import run_node\n"
               "from eha_sim.errors import ParameterError\n"
               f"def factory():\n    raise {raised}\n"
               "raise SystemExit(run_node(factory, ['node']))\n")
    r = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, timeout=60)
    assert r.returncode == code and shown in r.stderr, r.stderr
    assert ("Traceback" in r.stderr) == (code != 2), r.stderr

