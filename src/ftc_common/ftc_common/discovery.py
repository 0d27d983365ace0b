"""Keeping a ROS graph on this machine, over UDP on the loopback interface, without shared memory.

Pure (no ROS import): it only reads and sets environment variables, which rcl and Fast DDS
read when a process creates its first participant.

``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` keeps discovery on this machine, but rmw_fastrtps
then replaces the participant's transports by its own, a shared-memory transport among them
(``FASTDDS_BUILTIN_TRANSPORTS`` no longer applies). A process killed while it writes (the
supervision tests, a user's ``kill -9``) leaves ``/dev/shm/fastrtps_*`` port segments behind;
seen here: the run's own CLI died of SIGSEGV reading from a killed node process. So the
stack's default is the range ``SYSTEM_DEFAULT`` with a Fast DDS profile of its own
(``config/fastdds_loopback.xml``: UDPv4 on 127.0.0.1 only), which keeps the graph as local as
LOCALHOST does (docs/ros-on-pip.md, trap 8). ``scripts/env.sh`` applies the same rule in the shell.
"""
from __future__ import annotations

import os
from collections.abc import MutableMapping
from pathlib import Path

RANGE_ENV = "ROS_AUTOMATIC_DISCOVERY_RANGE"
PROFILES_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
PROFILE_FILE = "fastdds_loopback.xml"


def loopback_profile() -> Path:
    """The installed profile (the package's share directory), else the source tree's."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            installed = Path(get_package_share_directory("ftc_common")) / "config" / PROFILE_FILE
            if installed.is_file():
                return installed
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    return Path(__file__).resolve().parents[1] / "config" / PROFILE_FILE


def _ours(profile: str | None) -> bool:
    """Whether FASTRTPS_DEFAULT_PROFILES_FILE is unset or this stack's profile (any checkout's)."""
    return not profile or Path(profile).name == PROFILE_FILE


def keep_local(environ: MutableMapping[str, str] | None = None) -> None:
    """Apply the stack's rule to ``environ`` (default: this process's): unless it names a Fast
    DDS profile of its own, the range LOCALHOST (the default when unset) becomes SYSTEM_DEFAULT
    with :func:`loopback_profile` (this graph on this machine, no shared memory), and any other
    range (e.g. SUBNET, to reach a vehicle on another host) drops the stack's profile. Idempotent."""
    env = os.environ if environ is None else environ
    profile = env.get(PROFILES_ENV)
    if not _ours(profile):
        return
    discovery_range = env.get(RANGE_ENV, "LOCALHOST").upper() or "LOCALHOST"
    if discovery_range == "LOCALHOST" or (discovery_range == "SYSTEM_DEFAULT" and profile):
        env[RANGE_ENV] = "SYSTEM_DEFAULT"
        env[PROFILES_ENV] = str(loopback_profile())
    else:
        env.pop(PROFILES_ENV, None)


def is_local(environ: MutableMapping[str, str] | None = None) -> bool:
    """Whether discovery in ``environ`` is limited to this machine: LOCALHOST (with shared
    memory, unless a profile of one's own says otherwise), or SYSTEM_DEFAULT with the stack's
    profile, present on disk."""
    env = os.environ if environ is None else environ
    discovery_range = env.get(RANGE_ENV, "").upper()
    if discovery_range == "LOCALHOST":
        return True
    profile = env.get(PROFILES_ENV, "")
    return discovery_range == "SYSTEM_DEFAULT" and bool(profile) and _ours(profile) \
        and Path(profile).is_file()


def force_local(environ: MutableMapping[str, str] | None = None) -> None:
    """Keep the graph on this machine, without shared memory where the profile is ours, whatever
    ``environ`` asked for (tests, the harness)."""
    env = os.environ if environ is None else environ
    if _ours(env.get(PROFILES_ENV)):
        env[RANGE_ENV] = "LOCALHOST"
        keep_local(env)
    elif not is_local(env):
        env[RANGE_ENV] = "LOCALHOST"
