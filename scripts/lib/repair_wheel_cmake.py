"""Repair build-machine paths baked into the ROS 2 wheels' exported CMake files.

The ``ros-jazzy-*`` wheels are built in a manylinux container, so their ``share/**/*.cmake``
files name that machine's Python headers and numpy include directory
(``/opt/python/cp3XX-cp3XX/...``). CMake's ``find_package`` for message generation then points
the compiler at directories that do not exist here. This rewrites both to this interpreter's
real paths (see docs/ros-on-pip.md, recipe step 4). Idempotent: a second run finds
nothing to change. Re-run after reinstalling any ros-* wheel (scripts/setup does).

Usage: python repair_wheel_cmake.py VENV
"""
from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

import numpy

PY_INCLUDE = re.compile(r"/opt/python/cp3\d+-cp3\d+t?/include/python3\.\d+t?")
NUMPY_INCLUDE = re.compile(
    r"/opt/python/cp3\d+-cp3\d+t?/lib/python3\.\d+t?/site-packages/numpy/(?:_core|core)/include")


def repair(prefix: Path) -> list[Path]:
    """Rewrite the baked paths in every ``*.cmake`` under ``prefix/share``; return the files changed."""
    py_include = sysconfig.get_paths()["include"]
    np_include = numpy.get_include()
    changed = []
    for path in sorted((prefix / "share").rglob("*.cmake")):
        text = path.read_text(errors="surrogateescape")
        # numpy first: its pattern contains the Python prefix that the other one would eat.
        new = NUMPY_INCLUDE.sub(np_include, text)
        new = PY_INCLUDE.sub(py_include, new)
        if new != text:
            path.write_text(new, errors="surrogateescape")
            changed.append(path)
    return changed


def main() -> int:
    if len(sys.argv) != 2:
        print(__doc__.strip().splitlines()[-1], file=sys.stderr)
        return 2
    changed = repair(Path(sys.argv[1]))
    print(f"repaired baked build paths in {len(changed)} wheel CMake file(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
