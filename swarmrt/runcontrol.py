"""Which ``RunControl`` messages a process obeys: :func:`trusted_control`, one check shared by the agents
and the supervisor.

Anyone on the bus can publish on ``swarmrt/v1/<swarm>/control``; before this check a forged
``RunControl(done)`` ended a run early with exit 0. Today the check is by claimed identity: the sender
named in ``header.src`` (the sim's ``"sim"``) and the OS pid the sim announced in its ``start`` event.
That stops accidents and naive forgeries, not an attacker who copies both fields: authentication comes with
the next issue (identities on the bus), and :func:`trusted_control` is where it will verify the signer.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field

from bus_schemas import RunControl

log = logging.getLogger(__name__)
SIM_PID_ENV = "SWARMRT_SIM_PID"
"""Environment variable with the sim's pid, for a process started after the sim announced ``start``."""


@dataclass
class ControlSource:
    """Who may send ``RunControl``: ``srcs`` the allowed ``header.src`` values (the sim; the launcher and the
    supervisor once they send any), ``pid`` the sim's OS pid (None: not known yet; the first trusted
    ``start`` pins it). ``rejected`` counts the messages that failed :func:`trusted_control`."""

    srcs: tuple[str, ...] = ("sim",)
    pid: int | None = None
    rejected: int = 0
    reasons: list[str] = field(default_factory=list)  # the first few, for the logs and metrics

    @classmethod
    def from_env(cls) -> ControlSource:
        """``ControlSource`` with the pid from ``$SWARMRT_SIM_PID`` when the launcher set it."""
        raw = os.environ.get(SIM_PID_ENV, "")
        return cls(pid=int(raw) if raw.isdigit() else None)


def trusted_control(msg: RunControl, expected: ControlSource) -> bool:
    """Whether to obey ``msg``; a ``start`` that passes pins ``expected.pid``; a rejection is counted and
    logged (the first 5 as warnings, then every 100th).

    Rules: ``header.src`` must be one of ``expected.srcs``; once the sim's pid is known (its ``start``, or
    ``$SWARMRT_SIM_PID``), ``msg.pid`` must equal it. A ``done`` is accepted by source alone while the pid is
    unknown, so a process that missed ``start`` still ends with the run. Next issue (identities on the
    bus): this function verifies the message's signature against the sim's (or launcher's) public key
    instead of trusting the claimed ``src`` and ``pid``; its callers do not change.
    """
    why = None
    if msg.header.src not in expected.srcs:
        why = f"header.src {msg.header.src!r} is not {' or '.join(map(repr, expected.srcs))}"
    elif expected.pid is not None and msg.pid != expected.pid:
        why = f"pid {msg.pid} is not the sim's ({expected.pid})"
    if why is None:
        if msg.event == "start" and expected.pid is None:
            expected.pid = msg.pid
        return True
    expected.rejected += 1
    if len(expected.reasons) < 5:
        expected.reasons.append(f"{msg.event}: {why}")
    if expected.rejected <= 5 or expected.rejected % 100 == 0:
        log.warning(
            "ignoring RunControl(%s) k=%d: %s (%d rejected so far)", msg.event, msg.k, why, expected.rejected
        )
    return False
