"""Source checks: ``header.src`` / ``uav`` must match the key (swarmrt.security.src) and a subscription made
with ``check=src_matches`` drops and counts the rest (two zenoh peers on loopback, in this process)."""

from __future__ import annotations

import time

import pytest

from bus_schemas import AgentStatus, Command, Header, RunControl, keys
from swarmrt.bus import Bus, loopback_config
from swarmrt.run.launch import free_ports
from swarmrt.security.src import expected_src, src_matches

SW = "s"


def _cmd(src: str, uav: int, k: int = 0) -> Command:
    return Command(header=Header(src=src, seq=k, stamp=0.0), uav=uav, k=k, t=0.0, force=(0.0, 0.0, 9.0),
                   status="ok", solve_ms=0.0)  # fmt: skip


def _ctrl(src: str) -> RunControl:
    return RunControl(header=Header(src=src, seq=0, stamp=0.0), event="done", k=0, t=0.0, pid=1)


@pytest.mark.parametrize(
    ("key", "msg", "ok"),
    [
        (keys.cmd(SW, 0), _cmd("uav0", 0), True),
        (keys.cmd(SW, 0), _cmd("uav1", 0), False),  # agent 1 speaking for UAV 0
        (keys.cmd(SW, 0), _cmd("uav0", 1), False),  # a command for UAV 1 on UAV 0's key
        (keys.cmd(SW, 1), _cmd("uav1", 0), False),
        (keys.control(SW), _ctrl("sim"), True),
        (keys.control(SW), _ctrl("supervisor"), True),
        (keys.control(SW), _ctrl("uav0"), False),
        (keys.clock(SW), _ctrl("supervisor"), False),
        (keys.estop(SW), _ctrl("anyone"), True),  # not checked here: the ACL decides who may put
    ],
)
def test_src_matches(key, msg, ok):
    assert src_matches(key, msg) is ok


def test_expected_src_per_key():
    assert expected_src(keys.state(SW, 4)) == (("sim",), 4)
    assert expected_src(keys.plan(SW, 2)) == (("uav2",), 2)
    assert expected_src(keys.metrics(SW)) == (("supervisor",), None)
    assert expected_src(keys.sim_report(SW)) == (("sim",), None)
    assert expected_src(keys.mode(SW)) is None


def test_subscription_drops_and_counts_mismatches():
    pa, pb = free_ports(2)
    with Bus(loopback_config(pa)) as a, Bus(loopback_config(pb, [pa])) as b:
        checked = b.subscribe(keys.all_cmds(SW), Command, capacity=64, check=src_matches)
        plain = b.subscribe(keys.all_cmds(SW), Command, capacity=64)
        status = b.subscribe(keys.all_statuses(SW), AgentStatus, capacity=8, check=src_matches)
        p0, p1 = a.publisher(keys.cmd(SW, 0), wait_matching=5.0), a.publisher(keys.cmd(SW, 1))
        p1.wait_matching(5.0)
        time.sleep(0.2)  # the first puts of fresh sessions can be lost (swarmrt.bus)
        for k in range(5):
            p0.put(_cmd("uav0", 0, k))  # good
            p0.put(_cmd("uav1", 0, k))  # forged src
            p1.put(_cmd("uav1", 0, k))  # UAV 0's command on UAV 1's key
        seen: list = []
        deadline = time.monotonic() + 5.0
        while len(seen) < 15 and time.monotonic() < deadline:
            plain.wait(0.1)
            seen += plain.drain()
        time.sleep(0.1)
        got = checked.drain()
        assert len(seen) == 15
        assert [(m.header.src, m.uav) for _, m, _ in got] == [("uav0", 0)] * 5
        assert checked.src_mismatch == 10 and status.src_mismatch == 0
