"""Pure algorithm modules must not import rclpy, directly or through what they import.

Glue modules are recognised by name (``*_node``, ``ros_io``, ``recorder``, ``replay``, ``cli``,
``launch*``, ``bag*``, ``graph``, ``testing`` (the public test harness, ``ros_testing``, and
its re-export)); every other module under src/<pkg>/<pkg>/ must import
without pulling rclpy into the interpreter, so offline tools can use it without ROS.
"""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
#: module names that are ROS glue by design (nodes, among them ftc_common.container_node and
#: ftc_tools.check_interface_node, launch, bags, the CLI, the public test harness)
GLUE = re.compile(r"(node|nodes|ros|ros_io|launch\w*|bag\w*|recorder|replay|cli|graph|testing)$")


def pure_modules() -> list[str]:
    mods = []
    for pkg in sorted(p for p in SRC.iterdir() if (p / "package.xml").exists()):
        for path in sorted((pkg / pkg.name).rglob("*.py")):
            rel = path.relative_to(pkg).with_suffix("")
            if rel.name == "__init__":
                rel = rel.parent
            if not GLUE.search(rel.name) and "test" not in rel.parts:
                mods.append(".".join(rel.parts))
    return mods


def test_pure_modules_do_not_import_rclpy():
    mods = pure_modules()
    assert "ftc_common.wheels" in mods and "vehicle_sim.faults" in mods
    # One interpreter imports them in turn: the module after whose import rclpy first shows up
    # is the one that pulled it in (imports only accumulate).
    probe = (
        "import importlib, sys\n"
        f"for m in {mods!r}:\n"
        "    importlib.import_module(m)\n"
        "    if 'rclpy' in sys.modules:\n"
        "        print(m); sys.exit(1)\n"
    )
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, f"imports rclpy: {result.stdout.strip()} {result.stderr[-2000:]}"


def test_glue_rule_recognises_a_node_module():
    # Guard against the rule silently exempting everything.
    assert GLUE.search("simulator_node") and GLUE.search("ros_io") and GLUE.search("container_node")
    assert not GLUE.search("plant") and not GLUE.search("observer")
