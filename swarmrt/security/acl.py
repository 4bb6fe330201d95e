"""The router's access-control list, generated from the swarm config (``swarmrt deploy acl CONFIG``).

Default deny. Subjects are certificate common names (``cert_common_names``, see :mod:`.pki`): ``uav-00`` ...
for the agents, ``sim``, ``supervisor``, ``operator``. The router itself is not a subject: zenoh 1.10 applies
the ACL to the faces of remote sessions, never to the router's own session.

Measured with zenoh 1.10.2 (a router with mTLS and clients on loopback, one rule removed at a time):

* a publication needs ``put`` **ingress** for the publisher's subject and ``put`` **egress** for every
  subscriber's subject; a subscriber additionally needs ``declare_subscriber`` ingress (without it, or
  without the egress ``put``, it receives nothing);
* a *declared publisher* (``Bus.publisher``, i.e. every process here) also needs ``declare_subscriber``
  **egress** on its keys: a client sends only while it knows a matching subscriber, and the router tells it
  through that declaration. Without it exactly the first put of a declared publisher got through and every
  later one was never sent (5 puts: 1 delivered; ``session.put`` without a publisher: 5 of 5), and
  ``Publisher.wait_matching`` never returns true. The rule must cover the *subscriber's* key expression
  (the sim subscribes ``uav/*/cmd``, which a rule on ``uav/0/cmd`` does not include: measured, the agents'
  commands then never left them), so every subject may learn of every subscription in the swarm
  (``<prefix>/**``): that discloses which keys are read, not any data, and puts stay governed by ingress;
* a liveliness token needs ``liveliness_token`` ingress for its owner, and ``liveliness_token`` egress for
  whoever watches it; a watcher needs ``declare_liveliness_subscriber`` and ``liveliness_query`` ingress and
  ``reply`` egress (without the first two, or without the egress token, it sees no token at all);
* a denied put or token is dropped silently at the router: the sender gets no error.

So every role gets: ingress ``put`` on the keys it owns, egress ``declare_subscriber`` on the swarm's keys,
ingress ``liveliness_token`` on its own tokens, ingress ``declare_subscriber`` + egress ``put`` on what it
reads, and the liveliness-watching rules on ``alive/**``. Nothing else (``delete``, ``query``,
``declare_queryable``) is allowed to anyone.

Deviation from the issue's list, on purpose: the sim also puts ``control`` (its ``RunControl`` start/done)
and ``sim/report`` because that is the run protocol today (``sim/server.py``); the supervisor is granted
``control`` as well (reserved for a supervisor-ended run) although it does not publish it yet.
"""

from __future__ import annotations

from typing import Any

from bus_schemas import keys
from swarmrt.security.pki import agent_name

_LIVE_WATCH_IN = ["declare_liveliness_subscriber", "liveliness_query"]
_LIVE_WATCH_OUT = ["liveliness_token", "reply"]


def _p(swarm: str, *parts: str) -> str:
    return "/".join([keys.swarm_prefix(swarm), *parts])


def role_grants(swarm: str, n_uav: int) -> dict[str, dict[str, list[str]]]:
    """For every identity (CN): ``{"put": owned keys, "token": own liveliness keys, "read": subscribed}``.

    The keys are the ones the processes really use (``agents/process.py``, ``agents/sim_vehicle.py``,
    ``sim/server.py``, ``swarmrt/run/supervisor.py``); ``bus_schemas.keys`` spells them.
    """
    grants: dict[str, dict[str, list[str]]] = {}
    for i in range(n_uav):
        grants[agent_name(i)] = {
            "put": [
                keys.plan(swarm, i),
                keys.cmd(swarm, i),
                keys.status(swarm, i),
                keys.report(swarm, i),
                keys.config(swarm, f"uav{i}"),
                keys.time_ping(swarm, f"uav{i}"),
            ],
            "token": [
                keys.alive(swarm, "agent", f"uav{i}"),
                keys.alive(swarm, "ready", f"uav{i}"),
                keys.alive(swarm, "commanding", f"uav{i}"),
                _config_token(swarm, f"uav{i}"),
            ],
            "read": [
                keys.state(swarm, i),
                keys.all_plans(swarm),
                keys.control(swarm),
                keys.mode(swarm),
                keys.estop(swarm),
                keys.clock(swarm),
                keys.metrics(swarm),
                keys.config(swarm, "supervisor"),
                keys.time_pong(swarm, f"uav{i}"),
            ],
        }
    grants["sim"] = {
        "put": [
            keys.all_states(swarm),
            keys.clock(swarm),
            keys.control(swarm),
            keys.sim_report(swarm),
            keys.config(swarm, "sim"),
        ],
        "token": [keys.alive(swarm, "sim", "sim"), _config_token(swarm, "sim")],
        "read": [keys.all_cmds(swarm), keys.estop(swarm), keys.mode(swarm), keys.all_configs(swarm)],
    }
    grants["supervisor"] = {
        "put": [
            keys.metrics(swarm),
            keys.control(swarm),
            keys.config(swarm, "supervisor"),
            _p(swarm, "time", "pong", "*"),
        ],
        "token": [
            keys.alive(swarm, "supervisor", "supervisor"),
            keys.alive(swarm, "ready", "supervisor"),
            _config_token(swarm, "supervisor"),
        ],
        "read": [
            keys.all_states(swarm),
            keys.all_plans(swarm),
            keys.all_statuses(swarm),
            keys.all_reports(swarm),
            keys.control(swarm),
            keys.sim_report(swarm),
            keys.clock(swarm),
            keys.mode(swarm),
            keys.estop(swarm),
            keys.all_configs(swarm),
            keys.all_time_pings(swarm),
        ],
    }
    grants["operator"] = {
        "put": [keys.estop(swarm), keys.mode(swarm), keys.time_ping(swarm, "operator")],
        "token": [keys.alive(swarm, "operator", "operator")],
        "read": [
            keys.all_statuses(swarm),
            keys.metrics(swarm),
            keys.control(swarm),
            keys.all_configs(swarm),
            keys.time_pong(swarm, "operator"),
        ],
    }
    return grants


def _config_token(swarm: str, name: str) -> str:
    """``alive/config/<name>.$*``: ``name``'s config token, whatever its fingerprint (:mod:`swarmrt.configgate`
    refuses a drifted one with the keys named; an ACL pinned to one fingerprint would only hide it)."""
    return _p(swarm, "alive", "config", f"{name}.$*")


def _rule(rid: str, messages: list[str], flow: str, key_exprs: list[str]) -> dict[str, Any]:
    return {"id": rid, "messages": messages, "flows": [flow], "permission": "allow", "key_exprs": key_exprs}


def access_control(swarm: str, n_uav: int) -> dict[str, Any]:
    """The ``access_control`` block of the router's zenoh config (JSON-able dict), default deny."""
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    alive = _p(swarm, "alive", "**")
    for cn, g in role_grants(swarm, n_uav).items():
        own = [
            _rule(f"{cn}-put", ["put"], "ingress", g["put"]),
            _rule(f"{cn}-token", ["liveliness_token"], "ingress", g["token"]),
            _rule(f"{cn}-match", ["declare_subscriber"], "egress", [_p(swarm, "**")]),
            _rule(f"{cn}-sub", ["declare_subscriber"], "ingress", g["read"]),
            _rule(f"{cn}-rx", ["put"], "egress", g["read"]),
            _rule(f"{cn}-live-watch", _LIVE_WATCH_IN, "ingress", [alive]),
            _rule(f"{cn}-live-rx", _LIVE_WATCH_OUT, "egress", [alive]),
        ]
        rules += own
        subjects.append({"id": f"s-{cn}", "cert_common_names": [cn]})
        policies.append({"id": f"p-{cn}", "rules": [r["id"] for r in own], "subjects": [f"s-{cn}"]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def may_put(acl: dict[str, Any], cn: str, key: str) -> bool:
    """Whether ``acl`` lets identity ``cn`` put on the concrete ``key``: a reading of the generated ACL for
    tests and reviews (zenoh's matcher is the authority; this one knows ``*`` and a trailing ``**``)."""
    subj = {s["id"] for s in acl["subjects"] if cn in s.get("cert_common_names", [])}
    rule_ids = {r for p in acl["policies"] if subj & set(p["subjects"]) for r in p["rules"]}
    for r in acl["rules"]:
        if r["id"] in rule_ids and "put" in r["messages"] and "ingress" in r["flows"]:
            if any(_matches(ke, key) for ke in r["key_exprs"]):
                return r["permission"] == "allow"
    return acl["default_permission"] == "allow"


def _matches(expr: str, key: str) -> bool:
    e, k = expr.split("/"), key.split("/")
    if e and e[-1] == "**":
        return len(k) >= len(e) - 1 and all(a in ("*", b) for a, b in zip(e[:-1], k, strict=False))
    return len(e) == len(k) and all(a in ("*", b) for a, b in zip(e, k, strict=True))
