"""`main` of every EHA node: init with the command line's --ros-args, spin, clean shutdown."""

from __future__ import annotations

import sys

import rclpy
from rclpy.executors import ExternalShutdownException

from eha_sim.params import ParameterError


def run_node(factory, args=None) -> int:
    """Create the node, spin until Ctrl-C or SIGTERM, then shut down cleanly.

    A node that cannot start (a bad parameter) prints why and exits with status 2.
    """
    rclpy.init(args=args if args is not None else sys.argv)
    try:
        node = factory()
    except (ParameterError, ValueError, KeyError) as exc:
        print(f"cannot start: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
