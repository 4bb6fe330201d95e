"""The config fingerprint (swarmrt.fingerprint), its token keys, the source rule and the ACL grants for it."""

from __future__ import annotations

import pytest

from bus_schemas import ConfigDigest, Header, keys
from swarmrt.config import load_config
from swarmrt.configgate import mismatch_message, tokens_by_name
from swarmrt.fingerprint import PER_PROCESS, config_fingerprint, describe, differences, flatten
from swarmrt.security.acl import access_control, may_put
from swarmrt.security.src import src_matches

CFG = "deploy/configs/lab_wifi.yaml"


def test_same_config_same_fingerprint_and_one_key_changes_it():
    a, b = load_config(CFG), load_config(CFG)
    assert config_fingerprint(a) == config_fingerprint(b)
    c = load_config(CFG, ["nmpc.d_min=0.3"])
    assert config_fingerprint(c) != config_fingerprint(a)
    assert differences(flatten(c), flatten(a)) == ["nmpc.d_min"]
    assert describe(flatten(c), flatten(a), "uav1") == "nmpc.d_min (uav1 0.3, supervisor 0.5)"


@pytest.mark.parametrize(
    "override",
    ["bus.zenoh_config=/etc/x.json5", "bus.base_port=9000", "security.pki_dir=/tmp/p", "agent.torch_threads=4",
     "supervisor.live_port=8765", "vehicle.url=/dev/ttyACM0,921600"],
)  # fmt: skip
def test_per_process_keys_are_not_part_of_it(override):
    assert config_fingerprint(load_config(CFG, [override])) == config_fingerprint(load_config(CFG))
    assert not any(k.startswith(p) for k in flatten(load_config(CFG)) for p in PER_PROCESS)


def test_integral_floats_are_canonical_and_new_entries_differ():
    a = load_config(None, ["scenario.params.d_ref=1"])
    b = load_config(None, ["scenario.params.d_ref=1.0"])
    assert config_fingerprint(a) == config_fingerprint(b)
    c = load_config(None, ["agent.residual_per_uav={0: {model: hold}}"])
    diff = differences(flatten(c), flatten(load_config(None)))
    assert diff == [
        "agent.residual_per_uav",
        "agent.residual_per_uav.0.ckpt",
        "agent.residual_per_uav.0.model",
    ]


def test_token_keys_round_trip_and_only_config_tokens_count():
    k = keys.config_token("lab", "uav3", "0123456789abcdef")
    assert k == "swarmrt/v1/lab/alive/config/uav3.0123456789abcdef"
    assert keys.parse_config_token(k) == ("uav3", "0123456789abcdef")
    with pytest.raises(ValueError):
        keys.parse_config_token(keys.alive("lab", "agent", "uav3"))
    live = {k, keys.alive("lab", "ready", "uav3"), keys.config_token("lab", "supervisor", "ffff")}
    assert tokens_by_name(live) == {"uav3": {"0123456789abcdef"}, "supervisor": {"ffff"}}


def test_digest_source_must_match_its_key():
    d = ConfigDigest(header=Header(src="uav1", seq=0, stamp=0.0), name="uav1", fingerprint="ab", flat="{}")
    assert src_matches(keys.config("lab", "uav1"), d)
    assert not src_matches(keys.config("lab", "supervisor"), d)  # uav1 speaking for the reference
    forged = d.model_copy(update={"name": "supervisor"})
    assert not src_matches(keys.config("lab", "uav1"), forged)


def test_acl_lets_each_process_put_only_its_own_digest():
    acl = access_control("lab", 3)
    assert may_put(acl, "supervisor", keys.config("lab", "supervisor"))
    assert may_put(acl, "uav-01", keys.config("lab", "uav1"))
    assert not may_put(acl, "uav-01", keys.config("lab", "supervisor"))
    assert not may_put(acl, "operator", keys.config("lab", "supervisor"))
    tokens = {r["id"]: r["key_exprs"] for r in acl["rules"]}["uav-01-token"]
    assert "swarmrt/v1/lab/alive/config/uav1.$*" in tokens


def test_mismatch_message_without_the_other_digest_says_where_the_keys_are():
    msg = mismatch_message("uav1", "aa", "bb", None, {"x": "1"})
    assert (
        "uav1's config (fingerprint aa) differs from the supervisor's (bb)" in msg
        and "its log names the keys" in msg
    )
    assert "keys cannot be named here" in mismatch_message("uav1", "aa", "bb", {"x": "1"}, None)
