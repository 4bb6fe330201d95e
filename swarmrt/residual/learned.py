"""What every learned residual model shares: training windows, the normaliser, the base class, checkpoints.

Shapes follow :mod:`swarmrt.residual.base`: hist (B, H, 15), plan (B, T, 6), target (B, T, 3) [N].

Checkpoint: the :mod:`swarmrt.checkpoint` format, kind ``"residual"``, ``model`` (registry name), ``config``
(the model's ``ModelConfig.to_dict``), ``state_dict`` (what ``get_state`` returns: tensors, arrays and numbers;
arrays are stored as tensors), ``normalizer`` (``Normalizer.to_dict``). Loaded with ``weights_only=True``: every
agent process loads one, so a checkpoint must not be able to run code. Importing this module does not import
torch.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from swarmrt.residual.base import check_condition


@dataclass
class ResidualWindows:
    """Training/eval windows: hist (B, H, 15), plan (B, T, 6), target (B, T, 3) [N]; ``source`` (B,) str
    (scenario or file each window came from)."""

    hist: np.ndarray
    plan: np.ndarray
    target: np.ndarray
    source: np.ndarray

    def __len__(self) -> int:
        return int(self.target.shape[0])

    def subset(self, idx: np.ndarray) -> ResidualWindows:
        return ResidualWindows(self.hist[idx], self.plan[idx], self.target[idx], self.source[idx])


@dataclass
class Normalizer:
    """Per-feature affine normalisation: (x - mean) / std for hist (15,), plan (6,), target (3,).
    Positions are re-centred on the last observed position *before* normalising (``recentre``)."""

    hist_mean: np.ndarray
    hist_std: np.ndarray
    plan_mean: np.ndarray
    plan_std: np.ndarray
    target_mean: np.ndarray
    target_std: np.ndarray

    @staticmethod
    def recentre(hist: np.ndarray, plan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions relative to the last observed one (hist[:, -1, :3]; plan[:, 0, :3] when H = 0)."""
        hist, plan = hist.copy(), plan.copy()
        ref = hist[:, -1:, :3] if hist.shape[1] else plan[:, :1, :3]
        if hist.shape[1]:
            hist[..., :3] -= ref
        plan[..., :3] -= ref
        return hist, plan

    @classmethod
    def fit(cls, w: ResidualWindows) -> Normalizer:
        h, p = cls.recentre(w.hist, w.plan)

        def ms(x: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
            x = x.reshape(-1, n)
            if not len(x):
                return np.zeros(n), np.ones(n)
            return x.mean(0), np.maximum(x.std(0), 1e-6)

        return cls(*ms(h, 15), *ms(p, 6), *ms(w.target, 3))

    def apply(self, hist: np.ndarray, plan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h, p = self.recentre(hist, plan)
        return (h - self.hist_mean) / self.hist_std, (p - self.plan_mean) / self.plan_std

    def target_to(self, y: np.ndarray) -> np.ndarray:
        return (y - self.target_mean) / self.target_std

    def target_from(self, z: np.ndarray) -> np.ndarray:
        return z * self.target_std + self.target_mean

    def to_dict(self) -> dict[str, list[float]]:
        return {f.name: np.asarray(getattr(self, f.name)).tolist() for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Normalizer:
        return cls(**{k: np.asarray(v, dtype=np.float64) for k, v in d.items()})


class LearnedResidual(ABC):
    """Base of gp / dnn / gpt / diffusion. Subclasses set ``name`` and ``Config`` (a ``ModelConfig`` with at
    least ``history: int`` and ``horizon: int``) and implement ``fit``, ``_forecast``, ``get_state``,
    ``set_state``."""

    name: ClassVar[str]
    Config: ClassVar[type]

    def __init__(self, cfg: Any, normalizer: Normalizer | None = None) -> None:
        self.cfg = cfg
        self.history, self.horizon = int(cfg.history), int(cfg.horizon)
        self.normalizer = normalizer

    @abstractmethod
    def fit(self, train: ResidualWindows, val: ResidualWindows | None = None, progress: bool = True) -> dict:
        """Fit the normaliser (``Normalizer.fit(train)``) and the model; return metrics (e.g. val RMSE [N])."""

    @abstractmethod
    def _forecast(self, hist: np.ndarray, plan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Validated float64 hist (B, H, 15), plan (B, T, 6) -> mean, std (B, T, 3) [N]."""

    @abstractmethod
    def get_state(self) -> dict[str, Any]: ...

    @abstractmethod
    def set_state(self, state: dict[str, Any]) -> None: ...

    def forecast(self, hist: np.ndarray, plan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.normalizer is None:
            raise RuntimeError(f"{self.name} residual model is not fitted")
        return self._forecast(*check_condition(hist, plan, self.history, self.horizon))


def save_residual(path: str | Path, model: LearnedResidual, data_hash: str | None, metrics: dict) -> None:
    """Write ``model``'s checkpoint (module docstring) atomically."""
    from swarmrt import checkpoint

    if model.normalizer is None:
        raise RuntimeError(f"{model.name} residual model is not fitted: nothing to save")
    ckpt = checkpoint.make_checkpoint(
        "residual",
        model.name,
        model.cfg.to_dict(),
        model.normalizer.to_dict(),
        model.get_state(),
        data_hash=data_hash,
        metrics=metrics,
    )
    checkpoint.save_checkpoint(path, ckpt)


def load_residual(
    path: str | Path, registry: Mapping[str, type[LearnedResidual]]
) -> tuple[LearnedResidual, dict]:
    """(model, checkpoint dict); a model trained on the observer (``config.observer_hz``) comes wrapped in
    :class:`swarmrt.residual.observer.OnObserver`. Clear errors for a missing file, another format or kind, an unknown model."""
    from swarmrt import checkpoint

    ckpt = checkpoint.load_checkpoint(path, "residual")
    cls = registry.get(ckpt["model"])
    if cls is None:
        raise ValueError(
            f"{path}: unknown residual model {ckpt['model']!r} (available: {', '.join(registry)})"
        )
    cfg = cls.Config.from_dict(ckpt["config"], where=f"{path}: config")
    model = cls(cfg, Normalizer.from_dict(ckpt["normalizer"]))
    model.set_state(ckpt["state_dict"])
    if getattr(cfg, "observer_hz", None) is not None:  # residual on the observer: add the DOB back
        from swarmrt.residual.observer import OnObserver

        return OnObserver(model, cfg.observer_hz), ckpt
    return model, ckpt
