"""Zenoh configs for a secure run: the router's (TLS listener, mTLS, ACL) and one client config per process.

Every process of ``swarmrt run`` with ``security.enabled`` is a zenoh client of one router (the only
listener), so the router sees every link and its ACL applies to every message. The configs are plain zenoh
1.10 JSON (JSON5 is a superset), written atomically to ``<run>/zenoh/<name>.json5`` and given to each child as
``--zenoh-config`` (:class:`swarmrt.bus.BusConfig` then adds only its real-time queue settings).

TLS keys (zenoh 1.10 ``transport.link.tls``): ``root_ca_certificate`` (the swarm CA: a client that lacks it
falls back to the Web PKI roots and refuses our router with ``UnknownCA``), ``listen_certificate`` /
``listen_private_key`` (router), ``connect_certificate`` / ``connect_private_key`` (client), ``enable_mtls``
(the router demands and verifies a client certificate against the CA). ``verify_name_on_connect`` stays at its
default (true): the client checks the router's certificate against the host of its endpoint, hence the
router's SANs (:mod:`.pki`).

The router's log (``RUST_LOG``, see :func:`router_env`) is the only place zenoh reports refusals, so the counts
in ``metrics.json`` (:func:`count_router_log`) come from it.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from swarmrt.fileio import atomic_write_text
from swarmrt.security.acl import access_control
from swarmrt.security.pki import agent_name, ensure

LEASE_MS = 1000
"""Transport lease [ms] of every secure session, as ``deploy/zenoh/router.json5`` (a gone peer in ~1 s)."""
ACL_LOG = "zenoh::net::routing::interceptor::access_control"


def identities(n_uav: int) -> dict[str, str]:
    """Every identity (CN -> role) a run of ``n_uav`` UAVs needs (and one operator for the console)."""
    out = {"router": "router", "sim": "sim", "supervisor": "supervisor", "operator": "operator"}
    out.update({agent_name(i): "agent" for i in range(n_uav)})
    return out


def child_identity(child: str) -> str:
    """The CN a launcher child uses: ``agent3`` -> ``uav-03``, ``sim`` -> ``sim``, ..."""
    if child.startswith("agent") and child[5:].isdigit():
        return agent_name(int(child[5:]))
    return child


def _tls(pki_dir: Path, name: str, side: str) -> dict[str, Any]:
    d = Path(pki_dir).resolve()
    return {
        "root_ca_certificate": str(d / "ca.pem"),
        "enable_mtls": True,
        f"{side}_certificate": str(d / f"{name}.pem"),
        f"{side}_private_key": str(d / f"{name}.key"),
    }


CLIENT_RETRY = {"period_init_ms": 250, "period_max_ms": 250, "period_increase_factor": 1}
"""How a client re-dials its router after losing it: every 250 ms (zenoh's default: 1 s doubling to 4 s).
Measured in the lab of ``tests/integration/test_lab_netns.py``: a router restart that took 1.8 s on the busy
box left the drones 3.0 s without it (the redial at +1 s failed, the next came at +3 s); doubling from 250 ms
(redials at +0.25, 0.75, 1.75 s) still left 1.75 s and 16 % of the plans lost for a 1.6 s restart. At a
constant 250 ms a drone is back within 250 ms of its router's return, for one TCP connect a quarter second
while the router is down."""


def _common(mode: str) -> dict[str, Any]:
    return {
        "mode": mode,
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }


def router_config(swarm: str, n_uav: int, pki_dir: Path, listen: str) -> dict[str, Any]:
    """Zenoh config of the router: listens only on ``listen`` (a ``tls/`` endpoint), mTLS, default-deny ACL."""
    cfg = _common("router")
    cfg["listen"] = {"endpoints": [listen], "exit_on_failure": True}
    cfg["connect"] = {"endpoints": []}
    cfg["transport"] = {"link": {"tls": _tls(pki_dir, "router", "listen"), "tx": {"lease": LEASE_MS}}}
    cfg["access_control"] = access_control(swarm, n_uav)
    return cfg


def client_config(pki_dir: Path, name: str, connect: str) -> dict[str, Any]:
    """Zenoh config of identity ``name``: a client of the router at ``connect`` with its own certificate."""
    cfg = _common("client")
    cfg["listen"] = {"endpoints": []}
    cfg["connect"] = {"endpoints": [connect], "retry": dict(CLIENT_RETRY)}
    cfg["transport"] = {"link": {"tls": _tls(pki_dir, name, "connect"), "tx": {"lease": LEASE_MS}}}
    return cfg


def client_config_files(ca: str, cert: str, key: str, connect: str) -> dict[str, Any]:
    """Zenoh config of a client of the router at ``connect`` with explicit certificate paths (a drone's
    entry in the per-drone file, :mod:`swarmrt.config.drones`)."""
    cfg = _common("client")
    cfg["listen"] = {"endpoints": []}
    cfg["connect"] = {"endpoints": [connect], "retry": dict(CLIENT_RETRY)}
    tls = {
        "root_ca_certificate": str(Path(ca).resolve()),
        "enable_mtls": True,
        "connect_certificate": str(Path(cert).resolve()),
        "connect_private_key": str(Path(key).resolve()),
    }
    cfg["transport"] = {"link": {"tls": tls, "tx": {"lease": LEASE_MS}}}
    return cfg


def write_config(path: Path, cfg: dict[str, Any]) -> Path:
    """Write a zenoh config as JSON (valid JSON5) atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(cfg, indent=2) + "\n")
    return path


def router_env(count_denied: bool) -> dict[str, str]:
    """Environment of the router process: zenoh's log filter. WARN everywhere shows the refused TLS handshakes
    (``zenoh_link_tls``); with ``count_denied`` the ACL's trace lines are on too (a line for a put's ingress and
    one per subscriber it goes out to: 5.2 MB of log for the 30 s 3-UAV ``local_secure.yaml`` run, so it is a
    switch)."""
    spec = "warn" + (f",{ACL_LOG}=trace" if count_denied else "")
    return {"RUST_LOG": spec}


_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_REFUSED = re.compile(r"\b(WARN|ERROR)\b.*zenoh_link_tls")
_DECISION = re.compile(r"is unauthorized to (.+?) \(ingress\) on ")


def count_router_log(text: str) -> tuple[int, int]:
    """``(refused_links, denied_messages)`` from the router's log.

    ``refused_links``: TLS links the router refused (a WARN/ERROR of ``zenoh_link_tls``: no or an untrusted
    client certificate, ``UnknownCA``, ``BadSignature``, ...); one per attempt, and a client retries, so it
    counts attempts, not distinct outsiders. ``denied_messages``: messages from an authenticated client that the
    ACL dropped at ingress (puts, deletes, liveliness tokens, declarations). zenoh 1.10 logs, at trace, one
    decision line per message, except when it computes a key's permissions for its cache: then it lists every
    action for that key in a block (after ``caching permissions for``) that is not a message, and the message
    itself follows as ``Using cached result: ...``. The block lines are skipped.
    """
    refused = denied = 0
    in_block = False
    for raw in text.splitlines():
        line = _ANSI.sub("", raw)
        if _REFUSED.search(line):
            refused += 1
            continue
        if "access_control" not in line:
            continue
        if "caching permissions for" in line:
            in_block = True
            continue
        if in_block and "Using cached result" not in line:
            if "Declare Liveliness Subscriber (" in line:  # the last action of a block
                in_block = False
            continue
        in_block = False
        if _DECISION.search(line):
            denied += 1
    return refused, denied


class SecureRun:
    """What the launcher needs for a secure run in folder ``out``: the PKI (made when missing, see
    :func:`swarmrt.security.pki.ensure`) and one zenoh config per process in ``out/zenoh/``.

    ``files`` maps a launcher child name (``router``, ``supervisor``, ``sim``, ``agent<i>``) to its config.
    """

    def __init__(self, swarm: str, n_uav: int, pki_dir: str | Path | None, listen: str, out: Path) -> None:
        self.pki_dir = Path(pki_dir) if pki_dir else Path(out) / "pki"
        ensure(self.pki_dir, identities(n_uav))
        self.listen = listen
        connect = listen  # clients on this host reach the router where it listens
        folder = Path(out) / "zenoh"
        self.files = {
            "router": write_config(folder / "router.json5", router_config(swarm, n_uav, self.pki_dir, listen))
        }
        for child in ["supervisor", "sim", *(f"agent{i}" for i in range(n_uav))]:
            cfg = client_config(self.pki_dir, child_identity(child), connect)
            self.files[child] = write_config(folder / f"{child}.json5", cfg)


def peer_config(pki_dir: Path, name: str, listen: list[str], connect: list[str]) -> dict[str, Any]:
    """Zenoh config of a *peer* ``name`` over mTLS, without a router (``swarmrt bench bus``'s ``swarmrt-tls``:
    the TLS cost alone). A peer is both server and client of its links, so it carries both certificate pairs;
    one that others reach on ``tls/127.0.0.1`` needs that SAN (``pki.issue(..., sans=("127.0.0.1",))``)."""
    cfg = _common("peer")
    cfg["listen"] = {"endpoints": list(listen)}
    cfg["connect"] = {"endpoints": list(connect)}
    tls = {**_tls(pki_dir, name, "listen"), **_tls(pki_dir, name, "connect")}
    cfg["transport"] = {"link": {"tls": tls}}
    return cfg
