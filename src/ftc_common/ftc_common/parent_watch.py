"""A node process that follows the ``scripts/ftc run`` process that started it (pure: no rclpy).

The launcher puts its pid in ``FTC_PARENT_PID``. :func:`follow_parent` asks Linux for SIGTERM
when that parent dies (PR_SET_PDEATHSIG) and says whether it is still there; :func:`watch_parent`
also checks twice a second (for where the signal is not available) and sends this process
SIGTERM, which rclpy turns into a clean shutdown. Call ``watch_parent`` after ``rclpy.init``.
"""
from __future__ import annotations

import os
import signal
import sys
import threading
import time


def parent_pid() -> int:
    """The pid in FTC_PARENT_PID (0: not started by the launcher)."""
    return int(os.environ.get("FTC_PARENT_PID", "0") or 0)


def follow_parent(name: str) -> bool:
    """Ask for SIGTERM on the parent's death; False (and one line on stderr) if it has gone."""
    parent = parent_pid()
    if parent and sys.platform.startswith("linux"):
        import ctypes
        try:
            ctypes.CDLL(None).prctl(1, signal.SIGTERM, 0, 0, 0)    # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if parent and os.getppid() != parent:
        print(f"{name}: the process that started it (pid {parent}) has gone; not starting",
              file=sys.stderr)
        return False
    return True


def watch_parent() -> None:
    """A daemon thread that sends this process SIGTERM once the parent pid has changed."""
    parent = parent_pid()
    if not parent:
        return

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()
