"""``dob``: a first-order low-pass disturbance observer on the observed residual, and the residual-on-observer
wrapper (Neural-Fly's structure) that adds it back under a learned model.

Shapes follow :mod:`swarmrt.residual.base`: hist (B, H, 15) whose columns 12:15 are the observed Delta_k [N]
of ticks t-H .. t-1, plan (B, T, 6); forecasts (B, T, 3) [N].

**DOB.** The continuous filter ``tau y' = Delta - y`` with cutoff ``f_c = 1 / (2 pi tau)`` [Hz], sampled at the
control period dt with each observation applied at its own tick: ``y_k = (1 - alpha) y_{k-1} + alpha Delta_k``,
``alpha = 1 - exp(-2 pi f_c dt)``, so the response to a unit step at tick j is ``1 - exp(-2 pi f_c (m + 1) dt)``
at tick j + m. The model is stateless: every call runs the recursion over the H observed rows, started at
the first row (``y_0 = Delta_0``); H = ``dob_history(f_c, dt)`` ticks make the start's weight
``(1 - alpha)^(H-1)`` <= 1e-3. The estimate y_{t-1} is held over the horizon (zero std). ``f_c = inf`` is the
``hold`` reference. The default cutoff is the one ``python -m swarmrt.residual.sweep`` picks on the val split.

**Residual on the observer** (O'Connell et al. 2022, Neural-Fly: the learned term sits on top of an adaptive
estimate): ``OnObserver(inner, f_c)`` forecasts ``inner(hist[:, -H_inner:], plan) + y_{t-1}``; the inner model
is trained on the target ``Delta_{t+k} - y_{t-1}`` (:func:`observer_targets`, used by ``swarmrt train residual
--set observer_hz=F``). With the learned part zero it *is* the DOB (tested). The inner model's config stores
``observer_hz`` (field of :class:`swarmrt.residual.observer_fields.ObserverFields`), so its checkpoint loads wrapped.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from swarmrt.residual.base import check_condition

DT = 0.05  # the control period the models are built for [s] (nmpc.dt of every shipped config)
DOB_CUTOFF_HZ = (
    1.0  # the val-split pick of `python -m swarmrt.residual.sweep` (docs/RESIDUAL.md, second round)
)
MAX_HISTORY = 200


def dob_alpha(cutoff_hz: float, dt: float = DT) -> float:
    """Per-tick gain alpha in (0, 1] of the first-order low-pass with cutoff ``cutoff_hz`` (inf: 1)."""
    if not cutoff_hz > 0:
        raise ValueError(f"DOB cutoff must be > 0 Hz, got {cutoff_hz}")
    return 1.0 if math.isinf(cutoff_hz) else 1.0 - math.exp(-2 * math.pi * cutoff_hz * dt)


def dob_history(cutoff_hz: float, dt: float = DT, tol: float = 1e-3) -> int:
    """Rows H so that the first row's weight (1 - alpha)^(H-1) <= tol (1 for alpha = 1; capped at 200)."""
    a = dob_alpha(cutoff_hz, dt)
    if a >= 1.0:
        return 1
    return int(min(MAX_HISTORY, 1 + math.ceil(math.log(tol) / math.log(1.0 - a))))


def lowpass_last(x: np.ndarray, alpha: float) -> np.ndarray:
    """x (B, H, C) -> y_{H-1} (B, C) of ``y_0 = x_0, y_k = (1 - alpha) y_{k-1} + alpha x_k`` (one weighted sum)."""
    H = x.shape[1]
    w = alpha * (1.0 - alpha) ** np.arange(H - 1, -1, -1, dtype=np.float64)
    w[0] = (1.0 - alpha) ** (H - 1)
    return np.einsum("h,bhc->bc", w, x)


class DOBResidual:
    """Low-pass disturbance observer (module docstring): hist (B, H, 15), plan (B, T, 6) -> mean (B, T, 3) =
    y_{t-1} held, std (B, T, 3) = 0."""

    name = "dob"

    def __init__(self, horizon: int = 8, cutoff_hz: float = DOB_CUTOFF_HZ, dt: float = DT) -> None:
        self.cutoff_hz, self.dt = float(cutoff_hz), float(dt)
        self.alpha = dob_alpha(cutoff_hz, dt)
        self.history, self.horizon = dob_history(cutoff_hz, dt), int(horizon)

    def estimate(self, hist: np.ndarray) -> np.ndarray:
        """hist (B, >= H, 15) -> y_{t-1} (B, 3) [N] over its last H rows."""
        return lowpass_last(np.asarray(hist, dtype=np.float64)[:, -self.history :, 12:15], self.alpha)

    def forecast(self, hist: np.ndarray, plan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        hist, plan = check_condition(hist, plan, self.history, self.horizon)
        mean = np.repeat(self.estimate(hist)[:, None], self.horizon, axis=1)
        return mean, np.zeros_like(mean)


def observer_targets(hist: np.ndarray, target: np.ndarray, cutoff_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Residual-on-observer training target: hist (B, >= H_dob, 15), target (B, T, 3) -> (y (B, 3), target - y
    (B, T, 3)) [N]."""
    y = DOBResidual(target.shape[1], cutoff_hz).estimate(hist)
    return y, target - y[:, None]


class OnObserver:
    """``inner`` (a LearnedResidual trained on Delta - y_DOB) plus the DOB estimate: hist (B, max(H_inner,
    H_dob), 15), plan (B, T, 6) -> mean (B, T, 3) = inner mean + y_{t-1}, std (B, T, 3) = inner std."""

    def __init__(self, inner: Any, cutoff_hz: float) -> None:
        self.inner = inner
        self.dob = DOBResidual(inner.horizon, cutoff_hz)
        self.name, self.horizon = inner.name, inner.horizon
        self.history = max(inner.history, self.dob.history)

    def __getattr__(self, item: str) -> Any:  # set_sampling, cfg, normalizer, ... of the inner model
        return getattr(self.__dict__["inner"], item)

    def forecast(self, hist: np.ndarray, plan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        hist, plan = check_condition(hist, plan, self.history, self.horizon)
        mean, std = self.inner.forecast(hist[:, hist.shape[1] - self.inner.history :], plan)
        return mean + self.dob.estimate(hist)[:, None], std
