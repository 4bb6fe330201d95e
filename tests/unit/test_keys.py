"""Key expression builders, patterns, parsers and id validation."""

from __future__ import annotations

import re

import pytest

from bus_schemas import keys


def _matches(pattern: str, key: str) -> bool:
    """Tiny key-expression matcher for ``*`` (one chunk) patterns, enough for these tests."""
    rx = "/".join("[^/]+" if c == "*" else re.escape(c) for c in pattern.split("/"))
    return re.fullmatch(rx, key) is not None


def test_builders() -> None:
    assert keys.state("s1", 3) == "swarmrt/v1/s1/uav/3/state"
    assert keys.cmd("s1", 0) == "swarmrt/v1/s1/uav/0/cmd"
    assert keys.plan("s1", 12) == "swarmrt/v1/s1/uav/12/plan"
    assert keys.status("s1", 2) == "swarmrt/v1/s1/uav/2/status"
    assert keys.report("s1", 2) == "swarmrt/v1/s1/uav/2/report"
    assert keys.control("s1") == "swarmrt/v1/s1/control"
    assert keys.clock("s1") == "swarmrt/v1/s1/clock"
    assert keys.metrics("s1") == "swarmrt/v1/s1/metrics"
    assert keys.mode("s1") == "swarmrt/v1/s1/mode"
    assert keys.estop("s1") == "swarmrt/v1/s1/estop"
    assert keys.alive("s1", "agent", 3) == "swarmrt/v1/s1/alive/agent/3"
    assert keys.alive("s1", "sim", "main") == "swarmrt/v1/s1/alive/sim/main"
    assert keys.bench("s1", "ping") == "swarmrt/v1/s1/bench/ping"


def test_patterns_match_their_builders_only() -> None:
    pairs = [
        (keys.all_states, keys.state),
        (keys.all_cmds, keys.cmd),
        (keys.all_plans, keys.plan),
        (keys.all_statuses, keys.status),
        (keys.all_reports, keys.report),
    ]
    for pattern_fn, key_fn in pairs:
        pat = pattern_fn("lab")
        assert "*" in pat
        assert all(_matches(pat, key_fn("lab", i)) for i in (0, 7, 42))
        others = [f("lab", 1) for _, f in pairs if f is not key_fn]
        assert not any(_matches(pat, k) for k in others)
        assert not _matches(pat, key_fn("other", 1))
    assert keys.all_plans("lab") == "swarmrt/v1/lab/uav/*/plan"
    assert _matches(keys.all_alive("lab"), keys.alive("lab", "agent", 1))
    assert _matches(keys.all_alive("lab", "agent"), keys.alive("lab", "agent", 1))
    assert not _matches(keys.all_alive("lab", "agent"), keys.alive("lab", "sim", "0"))
    assert keys.everything("lab") == "swarmrt/v1/lab/**"


def test_parse() -> None:
    for fn in (keys.state, keys.cmd, keys.plan, keys.status, keys.report):
        assert keys.parse_uav(fn("s", 17)) == 17
    assert keys.parse_alive(keys.alive("s", "agent", 4)) == ("agent", "4")
    for bad in [
        "swarmrt/v1/s/clock",
        "swarmrt/v1/s/uav/x/plan",
        "swarmrt/v1/s/uav/01/plan",
        "swarmrt/v2/s/uav/1/plan",
        "swarmrt/v1/s/uav/1",
        "other/v1/s/uav/1/plan",
        "swarmrt/v1/s/uav/-1/plan",
        "swarmrt/v1/s/uav/1/plan/extra",
    ]:
        with pytest.raises(ValueError):
            keys.parse_uav(bad)
    with pytest.raises(ValueError):
        keys.parse_alive(keys.state("s", 1))


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "$x", "a#", "a?b", "a b", "-lead", "x" * 65, "**"])
def test_bad_swarm_id(bad: str) -> None:
    with pytest.raises(ValueError, match="swarm id"):
        keys.state(bad, 1)
    with pytest.raises(ValueError, match="swarm id"):
        keys.all_plans(bad)


def test_bad_uav_and_role() -> None:
    for uav in (-1, True, 1.0, "1"):
        with pytest.raises(ValueError, match="uav"):
            keys.plan("s", uav)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="role"):
        keys.alive("s", "a/b", 1)
    with pytest.raises(ValueError, match="process id"):
        keys.alive("s", "agent", "*")
    assert keys.state("Lab-2_x.y", 0) == "swarmrt/v1/Lab-2_x.y/uav/0/state"
