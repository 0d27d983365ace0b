"""One progress line on stderr: redrawn in place on a terminal, every 10 % otherwise (logs)."""
from __future__ import annotations

import sys
import time
from typing import Optional, TextIO

BAR_WIDTH = 30


class ProgressLine:
    """``update(fraction, text)`` draws ``text [#####     ] tail``; ``finish()`` ends the line."""

    def __init__(self, stream: Optional[TextIO] = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty()
        self.start = time.monotonic()
        self._decile = -1

    @property
    def elapsed(self) -> float:
        """Wall seconds since the line was created."""
        return time.monotonic() - self.start

    def update(self, fraction: float, text: str, tail: str = '') -> None:
        frac = min(max(fraction, 0.0), 1.0)
        line = f"{text} [{'#' * int(frac * BAR_WIDTH):<{BAR_WIDTH}}] {tail}".rstrip()
        if self.tty:
            self.stream.write('\r' + line)
            self.stream.flush()
        elif int(frac * 10) > self._decile:
            self._decile = int(frac * 10)
            print(line, file=self.stream, flush=True)

    def finish(self) -> None:
        if self.tty:
            self.stream.write('\n')
            self.stream.flush()
