"""Progress on stderr for long runs.

Only the display reads the wall clock (to throttle itself and to show the speed); the model
never does. Quiet for the first second so short runs and tests print nothing; then one
updating line on a terminal, or a plain line every 10 % when stderr is a file or a pipe.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    def __init__(self, label: str, *, unit: str = "s", stream: TextIO | None = None,
                 quiet_s: float = 1.0, every_s: float = 0.25, enabled: bool = True):
        self.label = label
        self.unit = unit
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.quiet_s = quiet_s
        self.every_s = every_s
        self.enabled = enabled
        self.t0 = time.monotonic()
        self._last = -1.0
        self._last_decile = -1
        self._shown = False

    def update(self, done: float, total: float) -> None:
        """`done` of `total` (simulated seconds for a run, frames for a view)."""
        if not self.enabled:
            return
        now = time.monotonic()
        wall = now - self.t0
        if wall < self.quiet_s:
            return
        frac = done / total if total else 1.0
        speed = f", {done / wall:.0f} {self.unit}/s wall" if wall > 0 else ""
        text = f"{self.label}: {done:.6g}/{total:.6g} {self.unit} ({100 * frac:.0f} %{speed})"
        if self.tty:
            if now - self._last < self.every_s and done < total:
                return
            self.stream.write("\r" + text + "\033[K")
        else:
            decile = int(frac * 10)
            if decile == self._last_decile:
                return
            self._last_decile = decile
            self.stream.write(text + "\n")
        self.stream.flush()
        self._last = now
        self._shown = True

    __call__ = update

    def done(self) -> None:
        if self._shown and self.tty:
            self.stream.write("\n")
            self.stream.flush()
