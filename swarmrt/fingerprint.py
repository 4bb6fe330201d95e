"""The run config's fingerprint: one canonical hash that every process of a swarm must share.

``flatten(cfg)`` turns the validated :class:`~swarmrt.config.RunConfig` into ``{dotted key: canonical JSON}``
(``{"nmpc.d_min": "0.25", "scenario.name": "\\"triangle-circle\\"", ...}``), leaving out the keys that are
legitimately per host or per process (:data:`PER_PROCESS`). Numbers are canonical: an integral float is
written as an int, so ``d_ref: 1`` and ``d_ref: 1.0`` are the same config. ``fingerprint(flat)`` is the first
16 hex digits of the SHA-256 of the sorted items. ``differences(mine, ref)`` names the keys that differ.

What the processes do with it is :mod:`swarmrt.configgate`.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

from swarmrt.config import RunConfig

PER_PROCESS: tuple[str, ...] = (
    "bus.base_port",  # the launcher's loopback ports
    "bus.zenoh_config",  # each host's zenoh file (drone vs ground station)
    "security.pki_dir",  # where this host keeps its certificates
    "supervisor.live_port",  # the supervisor's live view, nobody else's business
    "supervisor.live_host",
    "agent.torch_threads",  # sized to each companion computer's CPU
    "vehicle.url",  # the serial device / UDP port of this drone's autopilot
)
"""Dotted keys (or section prefixes) left out of the fingerprint: per host or per process, never shared."""
HASH_CHARS = 16


def _canon(v: Any) -> Any:
    if isinstance(v, float) and v.is_integer() and abs(v) < 2**53:
        return int(v)
    if isinstance(v, list):
        return [_canon(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _canon(x) for k, x in v.items()}
    return v


def _excluded(key: str) -> bool:
    return any(key == p or key.startswith(p + ".") for p in PER_PROCESS)


def flatten(cfg: RunConfig) -> dict[str, str]:
    """``{dotted key: canonical JSON of its value}`` of every leaf of ``cfg`` except :data:`PER_PROCESS`.

    A dict is walked (``agent.residual_per_uav.0.model``); a list is one leaf (``vehicle.origins``); an empty
    dict is a leaf ``{}`` so that adding its first entry is a difference."""
    out: dict[str, str] = {}

    def walk(prefix: str, node: Any) -> None:
        if isinstance(node, dict) and node:
            for k, v in node.items():
                walk(f"{prefix}.{k}" if prefix else str(k), v)
        elif not _excluded(prefix):
            out[prefix] = json.dumps(_canon(node), sort_keys=True, separators=(",", ":"))

    walk("", cfg.model_dump(mode="json"))
    return out


def fingerprint(flat: dict[str, str]) -> str:
    """16 hex digits of SHA-256 over the sorted ``flat`` items (the same on every host and Python)."""
    text = json.dumps(sorted(flat.items()), separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:HASH_CHARS]


def config_fingerprint(cfg: RunConfig) -> str:
    return fingerprint(flatten(cfg))


def differences(mine: dict[str, str], ref: dict[str, str]) -> list[str]:
    """Sorted keys whose values differ between ``mine`` and ``ref`` (or that only one of them has)."""
    return sorted(k for k in mine.keys() | ref.keys() if mine.get(k) != ref.get(k))


def describe(mine: dict[str, str], ref: dict[str, str], me: str = "here", them: str = "supervisor",
             limit: int = 8) -> str:  # fmt: skip
    """``nmpc.d_min (here 0.3, supervisor 0.25), ...``: the differing keys with both values."""
    diff = differences(mine, ref)
    parts = [f"{k} ({me} {mine.get(k, '<unset>')}, {them} {ref.get(k, '<unset>')})" for k in diff[:limit]]
    if len(diff) > limit:
        parts.append(f"... {len(diff) - limit} more")
    return ", ".join(parts) or "no key differs"
