"""launcher.node_environment: what every node process of a run inherits."""
from __future__ import annotations

import subprocess
import sys

from ftc_tools.launcher import PARENT_PID_ENV, RUN_ID_ENV, node_environment


def test_marks_the_run_and_its_parent():
    env = node_environment("run-7")
    assert env[RUN_ID_ENV] == "run-7" and env[PARENT_PID_ENV].isdigit()


def test_a_node_that_crashes_in_c_writes_its_python_stack():
    # a SIGSEGV in the middleware kills a node without a Python traceback; the fault handler
    # puts the Python line into the node's log, whose tail the run's failure message quotes
    crash = "import ctypes\ndef in_the_node():\n    ctypes.string_at(0)\nin_the_node()\n"
    out = subprocess.run([sys.executable, "-c", crash], env=node_environment("run-7"),
                         capture_output=True, text=True, timeout=60)
    assert out.returncode < 0
    assert "Segmentation fault" in out.stderr and "in_the_node" in out.stderr
