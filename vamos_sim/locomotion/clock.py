"""Training time that a pause cannot inflate: wall time less the gaps when the process was stopped.

A daemon thread ticks every ``tick_s``; a tick that arrives more than ``gap_s`` late means the
process got no CPU for that long (SIGSTOP / SIGCONT during someone's benchmark, or a suspended
machine), and the gap is booked as paused. Process CPU time (all threads) is recorded beside.
"""

from __future__ import annotations

import threading
import time


class ActiveClock:
    """``active_s`` = wall seconds since ``start`` minus detected pauses (plus ``offset_s``)."""

    def __init__(self, *, offset_s: float = 0.0, tick_s: float = 0.25, gap_s: float = 3.0) -> None:
        self.offset_s = float(offset_s)
        self.tick_s = float(tick_s)
        self.gap_s = float(gap_s)
        self.paused_s = 0.0
        self._t0 = time.monotonic()
        self._cpu0 = time.process_time()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="vamos-clock", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(self.tick_s):
            now = time.monotonic()
            late = now - last - self.tick_s
            if late > self.gap_s:
                self.paused_s += late
            last = now

    @property
    def wall_s(self) -> float:
        """Wall seconds since this clock started."""
        return time.monotonic() - self._t0

    @property
    def active_s(self) -> float:
        """Wall seconds less pauses, plus the offset carried over from earlier runs."""
        return self.offset_s + self.wall_s - self.paused_s

    @property
    def cpu_s(self) -> float:
        """Process CPU seconds (all threads) since this clock started."""
        return time.process_time() - self._cpu0

    def close(self) -> None:
        """Stop the ticking thread."""
        self._stop.set()
