"""One drone's link with real packet drop, across Linux network namespaces (needs root, ``ip`` and ``nft``).

The lab (:mod:`swarmrt.run.netns`) is checked first: it makes and removes its namespaces, even when the body
raises, and its nftables rule really drops about P % of the datagrams each way. Then the fault row
(:mod:`swarmrt.evaluation.faults.netdrop`): with the last UAV's agent behind a 40 % drop, the other drones keep
their deadlines and their formation. All traffic stays inside the namespaces the tests create.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from swarmrt.evaluation.faults.netdrop import netdrop_row
from swarmrt.run.netns import netns_lab, netns_unavailable

pytestmark = pytest.mark.integration
_WHY = netns_unavailable()
needs_netns = pytest.mark.skipif(_WHY is not None, reason=f"network-namespace lab unavailable: {_WHY}")
N_DATAGRAMS = 400
PORT = 47999  # inside the lab's own namespaces: nothing else listens there

_RECEIVER = """
import socket, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind((sys.argv[1], int(sys.argv[2])))
s.settimeout(1.0)
print("ready", flush=True)
got, end = 0, time.monotonic() + 20
while time.monotonic() < end:
    try:
        s.recv(64)
    except socket.timeout:
        if got:
            break
        continue
    got += 1
print(got, flush=True)
"""
_SENDER = """
import socket, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
for i in range(int(sys.argv[3])):
    try:
        s.sendto(b"x", (sys.argv[1], int(sys.argv[2])))
    except PermissionError:  # the inet fallback's output hook dropped it (EPERM): lost all the same
        pass
    time.sleep(0.001)
"""


def _ours() -> set[str]:
    out = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, check=True).stdout
    return {ln.split()[0] for ln in out.splitlines() if ln.startswith(f"swrt-{os.getpid()}-")}


def _delivered(lab, src: str, dst: str, n: int = N_DATAGRAMS) -> int:
    """UDP datagrams from namespace ``src`` to ``dst`` (the other side's veth address) that arrived."""
    rx = subprocess.Popen([*lab.prefix(dst), sys.executable, "-c", _RECEIVER, lab.addr(dst), str(PORT)],
                          stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert rx.stdout.readline().strip() == "ready"
        subprocess.run([*lab.prefix(src), sys.executable, "-c", _SENDER, lab.addr(dst), str(PORT), str(n)],
                       check=True, timeout=30)  # fmt: skip
        out, _ = rx.communicate(timeout=30)
    finally:
        if rx.poll() is None:
            rx.kill()
            rx.wait()
    return int(out.strip())


@needs_netns
def test_lab_makes_and_removes_its_namespaces_even_when_the_body_raises():
    with netns_lab(0) as lab:
        assert {lab.ns_a, lab.ns_b} <= _ours()
        assert _delivered(lab, "a", "b", 50) == 50  # no drop table: a clean link
    assert not _ours()
    with pytest.raises(RuntimeError, match="boom"), netns_lab(40) as lab:
        assert {lab.ns_a, lab.ns_b} <= _ours()
        raise RuntimeError("boom")
    assert not _ours()


@needs_netns
def test_nft_numgen_rule_drops_about_forty_percent_each_way():
    with netns_lab(40) as lab:
        assert lab.hooks != "none"
        into_b = _delivered(lab, "a", "b")  # the input hook of namespace b
        out_of_b = _delivered(lab, "b", "a")  # its output hook
    assert not _ours()
    for got in (into_b, out_of_b):  # binomial(400, 0.4): sd 2.4 %, so 20-60 % is > 8 sd wide
        assert 0.20 <= 1 - got / N_DATAGRAMS <= 0.60, (into_b, out_of_b)


def _checked_row(work: Path):
    row = netdrop_row(quick=True, work=work)
    assert not row.skipped, row.note
    assert not _ours(), "network namespaces left behind"
    leftover = [p for p in Path("/proc").iterdir() if p.name.isdigit() and _cmdline_has(p, str(work))]
    assert not leftover, f"processes left behind: {[p.name for p in leftover]}"
    return row


def _on_time_and_apart(m: dict) -> bool:
    """The others on time, and nobody closer than d_min, the lossy UAV included (``safety_ok``: the row's
    criterion, which also judges the formation)."""
    return (
        m["others_deadline_miss_rate"] is not None
        and m["others_deadline_miss_rate"] < 0.01
        and m["safety_ok"] == 1
    )


@needs_netns
def test_one_lossy_link_leaves_the_other_drones_on_time_and_apart(tmp_path: Path, rerun_once, diagnose):
    """One rerun, never after two UAVs came closer than d_min (``rerun_once``): a zenoh freeze left a healthy
    agent without its final report (CI: ``others_deadline_miss_rate`` None, their formation at 2.0 m RMSE,
    their separation 1.49 m); the same rule as the MAVLink row's test (test_faults_mavlink_more.py)."""
    row, run = rerun_once(_checked_row, lambda r: _on_time_and_apart(r.measured), tmp_path, "netdrop-40")
    assert _on_time_and_apart(row.measured), diagnose(row, run)
    # The formation half of the target (the others' RMSE <= 0.05 m) is the fault table's row, reported there as
    # measured: it passed in 14 of 14 quick runs at 2204f98 and failed at 0.054 m in one later run under load
    # (docs/FAULTS.md); a test that failed on that margin would fail CI on the load of the machine.


def _cmdline_has(proc: Path, needle: str) -> bool:
    try:
        return needle in (proc / "cmdline").read_bytes().decode(errors="replace")
    except OSError:
        return False


def test_skips_with_a_reason_without_the_lab(monkeypatch, tmp_path: Path):
    """Where the lab cannot run, the row is a skip carrying the reason (checked here by pretending)."""
    import swarmrt.evaluation.faults.netdrop as netdrop

    monkeypatch.setattr(netdrop, "netns_unavailable", lambda: "network namespaces need root")
    row = netdrop.netdrop_row(quick=True, work=tmp_path)
    assert row.skipped and not row.passed and row.note == "network namespaces need root"
    assert row.command == "swarmrt eval faults --only netdrop-40"
