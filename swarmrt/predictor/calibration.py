"""Calibration of a sampling predictor: spread against error, and coverage of a nominal interval.

Per present agent-window with S samples ``x_s (T, 3)``, their mean ``m (T, 3)`` and the truth ``y (T, 3)`` [m]:

* ``error = mean_t ||y_t - m_t||`` (the ADE of the sample mean) and ``spread = mean_t mean_s ||x_{s,t} - m_t||``.
  If the truth were one more draw from the same distribution (a calibrated sampler), ``E[error] / E[spread] =
  sqrt((S + 1) / (S - 1))`` for any Gaussian (1.05 at S = 20; ``calibrated_ratio``): the truth is not part of
  the mean, a sample is. Ratio > that: over-confident (samples too tight); < : under-confident.
* Coverage of the per-frame, per-axis sample interval ``[x_(k), x_(S+1-k)]`` (order statistics of the S samples,
  k = max(1, floor((S + 1)(1 - level) / 2))): for exchangeable truth and samples its coverage is exactly
  ``nominal = (S + 1 - 2k) / (S + 1)`` (S = 20, level 0.9: k = 1, the sample range, nominal 19/21 = 0.905).
  ``coverage[t]`` = fraction of (agent-window, axis) pairs whose true value at horizon step t lies inside.

:class:`Calibration` accumulates chunks; ``summary()`` is the JSON block (``calibration`` key of ``swarmrt eval
prediction --json``); :func:`plot` writes the PNG (matplotlib, Agg).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def interval_ranks(S: int, level: float = 0.9) -> tuple[int, int, float]:
    """-> (k, l, nominal): 1-based order-statistic ranks of the central interval and its exact coverage."""
    if S < 2:
        raise ValueError(f"calibration needs S >= 2 samples, got {S}")
    k = max(1, int(np.floor((S + 1) * (1 - level) / 2 + 1e-9)))
    hi = S + 1 - k
    return k, hi, (hi - k) / (S + 1)


class Calibration:
    """Accumulate ``add(samples (N, S, T, 3), future (N, T, 3))`` [m] over present agent-windows."""

    def __init__(self, level: float = 0.9) -> None:
        self.level = level
        self.err: list[np.ndarray] = []
        self.spread: list[np.ndarray] = []
        self.inside: list[np.ndarray] = []
        self.S: int | None = None

    def add(self, samples: np.ndarray, future: np.ndarray) -> None:
        samples, future = np.asarray(samples, float), np.asarray(future, float)
        if samples.ndim != 4 or samples.shape[0] != future.shape[0] or samples.shape[2:] != future.shape[1:]:
            raise ValueError(f"samples (N, S, T, 3) must match future {future.shape}, got {samples.shape}")
        S = samples.shape[1]
        if self.S is not None and S != self.S:
            raise ValueError(f"calibration: S changed from {self.S} to {S}")
        self.S = S
        k, r, _ = interval_ranks(S, self.level)
        m = samples.mean(1)  # (N, T, 3)
        self.err.append(np.linalg.norm(future - m, axis=-1).mean(-1))
        self.spread.append(np.linalg.norm(samples - m[:, None], axis=-1).mean((1, 2)))
        srt = np.sort(samples, axis=1)
        lo, hi = srt[:, k - 1], srt[:, r - 1]  # (N, T, 3)
        self.inside.append((future >= lo) & (future <= hi))

    def summary(self, bins: int = 10) -> dict:
        """-> {S, level, nominal, coverage (T,), coverage_mean, coverage_per_axis (3,), error_mean_m,
        spread_mean_m, error_over_spread, calibrated_ratio, spearman, bins: [{spread_m, error_m, n}]}."""
        if not self.err:
            raise ValueError("calibration: nothing added")
        err, spread = np.concatenate(self.err), np.concatenate(self.spread)
        inside = np.concatenate(self.inside)  # (N, T, 3)
        _, _, nominal = interval_ranks(self.S, self.level)
        order = np.argsort(spread, kind="stable")
        edges = np.linspace(0, len(order), bins + 1).astype(int)
        rows = [
            {"spread_m": float(spread[ix].mean()), "error_m": float(err[ix].mean()), "n": int(len(ix))}
            for ix in (order[a:b] for a, b in zip(edges[:-1], edges[1:], strict=True))
            if len(ix)
        ]
        return {
            "S": int(self.S),
            "level": self.level,
            "nominal": nominal,
            "agent_windows": int(len(err)),
            "coverage": inside.mean((0, 2)).tolist(),
            "coverage_mean": float(inside.mean()),
            "coverage_per_axis": inside.mean((0, 1)).tolist(),
            "error_mean_m": float(err.mean()),
            "spread_mean_m": float(spread.mean()),
            "error_over_spread": float(err.mean() / max(spread.mean(), 1e-12)),
            "calibrated_ratio": float(np.sqrt((self.S + 1) / (self.S - 1))),
            "spearman": _spearman(spread, err),
            "bins": rows,
        }


def _spearman(a: np.ndarray, b: np.ndarray) -> float | None:
    if len(a) < 3:
        return None
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    c = np.corrcoef(ra, rb)[0, 1]
    return float(c) if np.isfinite(c) else None


def plot(cal: dict[str, dict], path: Path, title: str = "") -> Path:
    """``{method: summary}`` -> PNG at ``path``: (left) mean error of the sample mean against the spread, per
    spread decile, with the calibrated line; (right) coverage per horizon step against the nominal level."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    top = 0.0
    for name, c in cal.items():
        sp = [r["spread_m"] for r in c["bins"]]
        er = [r["error_m"] for r in c["bins"]]
        top = max(top, *sp, *er)
        a.plot(sp, er, "o-", ms=3, label=f"{name} (err/spread {c['error_over_spread']:.2f})")
        steps = np.arange(1, len(c["coverage"]) + 1)
        b.plot(steps, c["coverage"], "o-", ms=3, label=f"{name} ({c['coverage_mean']:.2f})")
    if cal:
        c0 = next(iter(cal.values()))
        a.plot([0, top], [0, top * c0["calibrated_ratio"]], "k--", lw=1, label="calibrated")
        b.axhline(c0["nominal"], color="k", ls="--", lw=1, label=f"nominal {c0['nominal']:.3f}")
        S = c0["S"]
    else:
        S = "?"
    a.set(
        xlabel="sample spread (m)", ylabel="error of the sample mean (m)", title="spread vs error (deciles)"
    )
    b.set(xlabel="horizon step", ylabel="coverage", ylim=(0, 1.02), title=f"coverage of the {S}-sample range")
    a.legend(fontsize=7)
    b.legend(fontsize=7, loc="lower left")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
