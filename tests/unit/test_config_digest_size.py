"""Every shipped config's ConfigDigest decodes: the flattened config is the longest string on the wire (a 4096-byte
string cap once made every digest undecodable, and the config gate refused every process)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bus_schemas import MAX_STR_BYTES, ConfigDigest, Header, pack, unpack
from swarmrt.config import load_config
from swarmrt.fingerprint import fingerprint, flatten

CONFIGS = sorted(Path("deploy/configs").glob("*.yaml"))


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_digest_of_every_shipped_config_round_trips(path: Path) -> None:
    flat = flatten(load_config(path))
    text = json.dumps(flat, sort_keys=True)
    assert len(text.encode()) < MAX_STR_BYTES // 4, "the flattened config is near the wire's string cap"
    msg = ConfigDigest(
        header=Header(src="uav0", seq=0, stamp=1.0), name="uav0", fingerprint=fingerprint(flat), flat=text
    )
    assert unpack(pack(msg), ConfigDigest) == msg


def test_a_string_over_the_cap_is_refused_by_the_decoder() -> None:
    from bus_schemas import DecodeError

    msg = ConfigDigest(header=Header(src="uav0", seq=0, stamp=1.0), name="uav0", fingerprint="f", flat="{}")
    raw = pack(msg).replace(
        b"\xa2{}", b"\xda" + (MAX_STR_BYTES + 1).to_bytes(2, "big") + b"x" * (MAX_STR_BYTES + 1)
    )
    with pytest.raises(DecodeError):
        unpack(raw, ConfigDigest)
