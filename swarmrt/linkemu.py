"""Seeded link emulation (delay, jitter, loss) on the receive path; no zenoh, no wall clock.

A :class:`LinkEmulator` models one directed link for one message kind. The receiver calls
``offer(item, t_sent, t_now)`` for every message it gets from the bus and ``release(t_now)`` once per tick;
both times are on the caller's clock (sim time in lockstep, wall time in realtime). ``t_sent`` is the
message's own stamp, so the emulated delay is measured from the send time: the real transport latency is
absorbed (total latency = max(real, emulated)).

Model, per offered message, in this order:

1. Loss. Bernoulli with probability ``loss``, or a Gilbert-Elliott two-state chain (``ge``): the state first
   transitions (good->bad with ``p_good_to_bad``, bad->good with ``p_bad_to_good``; the chain starts good),
   then the message is dropped with ``loss_good`` / ``loss_bad``. Drops count as ``dropped_injected``.
2. Delay. ``delay_ms + jitter``, jitter ``uniform`` on ``[-jitter_ms, +jitter_ms]`` or ``normal`` with
   standard deviation ``jitter_ms``; the total is clipped at 0 (never negative).
3. Order. With ``reorder=False`` (default, like Zenoh over TCP) a message is never released before one
   offered earlier: its release time is raised to the previous one. With ``reorder=True`` jitter may reorder.

Randomness: a ``numpy.random.Generator`` seeded from ``(seed, crc32(src), crc32(dst), crc32(kind))`` draws
exactly 3 uniforms per offered message, whatever happens to it, so the drop/delay sequence is reproducible
given the order of offered messages.
"""

from __future__ import annotations

import heapq
import re
import zlib
from dataclasses import dataclass, field
from statistics import NormalDist
from typing import Any, Generic, Literal, TypeVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

T = TypeVar("T")
_NORMAL = NormalDist()
_LINK_KEY_RE = re.compile(r"(?P<src>[^\s>:]+)->(?P<dst>[^\s>:]+)(?::(?P<kind>[^\s>:]+))?")


class GilbertElliott(BaseModel):
    """Two-state bursty loss: per-message transition probabilities and per-state loss probabilities."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    p_good_to_bad: float = Field(ge=0.0, le=1.0)
    p_bad_to_good: float = Field(gt=0.0, le=1.0)
    loss_good: float = Field(0.0, ge=0.0, le=1.0)
    loss_bad: float = Field(1.0, ge=0.0, le=1.0)

    @property
    def mean_loss(self) -> float:
        """Stationary loss probability."""
        pb = self.p_good_to_bad / (self.p_good_to_bad + self.p_bad_to_good)
        return pb * self.loss_bad + (1.0 - pb) * self.loss_good


class LinkSpec(BaseModel):
    """Impairments of one link. ``delay_ms``/``jitter_ms`` in milliseconds, probabilities in [0, 1]."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    delay_ms: float = Field(0.0, ge=0.0, allow_inf_nan=False)
    jitter_ms: float = Field(0.0, ge=0.0, allow_inf_nan=False)
    jitter_dist: Literal["uniform", "normal"] = "uniform"
    loss: float = Field(0.0, ge=0.0, le=1.0)
    ge: GilbertElliott | None = None
    reorder: bool = False

    @model_validator(mode="after")
    def _one_loss_model(self) -> LinkSpec:
        if self.ge is not None and self.loss > 0.0:
            raise ValueError("set either 'loss' (Bernoulli) or 'ge' (Gilbert-Elliott), not both")
        return self

    @property
    def is_identity(self) -> bool:
        """True when the link neither delays nor drops."""
        return self.delay_ms == 0 and self.jitter_ms == 0 and self.loss == 0 and self.ge is None


@dataclass
class LinkStats:
    """Counters of one emulated link; ``latency_s`` holds (scheduled release - t_sent) per delivery [s]."""

    sent: int = 0
    delivered: int = 0
    dropped_injected: int = 0
    latency_s: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, float]:
        """Counters plus observed loss fraction and latency median/p99 [s] (NaN when empty)."""
        lat = np.asarray(self.latency_s, dtype=float)
        q = np.quantile(lat, [0.5, 0.99]) if lat.size else (float("nan"), float("nan"))
        return {
            "sent": self.sent,
            "delivered": self.delivered,
            "dropped_injected": self.dropped_injected,
            "loss_frac": self.dropped_injected / self.sent if self.sent else 0.0,
            "latency_median_s": float(q[0]),
            "latency_p99_s": float(q[1]),
        }


def link_seed(seed: int, src: str, dst: str, kind: str) -> np.random.SeedSequence:
    """Deterministic seed sequence for one (src, dst, kind) link (CRC32, not Python's salted ``hash``)."""
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    return np.random.SeedSequence([seed, *(zlib.crc32(s.encode()) for s in (src, dst, kind))])


class LinkEmulator(Generic[T]):
    """One directed link ``src -> dst`` for messages of ``kind``; see the module docstring."""

    def __init__(self, spec: LinkSpec, seed: int, src: str, dst: str, kind: str) -> None:
        self.spec, self.src, self.dst, self.kind = spec, src, dst, kind
        self.stats = LinkStats()
        self._rng = np.random.default_rng(link_seed(seed, src, dst, kind))
        self._bad = False
        self._heap: list[tuple[float, int, float, T]] = []
        self._n = 0
        self._last_release = float("-inf")
        self._identity = spec.is_identity

    @property
    def pending(self) -> int:
        """Number of messages scheduled but not yet released."""
        return len(self._heap)

    def _dropped(self, u_state: float, u_loss: float) -> bool:
        ge = self.spec.ge
        if ge is None:
            return u_loss < self.spec.loss
        self._bad = (u_state >= ge.p_bad_to_good) if self._bad else (u_state < ge.p_good_to_bad)
        return u_loss < (ge.loss_bad if self._bad else ge.loss_good)

    def _delay_s(self, u: float) -> float:
        s = self.spec
        if s.jitter_ms == 0.0:
            jit = 0.0
        elif s.jitter_dist == "uniform":
            jit = (2.0 * u - 1.0) * s.jitter_ms
        else:
            jit = _NORMAL.inv_cdf(min(max(u, 1e-12), 1.0 - 1e-12)) * s.jitter_ms
        return max(0.0, s.delay_ms + jit) * 1e-3

    def offer(self, item: T, t_sent: float, t_now: float) -> None:
        """Drop ``item`` or schedule it for release at ``t_sent + delay + jitter`` (not before ``t_now``).

        An identity link (no delay, jitter or loss) draws no random numbers: its result is the same without
        them, and the draw was most of the cost of an ideal link (each link has its own stream, so no other
        link's draws change)."""
        self.stats.sent += 1
        if self._identity:
            t_rel = max(t_sent, t_now, self._last_release)
            self._last_release = t_rel
            heapq.heappush(self._heap, (t_rel, self._n, t_sent, item))
            self._n += 1
            return
        u_state, u_loss, u_jit = self._rng.random(3)
        if self._dropped(float(u_state), float(u_loss)):
            self.stats.dropped_injected += 1
            return
        t_rel = max(t_sent + self._delay_s(float(u_jit)), t_now)
        if not self.spec.reorder:
            t_rel = max(t_rel, self._last_release)
            self._last_release = t_rel
        heapq.heappush(self._heap, (t_rel, self._n, t_sent, item))
        self._n += 1

    def release(self, t_now: float) -> list[T]:
        """Items due at ``t_now`` (release time <= ``t_now``), in release-time order (ties: offer order)."""
        out: list[T] = []
        while self._heap and self._heap[0][0] <= t_now:
            t_rel, _, t_sent, item = heapq.heappop(self._heap)
            self.stats.delivered += 1
            self.stats.latency_s.append(t_rel - t_sent)
            out.append(item)
        return out


class LinkConfig(BaseModel):
    """Link impairments for a swarm.

    ``links`` keys are ``"src->dst"`` or ``"src->dst:kind"``; ``src``/``dst`` may be ``*``. ``kinds`` keys
    are message kinds (e.g. ``"PlanBroadcast"``). Overrides are whole specs (not merged). Lookup order, most
    specific first: ``src->dst:kind``, ``src->dst``, ``src->*``, ``*->dst``, ``kinds[kind]``, ``default``.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    default: LinkSpec = LinkSpec()
    links: dict[str, LinkSpec] = {}
    kinds: dict[str, LinkSpec] = {}

    @field_validator("links")
    @classmethod
    def _check_link_keys(cls, v: dict[str, LinkSpec]) -> dict[str, LinkSpec]:
        for key in v:
            if not _LINK_KEY_RE.fullmatch(key):
                raise ValueError(f"links key {key!r} must look like 'src->dst' or 'src->dst:kind'")
        return v

    def spec_for(self, src: str, dst: str, kind: str) -> LinkSpec:
        """The spec that applies to ``src -> dst`` for ``kind`` (see the lookup order above)."""
        for key in (f"{src}->{dst}:{kind}", f"{src}->{dst}", f"{src}->*", f"*->{dst}"):
            if key in self.links:
                return self.links[key]
        return self.kinds.get(kind, self.default)


class LinkTable:
    """Maps ``(src, dst, kind)`` to a lazily created :class:`LinkEmulator` configured by a LinkConfig."""

    def __init__(self, config: LinkConfig | dict[str, Any] | None = None, seed: int = 0) -> None:
        if config is None:
            config = LinkConfig()
        self.config = config if isinstance(config, LinkConfig) else LinkConfig.model_validate(config)
        self.seed = seed
        self._links: dict[tuple[str, str, str], LinkEmulator[Any]] = {}

    def get(self, src: str, dst: str, kind: str) -> LinkEmulator[Any]:
        """The emulator of ``src -> dst`` for ``kind`` (created on first use)."""
        key = (src, dst, kind)
        link = self._links.get(key)
        if link is None:
            link = LinkEmulator(self.config.spec_for(src, dst, kind), self.seed, src, dst, kind)
            self._links[key] = link
        return link

    def release_all(self, t_now: float) -> dict[tuple[str, str, str], list[Any]]:
        """``release(t_now)`` on every link; only links with due items appear."""
        out = {}
        for key, link in self._links.items():
            items = link.release(t_now)
            if items:
                out[key] = items
        return out

    def stats(self) -> dict[str, dict[str, float]]:
        """Per-link summaries keyed ``"src->dst:kind"``."""
        return {f"{s}->{d}:{k}": link.stats.summary() for (s, d, k), link in self._links.items()}
