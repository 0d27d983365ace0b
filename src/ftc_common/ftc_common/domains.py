"""ROS domain ids: which ones a participant on this machine uses, and holding one for a run.

Pure (no ROS import): it reads the kernel's table of bound UDP ports and takes ``flock``
locks. A Fast DDS participant of domain ``d`` binds UDP ports in 7400 + 250 * d ... + 249
(discovery and user traffic, multicast and unicast), so a domain with none of those ports
bound on this machine has no participant here. Two programs choosing at the same moment
would both see a domain free until the first one's participants bind their ports, so a
chooser also holds a lock file per domain (:class:`DomainLock`, under the system temp
directory) for its graph's lifetime, and skips domains another process holds.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

#: domain ids picked automatically: 1..100 (0 is everyone's default; above 100 the DDS
#: ports, 7400 + 250 * id + ..., run into Linux's ephemeral port range)
DOMAIN_IDS = range(1, 101)
#: domain ids a user may choose (Fast DDS on Linux: 0..101, ROS 2's documented range)
VALID_DOMAIN_IDS = range(0, 102)
_claimed: set[int] = set()      # domains of this process's open graphs (ftc_tools.ros_testing)


def domain_problem(domain: int) -> str | None:
    """Why ``domain`` cannot be used as a ROS domain id (one sentence), or None."""
    if domain not in VALID_DOMAIN_IDS:
        return (f"ROS domain {domain} is out of range: Fast DDS on Linux takes "
                f"{VALID_DOMAIN_IDS.start}..{VALID_DOMAIN_IDS.stop - 1}")
    return None


def ports_of(domain: int) -> range:
    """The UDP ports the participants of ``domain`` bind (7400 + 250 * domain ... + 249)."""
    base = 7400 + 250 * domain
    return range(base, base + 250)


def _bound_udp_ports() -> set[int] | None:
    """Local UDP ports bound on this machine (None where /proc/net/udp cannot be read)."""
    ports: set[int] = set()
    found = False
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        found = True
        for line in lines:
            local = line.split()[1]                      # "0100007F:1CE8"
            ports.add(int(local.rsplit(":", 1)[1], 16))
    return ports if found else None


bound_udp_ports = _bound_udp_ports


def domain_in_use(domain: int, ports: set[int] | None = None) -> bool:
    """True when a participant on this machine has a port of ``domain`` bound (False where
    the port table cannot be read)."""
    ports = _bound_udp_ports() if ports is None else ports
    span = ports_of(domain)
    return bool(ports) and any(p in span for p in ports)


def lock_path(domain: int) -> Path:
    """The lock file of ``domain`` (shared by every user of this machine's temp directory)."""
    return Path(tempfile.gettempdir()) / f"ftc-ros-domain-{domain}.lock"


class DomainLock:
    """An exclusive, non-blocking ``flock`` on :func:`lock_path` of a domain; released by
    :meth:`release`, or by the kernel when the holding process ends (however it ends)."""

    def __init__(self, domain: int) -> None:
        self.domain = domain
        self._fd: int | None = None

    def acquire(self) -> bool:
        """Take the lock; False when another process holds it (or it cannot be made)."""
        import fcntl
        if self._fd is not None:
            return True
        try:
            # read-only: flock needs no write access, so another user's file serves as well
            fd = os.open(lock_path(self.domain), os.O_RDONLY | os.O_CREAT | os.O_CLOEXEC, 0o666)
        except OSError:
            return False
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            return False
        self._fd = fd
        return True

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)      # closing the descriptor drops the flock
            self._fd = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def __enter__(self) -> "DomainLock":
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def locked_by_other(domain: int) -> bool:
    """True when another process holds ``domain``'s lock file (a run choosing it right now)."""
    probe = DomainLock(domain)
    if probe.acquire():
        probe.release()
        return False
    return lock_path(domain).exists()


def free_domain_id(start: int | None = None) -> int:
    """A ROS domain id of ``DOMAIN_IDS`` no participant on this machine uses (no UDP port of
    its range 7400 + 250 * id ... + 249 bound) and no other process holds the lock of,
    trying from one derived from the pid."""
    ids = list(DOMAIN_IDS)
    first = (os.getpid() if start is None else start) % len(ids)
    ports = _bound_udp_ports()
    for i in ids[first:] + ids[:first]:
        if i in _claimed or locked_by_other(i):
            continue
        if not domain_in_use(i, ports):
            return i
    raise RuntimeError(f"every ROS domain id in {DOMAIN_IDS.start}..{DOMAIN_IDS.stop - 1} has a "
                       "participant on this machine; close some ROS graphs and retry")


def hold_free_domain(start: int | None = None) -> DomainLock:
    """Choose a free domain (as :func:`free_domain_id`) and hold its lock: the returned lock,
    held, with the port check repeated after locking (a participant may have bound in between)."""
    ids = list(DOMAIN_IDS)
    first = (os.getpid() if start is None else start) % len(ids)
    ports = _bound_udp_ports()
    for i in ids[first:] + ids[:first]:
        if i in _claimed or domain_in_use(i, ports):
            continue
        lock = DomainLock(i)
        if not lock.acquire():
            continue
        if domain_in_use(i):
            lock.release()
            continue
        return lock
    raise RuntimeError(f"every ROS domain id in {DOMAIN_IDS.start}..{DOMAIN_IDS.stop - 1} has a "
                       "participant on this machine or is held by another run; close some ROS "
                       "graphs and retry")
