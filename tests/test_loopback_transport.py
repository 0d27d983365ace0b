"""The graph's participants use no shared memory (ftc_common.discovery, docs/ros-on-pip.md trap 8):
a process killed while it writes to a Fast DDS shared-memory segment leaves it behind, which
was seen to kill another participant (SIGSEGV). Checked on the process's own memory maps, so
other participants on the machine do not matter."""
from __future__ import annotations

import os
import subprocess
import sys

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
