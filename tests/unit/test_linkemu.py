"""Seeded link emulation: determinism, loss statistics, Gilbert-Elliott bursts, delay, config lookup."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from swarmrt.linkemu import GilbertElliott, LinkConfig, LinkEmulator, LinkSpec, LinkTable

DT = 0.02  # 50 Hz offer period [s]


def _run(
    spec: LinkSpec, n: int, seed: int = 1, src: str = "uav0", dst: str = "uav1", kind: str = "PlanBroadcast"
) -> tuple[LinkEmulator[int], list[int]]:
    """Offer ``n`` items at 50 Hz, releasing each tick, then flush; returns (emulator, delivered items)."""
    link: LinkEmulator[int] = LinkEmulator(spec, seed, src, dst, kind)
    out: list[int] = []
    for i in range(n):
        t = i * DT
        link.offer(i, t_sent=t, t_now=t)
        out += link.release(t)
    out += link.release(math.inf)
    return link, out


def _drop_mask(delivered: list[int], n: int) -> np.ndarray:
    mask = np.ones(n, dtype=bool)
    mask[delivered] = False
    return mask


def _mean_burst(mask: np.ndarray) -> float:
    """Mean length of runs of consecutive drops."""
    runs, cur = [], 0
    for d in mask:
        if d:
            cur += 1
        elif cur:
            runs.append(cur)
            cur = 0
    if cur:
        runs.append(cur)
    return float(np.mean(runs)) if runs else 0.0


def test_same_seed_same_sequence_other_seed_or_link_differs() -> None:
    spec = LinkSpec(delay_ms=30, jitter_ms=10, loss=0.3)
    a = _run(spec, 500, seed=7)
    b = _run(spec, 500, seed=7)
    assert a[1] == b[1] and a[0].stats.latency_s == b[0].stats.latency_s
    assert _run(spec, 500, seed=8)[1] != a[1]
    assert _run(spec, 500, seed=7, dst="uav2")[1] != a[1]
    assert _run(spec, 500, seed=7, kind="DroneState")[1] != a[1]


def test_bernoulli_loss_within_binomial_tolerance() -> None:
    n, p = 5000, 0.2
    link, out = _run(LinkSpec(loss=p), n)
    st = link.stats
    assert st.sent == n and st.delivered == len(out) and st.dropped_injected + st.delivered == n
    assert abs(st.dropped_injected - n * p) < 4 * math.sqrt(n * p * (1 - p))
    assert out == sorted(out)


def test_gilbert_elliott_is_burstier_than_bernoulli_at_equal_loss() -> None:
    n = 20000
    ge = GilbertElliott(p_good_to_bad=0.05, p_bad_to_good=0.25, loss_good=0.0, loss_bad=0.8)
    link_ge, out_ge = _run(LinkSpec(ge=ge), n)
    _, out_b = _run(LinkSpec(loss=ge.mean_loss), n)
    frac_ge = link_ge.stats.dropped_injected / n
    assert abs(frac_ge - ge.mean_loss) < 0.03
    burst_ge = _mean_burst(_drop_mask(out_ge, n))
    burst_b = _mean_burst(_drop_mask(out_b, n))
    assert burst_ge > 1.5 * burst_b


def test_delay_shifts_release_exactly() -> None:
    link: LinkEmulator[str] = LinkEmulator(LinkSpec(delay_ms=100), 0, "a", "b", "X")
    link.offer("m0", t_sent=1.0, t_now=1.001)
    link.offer("m1", t_sent=1.02, t_now=1.021)
    assert link.release(1.099) == [] and link.pending == 2
    assert link.release(1.1) == ["m0"]
    assert link.release(1.1199) == []
    assert link.release(1.12) == ["m1"]
    assert link.stats.latency_s == pytest.approx([0.1, 0.1])
    # a message that already took longer than the emulated delay is due at once
    link.offer("late", t_sent=2.0, t_now=2.5)
    assert link.release(2.5) == ["late"]


def test_jitter_never_negative_and_fifo_unless_reorder() -> None:
    spec = LinkSpec(delay_ms=5, jitter_ms=20, jitter_dist="normal")
    link, out = _run(spec, 2000)
    assert min(link.stats.latency_s) >= 0.0
    assert out == sorted(out)
    link_r, out_r = _run(spec.model_copy(update={"reorder": True}), 2000)
    assert out_r != sorted(out_r) and min(link_r.stats.latency_s) >= 0.0
    link_u, _ = _run(LinkSpec(delay_ms=50, jitter_ms=10, reorder=True), 2000)
    lat = np.asarray(link_u.stats.latency_s)
    assert lat.min() >= 0.040 - 1e-12 and lat.max() <= 0.060 + 1e-12


def test_injected_drops_counted_separately() -> None:
    link, out = _run(LinkSpec(delay_ms=10, loss=1.0), 50)
    assert out == [] and link.stats.dropped_injected == 50 and link.stats.delivered == 0
    link, out = _run(LinkSpec(), 50)
    assert out == list(range(50)) and link.stats.dropped_injected == 0
    assert link.stats.latency_s == [0.0] * 50
    summary = link.stats.summary()
    assert summary["sent"] == 50 and summary["loss_frac"] == 0.0


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"loss": 1.5}, "loss"),
        ({"delay_ms": -1}, "delay_ms"),
        ({"jitter_ms": -0.1}, "jitter_ms"),
        ({"jitter_dist": "cauchy"}, "jitter_dist"),
    ],
)
def test_spec_validation_names_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValidationError, match=field):
        LinkSpec(**kwargs)


def test_ge_validation() -> None:
    with pytest.raises(ValidationError, match="p_bad_to_good"):
        GilbertElliott(p_good_to_bad=0.1, p_bad_to_good=0.0)
    with pytest.raises(ValidationError, match="not both"):
        LinkSpec(loss=0.1, ge={"p_good_to_bad": 0.1, "p_bad_to_good": 0.5})
    with pytest.raises(ValueError, match="seed"):
        LinkEmulator(LinkSpec(), -1, "a", "b", "k")


def test_link_table_lookup_order() -> None:
    fast, slow, plan, to3, kind = (LinkSpec(delay_ms=d) for d in (1, 2, 3, 4, 5))
    table = LinkTable(
        {
            "default": {"delay_ms": 0},
            "links": {"uav0->uav1": fast, "uav0->uav1:PlanBroadcast": plan, "uav2->*": slow, "*->uav3": to3},
            "kinds": {"SimClock": kind},
        },
        seed=3,
    )
    assert table.get("uav0", "uav1", "DroneState").spec == fast
    assert table.get("uav0", "uav1", "PlanBroadcast").spec == plan
    assert table.get("uav2", "uav3", "X").spec == slow
    assert table.get("uav1", "uav3", "X").spec == to3
    assert table.get("uav1", "uav0", "SimClock").spec == kind
    assert table.get("uav1", "uav0", "X").spec.is_identity
    assert table.get("uav0", "uav1", "PlanBroadcast") is table.get("uav0", "uav1", "PlanBroadcast")
    with pytest.raises(ValidationError, match="links"):
        LinkConfig(links={"uav0-uav1": fast})


def test_link_table_release_all_and_stats() -> None:
    table = LinkTable(LinkConfig(default=LinkSpec(delay_ms=20)), seed=0)
    table.get("a", "b", "K").offer("x", 0.0, 0.0)
    table.get("c", "b", "K").offer("y", 0.01, 0.01)
    assert table.release_all(0.02) == {("a", "b", "K"): ["x"]}
    assert table.release_all(0.03) == {("c", "b", "K"): ["y"]}
    assert set(table.stats()) == {"a->b:K", "c->b:K"}
