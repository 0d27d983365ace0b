"""The graph's participants use no shared memory (ftc_common.discovery, docs/ros-on-pip.md trap 8):
a process killed while it writes to a Fast DDS shared-memory segment leaves it behind, which
was seen to kill another participant (SIGSEGV). Checked on the process's own memory maps, so
other participants on the machine do not matter."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from ftc_common import discovery

CHILD = r"""
import sys, time
import rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("loopback_transport_check")
got = []
node.create_subscription(String, "/loopback_check", got.append, 10)
pub = node.create_publisher(String, "/loopback_check", 10)
deadline = time.monotonic() + 20.0
while not got and time.monotonic() < deadline:
    pub.publish(String(data="x"))
    rclpy.spin_once(node, timeout_sec=0.05)
maps = open("/proc/self/maps").read()
print(len(got), sum("/dev/shm/" in line and ("fastrtps" in line or "fast_datasharing" in line)
                   for line in maps.splitlines()))
"""


def run_child(env: dict[str, str]) -> tuple[int, int]:
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True,
                         timeout=60, check=True)
    received, shm_maps = out.stdout.split()
    return int(received), int(shm_maps)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_local_participant_maps_no_shared_memory_and_still_talks():
    env = dict(os.environ)
    discovery.force_local(env)
    received, shm_maps = run_child(env)
    assert received > 0                 # discovery and delivery work over loopback UDP
    assert shm_maps == 0


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_rmw_localhost_alone_would_map_shared_memory():
    # the reason for the profile: with the LOCALHOST range rmw_fastrtps adds its own shared-memory
    # transport (if this ever fails, the rmw stopped doing so and the profile may go)
    env = {k: v for k, v in os.environ.items() if k != discovery.PROFILES_ENV}
    env[discovery.RANGE_ENV] = "LOCALHOST"
    received, shm_maps = run_child(env)
    assert received > 0 and shm_maps > 0


ENV_SH = Path(__file__).resolve().parents[1] / "scripts" / "env.sh"


def sourced(**env: str) -> tuple[str, str]:
    """(range, profile) after ``source scripts/env.sh`` in a bash that starts with ``env``."""
    base = {k: v for k, v in os.environ.items() if k not in (discovery.RANGE_ENV, discovery.PROFILES_ENV)}
    out = subprocess.run(["bash", "-c", f'source "{ENV_SH}" && echo "${{ROS_AUTOMATIC_DISCOVERY_RANGE:-}}"'
                          ' && echo "${FASTRTPS_DEFAULT_PROFILES_FILE:-}"'],
                         env={**base, **env}, capture_output=True, text=True, timeout=60, check=True)
    discovery_range, profile = out.stdout.splitlines()[-2:]
    return discovery_range, profile


def test_env_sh_applies_the_same_rule_as_the_python():
    ours = str(ENV_SH.parents[1] / "src" / "ftc_common" / "config" / discovery.PROFILE_FILE)
    for start, expected in (({}, ("SYSTEM_DEFAULT", ours)),
                            ({discovery.RANGE_ENV: "LOCALHOST"}, ("SYSTEM_DEFAULT", ours)),
                            # sourced again (scripts/test from a sourced shell): the same
                            ({discovery.RANGE_ENV: "SYSTEM_DEFAULT", discovery.PROFILES_ENV: ours},
                             ("SYSTEM_DEFAULT", ours)),
                            # a vehicle on another host after sourcing: the profile goes
                            ({discovery.RANGE_ENV: "SUBNET", discovery.PROFILES_ENV: ours}, ("SUBNET", "")),
                            ({discovery.RANGE_ENV: "SUBNET"}, ("SUBNET", "")),
                            ({discovery.PROFILES_ENV: "/etc/mine.xml"}, ("", "/etc/mine.xml"))):
        assert sourced(**start) == expected, start
        python = dict(start)
        discovery.keep_local(python)
        # the Python rule gives the same range, and the same profile up to where it is found
        assert (python.get(discovery.RANGE_ENV, ""), Path(python.get(discovery.PROFILES_ENV, "")).name) == \
            (expected[0], Path(expected[1]).name), start
