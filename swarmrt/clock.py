"""Swarm clocks: every process reads time from one of these, never from ``time.time()`` directly.

* :class:`LockstepClock` — simulation time, advanced by the sim's tick messages (reproducible on a loaded
  machine: nothing depends on the wall clock except timeouts).
* :class:`WallClock` — realtime: swarm time is ``time.time() - epoch`` with an epoch shared by every
  process of the run (the launcher passes it). Across hosts this needs synchronised clocks (chrony/PTP).

``Rate`` paces a realtime loop with a short final spin for precision (``precise_wait``).
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Swarm time [s]."""
        ...


class LockstepClock:
    def __init__(self, t0: float = 0.0) -> None:
        self._t = float(t0)

    def now(self) -> float:
        return self._t

    def advance(self, t: float) -> None:
        """Set the time to ``t`` (never backwards)."""
        if t < self._t:
            raise ValueError(f"lockstep clock cannot go back from {self._t} to {t}")
        self._t = float(t)


class WallClock:
    def __init__(self, epoch: float | None = None) -> None:
        self.epoch = time.time() if epoch is None else float(epoch)

    def now(self) -> float:
        return time.time() - self.epoch


def precise_wait(deadline_monotonic: float, spin_s: float = 0.0015) -> None:
    """Sleeps until ``time.monotonic() >= deadline``; the last ``spin_s`` are spent spinning."""
    while True:
        left = deadline_monotonic - time.monotonic()
        if left <= 0:
            return
        time.sleep(left - spin_s if left > spin_s else 0)


class Rate:
    """Fixed-rate loop pacing on the monotonic clock; counts overruns."""

    def __init__(self, period_s: float) -> None:
        if period_s <= 0:
            raise ValueError(f"Rate period must be > 0, got {period_s}")
        self.period = period_s
        self._next = time.monotonic() + period_s
        self.overruns = 0

    def sleep(self) -> None:
        now = time.monotonic()
        if now > self._next:
            self.overruns += 1
            self._next = now + self.period
            return
        precise_wait(self._next)
        self._next += self.period
