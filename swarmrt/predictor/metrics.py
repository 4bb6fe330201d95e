"""ADE / FDE of trajectory predictions, deterministic or best-of-S.

For one present agent-window with prediction ``p (T, 3)`` and truth ``y (T, 3)`` [m]:
``ADE = mean_t ||p_t - y_t||`` (Euclidean over the 3 axes, mean over the ``T`` predicted frames) and
``FDE = ||p_T - y_T||`` (last frame). The reported figure is the mean over all present agent-windows
(``mask`` True), not over windows, so crowded windows weigh more (Social-GAN / STGCNN convention).

Best-of-S (``pred (B, A, S, T, 3)``): per agent, ``minADE = min_s ADE_s`` and ``minFDE = min_s FDE_s``, each
minimised separately (the sample minimising ADE need not minimise FDE), then the mean over agents.

Joint best-of-S (``protocol(S, joint=True)`` = ``"best-of-S-joint"``): one sample index for all agents of a
window (scene), ``s* = argmin_s mean_a ADE_{a,s}`` (and separately for FDE); each agent then counts its error at
``s*``, the mean is again over agent-windows. Per agent this is never below the per-agent minimum, so joint >=
per-agent always; for a single-agent window the two coincide. Always state the protocol next to a figure.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np


def _errors(pred: np.ndarray, future: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-agent (N,) ADE and FDE over the present agents (min over samples when pred has a sample axis)."""
    pred, future = np.asarray(pred, float), np.asarray(future, float)
    mask = np.asarray(mask, bool)
    if future.ndim != 4 or future.shape[-1] != 3:
        raise ValueError(f"future must be (B, A, T, 3), got {future.shape}")
    if mask.shape != future.shape[:2]:
        raise ValueError(f"mask must be (B, A) = {future.shape[:2]}, got {mask.shape}")
    if pred.shape == future.shape:
        pred = pred[:, :, None]
    elif not (pred.ndim == 5 and pred.shape[:2] == future.shape[:2] and pred.shape[3:] == future.shape[2:]):
        raise ValueError(f"pred must be {future.shape} or (B, A, S, T, 3) matching it, got {pred.shape}")
    d = np.linalg.norm(pred[mask] - future[mask][:, None], axis=-1)  # (N, S, T)
    if not np.all(np.isfinite(d)):
        raise ValueError("non-finite prediction or truth for a present agent")
    return d.mean(-1).min(-1), d[..., -1].min(-1)


def ade_fde(pred: np.ndarray, future: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    """``(ADE, FDE)`` [m] averaged over present agents; ``pred`` (B, A, T, 3) or best-of-S (B, A, S, T, 3)."""
    ade, fde = _errors(pred, future, mask)
    if ade.size == 0:
        raise ValueError("ade_fde: no present agents (mask is all False)")
    return float(ade.mean()), float(fde.mean())


def per_agent(pred: np.ndarray, future: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per present agent-window ADE and FDE, shape (mask.sum(),) each, in ``mask`` (row-major) order."""
    return _errors(pred, future, mask)


def joint_per_agent(pred: np.ndarray, future: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint (scene-level) best-of-S: pred (B, A, S, T, 3), future (B, A, T, 3) [m], mask (B, A) -> per present
    agent-window ADE and FDE (mask.sum(),) each, at the sample index minimising its window's mean over present
    agents (module docstring); ``mask`` (row-major) order like :func:`per_agent`."""
    pred, future, mask = np.asarray(pred, float), np.asarray(future, float), np.asarray(mask, bool)
    if pred.ndim != 5 or pred.shape[:2] != future.shape[:2] or pred.shape[3:] != future.shape[2:]:
        raise ValueError(f"pred must be (B, A, S, T, 3) matching future {future.shape}, got {pred.shape}")
    if mask.shape != future.shape[:2]:
        raise ValueError(f"mask must be (B, A) = {future.shape[:2]}, got {mask.shape}")
    fut = np.where(mask[..., None, None], future, 0.0)
    d = np.linalg.norm(np.where(mask[:, :, None, None, None], pred, 0.0) - fut[:, :, None], axis=-1)
    if not np.all(np.isfinite(d)):
        raise ValueError("non-finite prediction or truth for a present agent")
    out = []
    n = np.maximum(mask.sum(1), 1)[:, None]  # (B, 1)
    for e in (d.mean(-1), d[..., -1]):  # (B, A, S)
        scene = (e * mask[..., None]).sum(1) / n  # (B, S)
        best = scene.argmin(1)  # (B,)
        out.append(np.take_along_axis(e, best[:, None, None], 2)[..., 0][mask])
    return out[0], out[1]


def protocol(samples: int = 1, joint: bool = False) -> str:
    if samples <= 1:
        return "deterministic"
    return f"best-of-{samples}" + ("-joint" if joint else "")


def summarize(results: Mapping[str, tuple[float, float]], samples: int = 1) -> dict:
    """Per-dataset ``{name: (ADE, FDE)}`` → ``{"protocol", "datasets": {name: {"ade", "fde"}}, "average"}``.

    ``average`` is the unweighted mean over datasets (the ETH/UCY five-scene convention).
    """
    if not results:
        raise ValueError("summarize: no results")
    ds = {k: {"ade": float(a), "fde": float(f)} for k, (a, f) in results.items()}
    avg = {q: float(np.mean([v[q] for v in ds.values()])) for q in ("ade", "fde")}
    return {"protocol": protocol(samples), "datasets": ds, "average": avg}


def format_summary(summary: dict) -> str:
    """Plain-text table of :func:`summarize` output (metres)."""
    lines = [f"ADE/FDE [m], {summary['protocol']}"]
    for k, v in summary["datasets"].items():
        lines.append(f"  {k:<12} {v['ade']:.3f} / {v['fde']:.3f}")
    a = summary["average"]
    lines.append(f"  {'average':<12} {a['ade']:.3f} / {a['fde']:.3f}")
    return "\n".join(lines)
