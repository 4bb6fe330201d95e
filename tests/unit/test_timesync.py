"""The NTP-style clock exchange (swarmrt.timesync): the arithmetic, and real exchanges over zenoh on loopback
between two sessions, one with its wall clock shifted."""

from __future__ import annotations

import logging
import time

import pytest

from swarmrt.bus import Bus, loopback_config
from swarmrt.run.launch import free_ports
from swarmrt.timesync import TimeProbe, TimeServer, best, clock_section, correct_link_latency, offset_rtt


def test_offset_and_round_trip():
    # their clock is 9.95 s ahead: we send at 10.0 (ours, 19.95 theirs), it arrives at 20.1 (theirs), leaves at
    # 20.2 (10.25 ours), back at 10.4 (ours): 0.15 s each leg
    off, rtt = offset_rtt(10.0, 20.1, 20.2, 10.4)
    assert off == pytest.approx(9.95) and rtt == pytest.approx(0.3)
    assert best([(1.0, 0.3), (2.0, 0.1), (3.0, 0.2)]) == (2.0, 0.1) and best([]) is None


@pytest.mark.parametrize("skew_s", [0.0, 0.25, -0.04])
def test_probe_measures_a_shifted_clock_over_the_bus(skew_s, caplog):
    a, b = free_ports(2)
    with Bus(loopback_config(a)) as ref, Bus(loopback_config(b, [a])) as other:
        server = TimeServer(ref, "ts")
        probe = TimeProbe(other, "ts", "uav0", period_s=0.05, clock=lambda: time.time() + skew_s)
        try:
            deadline = time.monotonic() + 10
            while len(probe.samples) < 5 and time.monotonic() < deadline:
                time.sleep(0.05)
            est = probe.estimate()
        finally:
            probe.close()
            server.close()
    assert est is not None and len(probe.samples) >= 5 and server.answered >= 5
    off_ms, rtt_ms = est
    assert abs(off_ms - (-skew_s * 1e3)) <= max(rtt_ms / 2, 0.5), est  # theirs minus ours
    warned = any("above 5 ms" in r.getMessage() for r in caplog.records if r.levelno == logging.WARNING)
    assert warned == (abs(skew_s) * 1e3 > 5)


def test_metrics_section_and_its_warning(caplog):
    class St:
        def __init__(self, off):
            self.clock_offset_ms, self.clock_rtt_ms = off, 0.4

    warned: set[int] = set()
    sec = clock_section({0: St(0.3), 1: St(-12.0), 2: St(None)}, warned)
    assert sec["per_uav"] == {
        "uav0": {"offset_ms": 0.3, "rtt_ms": 0.4},
        "uav1": {"offset_ms": -12.0, "rtt_ms": 0.4},
    }
    assert sec["worst_abs_offset_ms"] == 12.0 and warned == {1}
    assert "uav1's host clock is -12.0 ms off" in caplog.text
    caplog.clear()
    clock_section({1: St(-12.0)}, warned)
    assert "uav1" not in caplog.text  # once, not at every checkpoint


def test_link_latency_is_put_on_the_supervisor_clock():
    """A plan 1->0 leaves uav1 at its clock's 100.000 s and arrives at uav0's 100.012 s: raw 12 ms. uav1's
    clock is 5 ms behind the supervisor's (offset +5), uav0's 3 ms ahead (offset -3): on the supervisor's
    clock it left at 100.005 and arrived at 100.009, so the link took 4 ms = 12 + (-3) - 5."""

    class St:
        def __init__(self, off, rtt=0.4):
            self.clock_offset_ms, self.clock_rtt_ms = off, rtt

    def raw():
        return {"median": 12.0, "p99": 20.0, "clock_corrected": False, "clock_correction_ms": None}

    links = {"1->0": {"real_latency_ms": raw()}, "2->0": {"real_latency_ms": raw()}}
    correct_link_latency(links, {0: St(-3.0), 1: St(5.0), 2: St(None)})
    assert links["1->0"]["real_latency_ms"] == pytest.approx({
        "median": 4.0, "p99": 12.0, "raw_median": 12.0, "raw_p99": 20.0, "clock_corrected": True,
        "clock_correction_ms": -8.0, "clock_error_ms": 0.4,
    })  # fmt: skip
    assert links["2->0"]["real_latency_ms"] == raw()  # uav2 measured no offset yet: left raw
