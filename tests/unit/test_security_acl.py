"""swarmrt.security: the ACL generated from a swarm config, the zenoh configs, the router-log counts, the
``security:`` config section and ``swarmrt deploy acl``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import zenoh

from bus_schemas import keys
from swarmrt.cli import main
from swarmrt.config import ConfigError, load_config
from swarmrt.security.acl import access_control, may_put
from swarmrt.security.tls import (
    SecureRun,
    child_identity,
    client_config,
    count_router_log,
    identities,
    router_config,
)

ROOT = Path(__file__).resolve().parents[2]
SECURE = ROOT / "deploy" / "configs" / "local_secure.yaml"
SW = "s"
ALL_KEYS = [
    *(getattr(keys, t)(SW, i) for t in ("plan", "cmd", "status", "report", "state") for i in range(3)),
    *(getattr(keys, t)(SW) for t in ("clock", "control", "sim_report", "metrics", "mode", "estop")),
]


def _allowed(cn: str) -> set[str]:
    acl = access_control(SW, 3)
    return {k for k in ALL_KEYS if may_put(acl, cn, k)}


def test_agent_may_put_only_its_own_keys():
    assert _allowed("uav-01") == {keys.plan(SW, 1), keys.cmd(SW, 1), keys.status(SW, 1), keys.report(SW, 1)}


def test_sim_supervisor_operator_outsider():
    assert _allowed("sim") == {*(keys.state(SW, i) for i in range(3)), keys.clock(SW), keys.control(SW),
                               keys.sim_report(SW)}  # fmt: skip
    assert _allowed("supervisor") == {keys.metrics(SW), keys.control(SW)}
    assert _allowed("operator") == {keys.estop(SW), keys.mode(SW)}
    assert _allowed("uav-09") == set() and _allowed("router") == set()  # not in a 3-UAV swarm / no subject


def test_acl_shape_is_what_zenoh_expects():
    acl = access_control(SW, 2)
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    ids = [r["id"] for r in acl["rules"]]
    assert len(ids) == len(set(ids))
    for p in acl["policies"]:
        assert set(p["rules"]) <= set(ids)
    cns = {cn for s in acl["subjects"] for cn in s["cert_common_names"]}
    assert cns == {"uav-00", "uav-01", "sim", "supervisor", "operator"}
    for r in acl["rules"]:
        assert r["permission"] == "allow" and r["flows"] in (["ingress"], ["egress"])
        assert all(k.startswith("swarmrt/v1/s/") for k in r["key_exprs"])
    tokens = {k for r in acl["rules"] if r["messages"] == ["liveliness_token"] and r["flows"] == ["ingress"]
              for k in r["key_exprs"]}  # fmt: skip
    assert keys.alive(SW, "agent", "uav1") in tokens and keys.alive(SW, "sim", "sim") in tokens
    assert keys.alive(SW, "agent", "uav5") not in tokens


def test_router_and_client_configs_are_valid_zenoh(tmp_path):
    rc = router_config(SW, 3, tmp_path, "tls/127.0.0.1:7448")
    assert rc["transport"]["link"]["tls"]["enable_mtls"] is True
    assert rc["listen"]["endpoints"] == ["tls/127.0.0.1:7448"]
    zenoh.Config.from_json5(json.dumps(rc))  # zenoh parses the whole thing, ACL included
    cc = client_config(tmp_path, "uav-00", "tls/127.0.0.1:7448")
    assert cc["mode"] == "client" and cc["listen"]["endpoints"] == []
    assert cc["transport"]["link"]["tls"]["connect_certificate"].endswith("uav-00.pem")
    zenoh.Config.from_json5(json.dumps(cc))


def test_secure_run_makes_pki_and_one_config_per_child(tmp_path):
    sr = SecureRun(SW, 2, None, "tls/127.0.0.1:7448", tmp_path)
    assert sr.pki_dir == tmp_path / "pki"
    assert set(sr.files) == {"router", "supervisor", "sim", "agent0", "agent1"}
    for name in identities(2):
        assert (sr.pki_dir / f"{name}.pem").is_file()
    a1 = json.loads(sr.files["agent1"].read_text())
    assert a1["transport"]["link"]["tls"]["connect_private_key"].endswith("uav-01.key")
    assert child_identity("agent12") == "uav-12" and child_identity("sim") == "sim"


LOG = """\
\x1b[2m2026\x1b[0m  WARN acc-0 zenoh_link_tls::unicast: peer sent no certificates. Hint: increase the system open file limit.
2026  WARN acc-0 zenoh_link_tls::unicast: invalid peer certificate: BadSignature. Hint: ...
2026 TRACE rx-0 zenoh::net::routing::interceptor::access_control: ACL (ingress): caching permissions for `s/alive/agent/uav0` ...
2026 TRACE rx-0 zenoh::net::routing::interceptor::access_control: z on Interface(lo)+CertCommonName(uav-01) is unauthorized to Query (ingress) on s/alive/agent/uav0
2026 TRACE rx-0 zenoh::net::routing::interceptor::access_control: z on Interface(lo)+CertCommonName(uav-01) is unauthorized to Put (ingress) on s/alive/agent/uav0
2026 TRACE rx-0 zenoh::net::routing::interceptor::access_control: z on Interface(lo)+CertCommonName(uav-01) is unauthorized to Declare Liveliness Subscriber (ingress) on s/alive/agent/uav0
2026 TRACE rx-0 zenoh::net::routing::interceptor::access_control: Using cached result: z is unauthorized to Liveliness Token (ingress) on s/alive/agent/uav0
2026 TRACE rx-0 zenoh::net::routing::interceptor::access_control: z on Interface(lo)+CertCommonName(uav-01) is unauthorized to Put (ingress) on s/uav/0/cmd
2026 TRACE rx-0 zenoh::net::routing::interceptor: Msg intercepted!
2026 TRACE rx-0 zenoh::net::routing::interceptor::access_control: z on Interface(lo)+CertCommonName(uav-01) is authorized to Put (ingress) on s/uav/1/cmd
2026 TRACE rx-0 zenoh::net::routing::interceptor::access_control: z on Interface(lo)+CertCommonName(sim) is unauthorized to Put (egress) on s/uav/1/cmd
2026  WARN zenoh::net::runtime::orchestrator: Unable to connect to any of [Single(tls/127.0.0.1:1)]
"""


def test_router_log_counts_refusals_and_denials_not_cache_blocks():
    # 2 TLS refusals; denied: the cached token decision and the cmd put (the cache block and egress are not)
    assert count_router_log(LOG) == (2, 2)
    assert count_router_log("") == (0, 0)


def test_local_secure_config_and_bad_security_keys():
    cfg = load_config(SECURE)
    assert cfg.security.enabled and cfg.security.router_listen == "tls/127.0.0.1:7448"
    cfg = load_config(SECURE, ["security.router_listen=tls/127.0.0.1:9000", "security.pki_dir=/tmp/x"])
    assert cfg.security.pki_dir == "/tmp/x"
    with pytest.raises(ConfigError, match="security.router_listen"):
        load_config(SECURE, ["security.router_listen=tcp/127.0.0.1:7448"])
    with pytest.raises(ConfigError, match="security.pki"):
        load_config(SECURE, ["security.pki=/tmp/x"])
    assert load_config(None).security.enabled is False


def test_cli_deploy_acl(tmp_path, capsys):
    assert main(["deploy", "acl", str(SECURE)]) == 0
    acl = json.loads(capsys.readouterr().out)
    assert acl == access_control("local", 3)
    out = tmp_path / "router.json5"
    assert (
        main(["deploy", "acl", str(SECURE), "--router", "--pki-dir", "/etc/swarmrt/pki", "--out", str(out)])
        == 0
    )
    rc = json.loads(out.read_text())
    assert rc["access_control"] == acl and rc["transport"]["link"]["tls"]["root_ca_certificate"].endswith(
        "ca.pem"
    )
    assert main(["deploy", "acl", str(SECURE), "--set", "security.nope=1"]) == 2
