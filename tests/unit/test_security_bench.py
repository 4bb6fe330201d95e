"""``swarmrt bench bus`` runs its ``swarmrt-tls`` transport (mTLS peers with a throw-away PKI) beside
``swarmrt`` and reports their ratio; no timing is asserted (benchmarks are commands, not timed tests)."""

from __future__ import annotations

import tempfile
from pathlib import Path

from swarmrt.bench.bus import TRANSPORTS, measure


def test_bench_bus_has_a_tls_transport_and_cleans_its_pki():
    assert {"swarmrt", "swarmrt-tls"} <= set(TRANSPORTS)
    before = set(Path(tempfile.gettempdir()).glob("swarmrt-bench-pki-*"))
    rep = measure(["swarmrt", "swarmrt-tls"], samples=20, max_samples=50, flood=200, rate=50.0)
    rows = {(r["name"], r["rate_hz"]): r for r in rep["transports"]}
    for name in ("swarmrt", "swarmrt-tls"):
        r = rows[(name, 50)]
        assert r["samples"] == 20 and r["lost"] == 0 and r["oneway_ms"]["median"] > 0
    assert rep["ratio_tls_vs_tcp_50hz"] > 0 and rep["targets"]["tls_met"] in (True, False)
    rounds = rep["tls_vs_tcp_rounds"]  # the paced phase in alternating rounds, both pairs open
    assert rounds["rounds"] == 10 and rounds["per_round"] == 2 and len(rounds["ratios"]) == 10, rounds
    assert set(Path(tempfile.gettempdir()).glob("swarmrt-bench-pki-*")) == before, (
        "the bench PKI was left behind"
    )
