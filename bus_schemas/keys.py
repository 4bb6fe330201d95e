"""The only place Zenoh key expressions are spelled.

Layout (``<swarm>`` is a validated swarm id, ``<i>`` a UAV index)::

    swarmrt/v1/<swarm>/uav/<i>/state      DroneState      sim -> agent i, supervisor
    swarmrt/v1/<swarm>/uav/<i>/cmd        Command         agent i -> sim
    swarmrt/v1/<swarm>/uav/<i>/plan       PlanBroadcast   agent i -> neighbours, supervisor
    swarmrt/v1/<swarm>/uav/<i>/status     AgentStatus     agent i -> supervisor
    swarmrt/v1/<swarm>/uav/<i>/report     AgentReport     agent i -> supervisor/launcher (end of run)
    swarmrt/v1/<swarm>/clock              SimClock        sim -> all
    swarmrt/v1/<swarm>/control            RunControl      sim -> all (run start / done)
    swarmrt/v1/<swarm>/sim/report         SimReport       sim -> supervisor (end of run)
    swarmrt/v1/<swarm>/metrics            FormationMetrics supervisor -> all
    swarmrt/v1/<swarm>/mode               ModeRequest     supervisor -> agents
    swarmrt/v1/<swarm>/estop              EStop           anyone -> all
    swarmrt/v1/<swarm>/alive/<role>/<id>  liveliness token of a process (role: sim, agent, supervisor, ...)
    swarmrt/v1/<swarm>/alive/config/<name>.<hash>  token: process <name> loaded the config of fingerprint <hash>
    swarmrt/v1/<swarm>/config/<name>      ConfigDigest    a process's fingerprint + flattened config
    swarmrt/v1/<swarm>/time/ping/<name>   TimePing        process <name> -> supervisor (clock offset)
    swarmrt/v1/<swarm>/time/pong/<name>   TimePing        supervisor -> process <name>
    swarmrt/v1/<swarm>/bench/<channel>    benchmark traffic (swarmrt bench bus)

The version segment follows :data:`bus_schemas.base.SCHEMA_VERSION`, so incompatible schemas never meet.
"""

from __future__ import annotations

import re

from bus_schemas.base import SCHEMA_VERSION

ROOT = f"swarmrt/v{SCHEMA_VERSION}"
_ID_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}")
_UAV_KEY_RE = re.compile(rf"{re.escape(ROOT)}/([^/]+)/uav/(0|[1-9][0-9]*)/[^/]+")
_ALIVE_KEY_RE = re.compile(rf"{re.escape(ROOT)}/([^/]+)/alive/([^/]+)/([^/]+)")


def _check_id(value: str, what: str) -> str:
    if not isinstance(value, str) or not _ID_RE.fullmatch(value):
        raise ValueError(
            f"invalid {what} {value!r}: use 1-64 chars of letters, digits, '_', '-', '.', starting with a "
            f"letter or digit (no '/', '*', '$', '#', '?', spaces)"
        )
    return value


def _check_uav(uav: int) -> int:
    if isinstance(uav, bool) or not isinstance(uav, int) or uav < 0:
        raise ValueError(f"invalid uav index {uav!r}: must be an int >= 0")
    return uav


def swarm_prefix(swarm: str) -> str:
    """``swarmrt/v1/<swarm>``."""
    return f"{ROOT}/{_check_id(swarm, 'swarm id')}"


def _uav(swarm: str, uav: int, topic: str) -> str:
    return f"{swarm_prefix(swarm)}/uav/{_check_uav(uav)}/{topic}"


def state(swarm: str, uav: int) -> str:
    """Key of UAV ``uav``'s :class:`DroneState`."""
    return _uav(swarm, uav, "state")


def cmd(swarm: str, uav: int) -> str:
    """Key of UAV ``uav``'s :class:`Command`."""
    return _uav(swarm, uav, "cmd")


def plan(swarm: str, uav: int) -> str:
    """Key of UAV ``uav``'s :class:`PlanBroadcast`."""
    return _uav(swarm, uav, "plan")


def status(swarm: str, uav: int) -> str:
    """Key of UAV ``uav``'s :class:`AgentStatus`."""
    return _uav(swarm, uav, "status")


def report(swarm: str, uav: int) -> str:
    """Key of UAV ``uav``'s :class:`AgentReport`."""
    return _uav(swarm, uav, "report")


def control(swarm: str) -> str:
    """Key of :class:`RunControl` messages."""
    return f"{swarm_prefix(swarm)}/control"


def sim_report(swarm: str) -> str:
    """Key of the sim's :class:`SimReport` (its parts)."""
    return f"{swarm_prefix(swarm)}/sim/report"


def clock(swarm: str) -> str:
    """Key of the :class:`SimClock`."""
    return f"{swarm_prefix(swarm)}/clock"


def metrics(swarm: str) -> str:
    """Key of the :class:`FormationMetrics`."""
    return f"{swarm_prefix(swarm)}/metrics"


def mode(swarm: str) -> str:
    """Key of :class:`ModeRequest` messages."""
    return f"{swarm_prefix(swarm)}/mode"


def estop(swarm: str) -> str:
    """Key of :class:`EStop` messages."""
    return f"{swarm_prefix(swarm)}/estop"


def alive(swarm: str, role: str, id: str | int) -> str:
    """Liveliness token key of process ``id`` (str or UAV index) with ``role`` (``sim``, ``agent``, ...)."""
    ident = str(_check_uav(id)) if isinstance(id, int) else _check_id(id, "process id")
    return f"{swarm_prefix(swarm)}/alive/{_check_id(role, 'role')}/{ident}"


def config(swarm: str, name: str) -> str:
    """Key of process ``name``'s :class:`ConfigDigest` (``supervisor``, ``sim``, ``uav3``)."""
    return f"{swarm_prefix(swarm)}/config/{_check_id(name, 'process id')}"


def config_token(swarm: str, name: str, fingerprint: str) -> str:
    """Liveliness token of process ``name`` that loaded the config of ``fingerprint`` (hex digits)."""
    return alive(swarm, "config", f"{_check_id(name, 'process id')}.{_check_id(fingerprint, 'fingerprint')}")


def parse_config_token(key: str) -> tuple[str, str]:
    """``(name, fingerprint)`` of a :func:`config_token` key; ValueError otherwise."""
    role, ident = parse_alive(key)
    name, dot, fp = ident.rpartition(".")
    if role != "config" or not dot or not name or not fp:
        raise ValueError(f"not a config token of the form .../alive/config/<name>.<hash>: {key!r}")
    return name, fp


def time_ping(swarm: str, name: str) -> str:
    """Key of process ``name``'s :class:`TimePing` requests to the supervisor."""
    return f"{swarm_prefix(swarm)}/time/ping/{_check_id(name, 'process id')}"


def time_pong(swarm: str, name: str) -> str:
    """Key of the supervisor's :class:`TimePing` answers to process ``name``."""
    return f"{swarm_prefix(swarm)}/time/pong/{_check_id(name, 'process id')}"


def all_time_pings(swarm: str) -> str:
    """Pattern matching every process's :class:`TimePing` requests."""
    return f"{swarm_prefix(swarm)}/time/ping/*"


def bench(swarm: str, channel: str) -> str:
    """Key of benchmark channel ``channel`` (e.g. ``ping``, ``pong``)."""
    return f"{swarm_prefix(swarm)}/bench/{_check_id(channel, 'bench channel')}"


def all_states(swarm: str) -> str:
    """Pattern matching every UAV's state key."""
    return f"{swarm_prefix(swarm)}/uav/*/state"


def all_cmds(swarm: str) -> str:
    """Pattern matching every UAV's command key."""
    return f"{swarm_prefix(swarm)}/uav/*/cmd"


def all_plans(swarm: str) -> str:
    """Pattern matching every UAV's plan key."""
    return f"{swarm_prefix(swarm)}/uav/*/plan"


def all_statuses(swarm: str) -> str:
    """Pattern matching every UAV's status key."""
    return f"{swarm_prefix(swarm)}/uav/*/status"


def all_reports(swarm: str) -> str:
    """Pattern matching every UAV's report key."""
    return f"{swarm_prefix(swarm)}/uav/*/report"


def all_alive(swarm: str, role: str | None = None) -> str:
    """Pattern matching liveliness tokens of every process, or of one ``role``."""
    if role is None:
        return f"{swarm_prefix(swarm)}/alive/*/*"
    return f"{swarm_prefix(swarm)}/alive/{_check_id(role, 'role')}/*"


def all_configs(swarm: str) -> str:
    """Pattern matching every process's :class:`ConfigDigest` key."""
    return f"{swarm_prefix(swarm)}/config/*"


def everything(swarm: str) -> str:
    """Pattern matching every key of the swarm (recorders, debugging)."""
    return f"{swarm_prefix(swarm)}/**"


def parse_uav(key: str) -> int:
    """UAV index in a per-UAV key such as ``swarmrt/v1/s/uav/3/plan``; ValueError otherwise."""
    m = _UAV_KEY_RE.fullmatch(str(key))
    if m is None:
        raise ValueError(f"not a per-UAV key of the form {ROOT}/<swarm>/uav/<i>/<topic>: {key!r}")
    return int(m.group(2))


def parse_alive(key: str) -> tuple[str, str]:
    """``(role, id)`` of a liveliness key such as ``swarmrt/v1/s/alive/agent/3``; ValueError otherwise."""
    m = _ALIVE_KEY_RE.fullmatch(str(key))
    if m is None:
        raise ValueError(f"not a liveliness key of the form {ROOT}/<swarm>/alive/<role>/<id>: {key!r}")
    return m.group(2), m.group(3)
