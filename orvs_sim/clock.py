"""Simulated time shared by the virtual CNC and the virtual sensor.

One clock per virtual bench. The virtual sensor is the clock's master: it
advances time frame by frame (as fast as it can generate frames in simulated
mode, paced to the wall clock with ``realtime=True``). Everything else on the
bench (the CNC's motion, homing, dwell) reads :meth:`SimClock.now_s` and waits
on :meth:`SimClock.wait_until`, so CNC and sensor agree on time whatever the
wall-clock speed. Times are seconds (float) since the bench was created.
"""

from __future__ import annotations

import threading
import time


class SimClock:
    """Monotonic simulated time in seconds, advanced by one master thread."""

    def __init__(self, realtime: bool = False) -> None:
        self.realtime = realtime
        self._t = 0.0
        self._cond = threading.Condition()
        self._wall0 = time.monotonic()
        self._closed = False

    def sync_wall(self) -> None:
        """Real-time mode: pace from now on (the master calls this when it starts,
        so start-up time is not caught up in a burst)."""
        with self._cond:
            self._wall0 = time.monotonic() - self._t

    def now_s(self) -> float:
        """Current simulated time [s]."""
        with self._cond:
            return self._t

    def advance_to(self, t_s: float) -> None:
        """Move time forward to ``t_s`` (never backward); in real-time mode first
        sleep until the wall clock has reached it."""
        if self.realtime:
            lag = t_s - (time.monotonic() - self._wall0)
            if lag > 0:
                time.sleep(lag)
        with self._cond:
            if t_s > self._t:
                self._t = t_s
                self._cond.notify_all()

    def wait_until(self, t_s: float, wall_timeout_s: float) -> bool:
        """Block until simulated time reaches ``t_s``; True if it did, False after
        ``wall_timeout_s`` of wall time (so callers can poll other events) or when
        the clock is closed."""
        deadline = time.monotonic() + wall_timeout_s
        with self._cond:
            while self._t < t_s and not self._closed:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
            return self._t >= t_s

    def close(self) -> None:
        """Wake every waiter for good (bench shutdown)."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
