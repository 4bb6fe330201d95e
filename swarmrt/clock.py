"""Time in a swarmrt run.

The simulator is the time authority: every ``DroneState`` carries its tick time ``t`` (``t = k dt``) and
agents stamp their plans and commands with the time of the state they answer, so no control decision
reads a wall clock. In *lockstep* the sim advances t when every command of the tick is in, so a run is
reproducible on a loaded machine; in *realtime* it advances t with the wall clock, paced by :class:`Rate`.
Link-emulation delays are counted on the same clock (simulation time in lockstep). Wall clocks
(``time.monotonic``) are used only for timeouts and for measuring compute time.
"""

from __future__ import annotations

import time


def precise_wait(deadline_monotonic: float, spin_s: float = 0.0015) -> None:
    """Sleeps until ``time.monotonic() >= deadline``; the last ``spin_s`` are spent spinning."""
    while True:
        left = deadline_monotonic - time.monotonic()
        if left <= 0:
            return
        time.sleep(left - spin_s if left > spin_s else 0)


class Rate:
    """Fixed-rate loop pacing on the monotonic clock; counts overruns (a late tick starts at once)."""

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
