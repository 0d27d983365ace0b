"""The public test harness under its documented name: :mod:`ftc_tools.ros_testing` (ROS glue:
it starts a graph's nodes in-process) re-exported, so ``from ftc_tools.testing import
start_graph`` keeps working. The pytest plugin (entry point ``ftc``) is ros_testing itself."""
from __future__ import annotations

from ftc_tools.ros_testing import *  # noqa: F401,F403
from ftc_tools.ros_testing import __all__  # noqa: F401
