"""ftc_common.ros_io.LogThrottle: a node's repeated events reach rclpy's (slow) logger at most
once per period, the others counted into the next line."""
from __future__ import annotations

from ftc_common.ros_io import LogThrottle


class Logger:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def error(self, message: str) -> None:
        self.lines.append(("error", message))

    def warning(self, message: str) -> None:
        self.lines.append(("warning", message))


def test_one_line_a_period_and_the_rest_counted():
    logger, now = Logger(), [100.0]
    log = LogThrottle(logger, period_s=1.0)
    log._clock = lambda: now[0]
    step = 1 / 64                                # exact in binary: no rounding at the edges
    for k in range(160):                         # 2.5 s of an event every 1/64 s
        log("warning", f"missed period {k}")
        now[0] += step
    assert [m.split(" (")[0] for _, m in logger.lines] == ["missed period 0", "missed period 64",
                                                         "missed period 128"]
    assert logger.lines[1][1].endswith("(63 more such lines left out in the last 1 s; /diagnostics has each)")
    assert log.suppressed == 31
    log._clock = lambda: 1e9
    log("error", "stale input")
    assert logger.lines[-1] == ("error", "stale input (31 more such lines left out in the last 1 s; "
                                         "/diagnostics has each)")
