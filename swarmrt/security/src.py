"""Source checks: does a message's ``header.src`` (and its ``uav`` field) match the key it came on?

The router's ACL (:mod:`.acl`) decides who may *put* on a key; this check is the receivers' second line:
a message whose claimed sender disagrees with its key is dropped and counted (``src_mismatch_dropped``),
never raised. It is applied by :class:`swarmrt.bus.Subscription` when a subscription is made with
``check=src_matches``. Without TLS/ACL it still stops a confused or replayed sender from speaking for
another UAV on the wrong key (e.g. ``Command(uav=0)`` sent on ``uav/1/cmd``, or a plan of ``uav1`` on
``uav/0/plan``); with the ACL, forging both key and ``src`` needs the other identity's private key.

Rules (``<i>`` the UAV index in the key):

=======================================  ==========================================
key                                      accepted ``header.src`` (and ``uav``)
=======================================  ==========================================
``uav/<i>/cmd|plan|status|report``       ``uav<i>``, and ``msg.uav == i`` if it has one
``uav/<i>/state``                        ``sim``, and ``msg.uav == i``
``clock``, ``control``, ``sim/report``   ``sim`` (``control`` also ``supervisor``, ``launcher``)
``metrics``                              ``supervisor``
``config/<name>``                        ``<name>``, and ``msg.name == <name>``
``time/ping|pong/<name>``                ``<name>`` (a ping); ``supervisor`` (a pong)
anything else (``mode``, ``estop``...)   not checked here (the ACL says who may put)
=======================================  ==========================================
"""

from __future__ import annotations

from typing import Any

from bus_schemas import keys

_AGENT_TOPICS = ("cmd", "plan", "status", "report")
_BY_TOPIC = {
    "clock": ("sim",),
    "control": ("sim", "supervisor", "launcher"),
    "sim/report": ("sim",),
    "metrics": ("supervisor",),
}


def expected_src(key: str) -> tuple[tuple[str, ...], int | None] | None:
    """``(allowed srcs, uav index or None)`` for ``key``; None when the key is not checked."""
    try:
        uav = keys.parse_uav(key)
    except ValueError:
        uav = None
    if uav is not None:
        topic = key.rsplit("/", 1)[-1]
        if topic in _AGENT_TOPICS:
            return (f"uav{uav}",), uav
        if topic == "state":
            return ("sim",), uav
        return None
    parts = key.split("/")
    if len(parts) == 5 and parts[3] == "config":
        return (parts[4],), None
    if len(parts) == 6 and parts[3] == "time":
        return ((parts[5],) if parts[4] == "ping" else ("supervisor",)), None
    for topic, srcs in _BY_TOPIC.items():
        if "/".join(parts[3:]) == topic:
            return srcs, None
    return None


def src_matches(key: str, msg: Any) -> bool:
    """Whether ``msg`` (a decoded bus message) may have come on ``key`` (rules in the module docstring)."""
    want = expected_src(key)
    if want is None:
        return True
    srcs, uav = want
    if msg.header.src not in srcs:
        return False
    if getattr(msg, "name", None) is not None and "/config/" in key and msg.name not in srcs:
        return False
    return uav is None or getattr(msg, "uav", uav) == uav
