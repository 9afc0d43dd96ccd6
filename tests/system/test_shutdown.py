"""run_node's shutdown: Ctrl-C and SIGTERM end a node after its current callback; a callback
that never returns or a teardown that hangs is cut off SHUTDOWN_LIMIT_S after the signal, with
every thread's stack; a hang inside rclpy once the node's own teardown is done (Fast DDS's
participant deletion now and then) ends the process with the node's code, and says so."""

import os
import signal
import subprocess
import sys
import time

import pytest
from process_helpers import DOMAIN

NODE = """
import sys, time
from rclpy.node import Node
from eha_msgs_py.node_main import run_node

class Stuck(Node):
    def __init__(self):
        super().__init__("stuck")
        self.create_timer(0.1, self.forever if sys.argv[1] == "callback" else self.tick)
        print("started", flush=True)

    def tick(self):
        self.ticks = getattr(self, "ticks", 0) + 1
        if self.ticks == 1:
            print("in a callback", flush=True)

    def forever(self):
        print("in a callback", flush=True)
        while True:
            pass

    def destroy_node(self):
        if sys.argv[1] == "teardown":
            time.sleep(100)
        if sys.argv[1] == "dds":  # a hang inside rclpy, as Fast DDS's participant deletion
            import rclpy.node
            g = {"time": time}
            exec(compile("def hang():\\n    time.sleep(100)", rclpy.node.__file__, "exec"), g)
            g["hang"]()
        super().destroy_node()

sys.exit(run_node(Stuck, ["stuck"]))
"""


def run_stuck(where: str, sig, limit: float = 1.0) -> tuple[int, float, str]:
    env = {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN), "EHA_SHUTDOWN_LIMIT_S": str(limit)}
    p = subprocess.Popen([sys.executable, "-c", NODE, where], stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, env=env)
    try:
        assert p.stdout.readline().strip() == "started"
        assert p.stdout.readline().strip() == "in a callback"
        t0 = time.monotonic()
        p.send_signal(sig)
        code = p.wait(timeout=20)
        return code, time.monotonic() - t0, p.stdout.read()
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["Ctrl-C", "SIGTERM"])
def test_a_stop_ends_a_running_node_cleanly(sig):
    code, took, text = run_stuck("none", sig, limit=10.0)
    assert code == 0 and took < 5.0 and "Traceback" not in text  # (0.2 s here, alone)


@pytest.mark.parametrize("where", ["callback", "teardown"])
def test_a_node_stuck_after_a_stop_is_cut_off_with_its_stack(where):
    code, took, text = run_stuck(where, signal.SIGTERM)
    assert code == 1 and 1.0 <= took < 5.0
    stuck_in = "in forever" if where == "callback" else "in destroy_node"
    assert "Timeout" in text and stuck_in in text  # where it hung


def test_a_hang_inside_rclpy_after_the_nodes_own_teardown_exits_with_the_nodes_code():
    from eha_msgs_py.node_main import DDS_TEARDOWN_S

    code, took, text = run_stuck("dds", signal.SIGINT, limit=20.0)
    assert code == 0 and DDS_TEARDOWN_S <= took < DDS_TEARDOWN_S + 2.0, text
    assert "the DDS teardown did not end" in text and "node.py" in text
