"""Several nodes in one process, on one executor (what a ROS 2 component container does).
ROS glue (rclpy), no algorithm.

Each node stays a separate rclpy node with its own name, parameters and topics; only the
process is shared, and a stage output another node of the process reads is handed to it
directly (:mod:`ftc_common.local_delivery`), besides going to the middleware for the other
processes. ``scripts/ftc run``
groups the controller stages this way by default (``--processes grouped``)::

    python -m ftc_common.container_node --name controllers \\
        ftc_observer.observer_node:ObserverNode ftc_controller.smc_node:SmcNode \\
        --ros-args --params-file observer.yaml --params-file smc_controller.yaml

Every ``--params-file`` is keyed by node name (ROS's own parameter-file format), so each node
reads its own section. Started by the launcher (``FTC_PARENT_PID``), the process stops with
it, however it dies (:mod:`ftc_common.parent_watch`). A node that cannot be built (a bad
parameter) is named in one line, exit 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys


def load_class(target: str) -> type:
    """``package.module:Class`` -> the class (ValueError naming what is wrong)."""
    module_name, sep, cls_name = target.partition(":")
    if not sep or not module_name or not cls_name:
        raise ValueError(f"{target!r} is not MODULE:CLASS (e.g. ftc_controller.smc_node:SmcNode)")
    try:
        return getattr(importlib.import_module(module_name), cls_name)
    except (ImportError, AttributeError) as err:
        raise ValueError(f"cannot load {target}: {err}") from None


def main(args: list[str] | None = None) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.utilities import remove_ros_args

    from ftc_common import local_delivery
    from ftc_common.parent_watch import follow_parent, watch_parent
    from ftc_common.ros_io import make_executor, settle_heap

    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(prog="python -m ftc_common.container_node",
                                     description="Run several nodes in one process on one executor.")
    parser.add_argument("--name", default="container", help="name of the process in messages")
    parser.add_argument("nodes", nargs="+", metavar="MODULE:CLASS", help="node classes to run")
    opts = parser.parse_args(remove_ros_args(argv)[1:])
    try:
        classes = [load_class(target) for target in opts.nodes]
    except ValueError as err:
        print(f"{opts.name}: {err}", file=sys.stderr)
        return 2
    if not follow_parent(opts.name):
        return 1
    rclpy.init(args=argv)
    watch_parent()
    nodes = []
    executor = make_executor(None, "events")
    try:
        for cls in classes:
            try:
                nodes.append(cls())
            except ValueError as err:
                print(f"{opts.name}: {cls.__name__}: {err}", file=sys.stderr)
                return 2
            executor.add_node(nodes[-1])
        if local_delivery.enabled():
            local_delivery.link(nodes)      # stage -> stage messages stay in the process
        settle_heap()
        # bounded spins (see ros_io.make_executor): signals and the parent watch get through
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
