"""The ROS 2 stack installs and works from day one; the cores never import it."""

import subprocess
import sys

import pytest


def test_rclpy_creates_a_node_and_publishes_to_itself():
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64

    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("eha_smoke", context=ctx)
        got = []
        node.create_subscription(Float64, "eha_smoke_topic", lambda m: got.append(m.data), 10)
        pub = node.create_publisher(Float64, "eha_smoke_topic", 10)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        for _ in range(200):
            pub.publish(Float64(data=0.01))
            ex.spin_once(timeout_sec=0.01)
            if got:
                break
        assert node.get_name() == "eha_smoke"
        assert got and got[0] == 0.01
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def test_cores_do_not_import_rclpy():
    code = ("import sys, eha_sim, eha_controller, eha_sim.experiments, eha_sim.bags, eha_sim.nodes, "
            "eha_sim.model, eha_sim.tools.cli, eha_sim.tools.bench;"
            "[getattr(m, n) for m in (eha_sim, eha_sim.model, eha_sim.experiments, eha_sim.bags) "
            "for n in m.__all__];"  # the lazy exports loaded too
            "print('rclpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("module", ["eha_controller.controller_node", "eha_sim.nodes.load_node"])
def test_the_controller_and_the_load_node_start_without_the_model(module):
    """They need the rules, not the compiled model: no numba, no scipy (0.6 s of a start)."""
    code = f"import sys, {module}; print(sorted({{'numba', 'scipy'}} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
