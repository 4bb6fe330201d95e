"""Learned neighbour predictor: config, wrapper with the window interface, checkpoints, key-point reference.

Window interface (batch of scenes): ``LearnedPredictor.predict(past (B, A, 8, 3), mask (B, A), rate_hz)
-> (B, A, 12, 3)`` positions [m] in the world frame of ``past``, one row per future frame at ``rate_hz``; rows of
absent agents (mask False) are NaN. ``predict_keypoints`` gives (B, A, 4, 3) at future steps 3, 6, 9, 12.

Normalisation (``scale`` buffer, (3,) [m], part of the state dict): the nets see past positions relative to
each agent's last observed position divided per axis by ``scale``, and emit future positions relative to that
point in the same units. ``fit_scale`` sets it to the per-axis RMS of the training future displacements.

Checkpoint (``torch.save`` of a dict, written atomically): ``format_version`` (``FORMAT_VERSION``),
``model_name``, ``config`` (``PredictorConfig`` as a dict), ``state_dict``, ``normalizer`` ({"scale": [3]}),
``rate_hz`` (frame rate of the training windows, or None), ``data_hash``, ``git_rev`` (or None), ``metrics``.

This module imports torch; ``swarmrt.predictor`` (the package) does not.
"""

from __future__ import annotations

import dataclasses
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from swarmrt.fileio import atomic_open
from swarmrt.predictor.keypoints import KP_STEPS, keypoints_to_reference  # noqa: F401 (re-export)
from swarmrt.predictor.nets import MODEL_NAMES, build_net

FORMAT_VERSION = 1


@dataclass
class PredictorConfig:
    """Model and training settings (saved with the checkpoint). ``lr_milestones``: epochs after which the
    learning rate is multiplied by ``lr_gamma`` (paper: halved after epoch 5 -> ``(5,)``, ``0.5``)."""

    model: str = "decoupled"
    width: int = 64
    key_width: int = 32
    obs: int = 8
    pred: int = 12
    epochs: int = 100
    lr: float = 5e-4
    lr_milestones: tuple[int, ...] = (5,)
    lr_gamma: float = 0.5
    batch: int = 70
    kp_weight: float = 1.0
    seed: int = 0
    num_threads: int = 2
    aug_rotate: bool = True
    aug_flip: bool = True
    aug_time_reverse: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        if self.model not in MODEL_NAMES:
            raise ValueError(
                f"PredictorConfig.model: unknown {self.model!r} (available: {', '.join(MODEL_NAMES)})"
            )
        if self.pred != 12 or self.obs < 2:
            raise ValueError(f"PredictorConfig: need pred == 12 (key points at {KP_STEPS}) and obs >= 2")
        self.lr_milestones = tuple(int(m) for m in self.lr_milestones)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["lr_milestones"] = list(self.lr_milestones)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PredictorConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"PredictorConfig: unknown keys {unknown}")
        return cls(**d)


def check_inputs(past: np.ndarray, mask: np.ndarray, obs: int) -> tuple[np.ndarray, np.ndarray]:
    """Validate a batch: past (B, A, obs, 3) finite for present agents, mask (B, A). Returns float64/bool copies."""
    past = np.asarray(past, dtype=np.float64)
    mask = np.asarray(mask, dtype=bool)
    if past.ndim != 4 or past.shape[2:] != (obs, 3):
        raise ValueError(f"past must have shape (B, A, {obs}, 3) ({obs} frames of x, y, z), got {past.shape}")
    if mask.shape != past.shape[:2]:
        raise ValueError(f"mask must have shape (B, A) = {past.shape[:2]}, got {mask.shape}")
    bad = mask & ~np.isfinite(past).all(axis=(2, 3))
    if bad.any():
        b, a = np.argwhere(bad)[0]
        raise ValueError(
            f"past has NaN/inf for present agent (scene {b}, agent {a}); {int(bad.sum())} such agents"
        )
    return past, mask


class LearnedPredictor(nn.Module):
    """A net from ``nets.build_net`` plus the normaliser and the numpy window interface."""

    def __init__(self, cfg: PredictorConfig, rate_hz: float | None = None):
        super().__init__()
        self.cfg = cfg
        self.rate_hz = rate_hz
        self.net = build_net(cfg.model, cfg.obs, cfg.pred, cfg.width, cfg.key_width)
        self.register_buffer("scale", torch.ones(3))
        self.register_buffer("kp_index", torch.tensor([s - 1 for s in KP_STEPS]), persistent=False)

    # -- normalisation ----------------------------------------------------------------------------------------
    def fit_scale(self, past: np.ndarray, future: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """scale (3,) = per-axis RMS of (future - last past) over present agents, floored at 1e-3 m."""
        d = np.asarray(future)[mask] - np.asarray(past)[mask][:, -1:, :]  # (N, F, 3)
        d = d[np.isfinite(d).all(-1)]
        s = np.sqrt(np.mean(d**2, axis=0)) if d.size else np.ones(3)
        s = np.maximum(s, 1e-3)
        self.scale.copy_(torch.as_tensor(s, dtype=self.scale.dtype))
        return s

    def features(self, past: torch.Tensor, mask: torch.Tensor):
        """past (B, A, H, 3) [m], mask (B, A) -> rel, vel (B, A, H, 3), last (B, A, 3), all normalised."""
        past = torch.where(mask[..., None, None], past, torch.zeros_like(past))
        past = torch.nan_to_num(past)
        last = past[:, :, -1, :]
        rel = (past - last[:, :, None, :]) / self.scale
        vel = torch.diff(rel, dim=2, prepend=rel[:, :, :1, :])
        return rel, vel, last / self.scale, last

    def forward(self, past: torch.Tensor, mask: torch.Tensor):
        """-> traj_n (B, A, F, 3), kp_n (B, A, 4, 3): normalised, relative to the last observed point. Nets
        without a key-point head give ``traj_n`` at the key-point steps as ``kp_n``."""
        rel, vel, last_n, _ = self.features(past, mask)
        traj, kp = self.net(rel, vel, last_n, mask)
        if kp is None:
            kp = traj.index_select(2, self.kp_index)
        return traj, kp

    def to_world(self, rel_n: torch.Tensor, past: torch.Tensor) -> torch.Tensor:
        """rel_n (B, A, T, 3) normalised relative -> world positions [m] using past[:, :, -1]."""
        return rel_n * self.scale + past[:, :, -1:, :]

    # -- numpy interface --------------------------------------------------------------------------------------
    def _run(self, past, mask, rate_hz):
        if (
            self.rate_hz is not None
            and rate_hz is not None
            and abs(rate_hz - self.rate_hz) > 1e-3 * self.rate_hz
        ):
            raise ValueError(f"predictor was trained at {self.rate_hz} Hz, asked to predict at {rate_hz} Hz")
        past, mask = check_inputs(past, mask, self.cfg.obs)
        self.eval()
        with torch.inference_mode():
            p = torch.as_tensor(past, dtype=torch.float32)
            m = torch.as_tensor(mask)
            traj, kp = self(p, m)
            out = [self.to_world(x, p).double().numpy() for x in (traj, kp)]
        for x in out:
            x[~mask] = np.nan
        return out

    def predict(self, past: np.ndarray, mask: np.ndarray, rate_hz: float | None = None) -> np.ndarray:
        """past (B, A, 8, 3) [m], mask (B, A) -> (B, A, 12, 3) [m]; NaN rows for absent agents.
        ValueError on a wrong shape, NaN in a present agent's past, or a frame rate other than training's."""
        return self._run(past, mask, rate_hz)[0]

    def predict_keypoints(
        self, past: np.ndarray, mask: np.ndarray, rate_hz: float | None = None
    ) -> np.ndarray:
        """Same inputs -> key points (B, A, 4, 3) [m] at future steps 3, 6, 9, 12."""
        return self._run(past, mask, rate_hz)[1]


# -- checkpoints ----------------------------------------------------------------------------------------------
def _git_rev() -> str | None:
    try:
        r = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True, text=True, timeout=2
        )
        return r.stdout.strip() or None if r.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def save_checkpoint(
    path,
    model: LearnedPredictor,
    cfg: PredictorConfig,
    data_hash: str | None = None,
    metrics: dict | None = None,
) -> Path:
    """Write the checkpoint dict (see module docstring) atomically (tmp file in the same dir + os.replace)."""
    path = Path(path)
    ckpt = {
        "format_version": FORMAT_VERSION,
        "model_name": cfg.model,
        "config": cfg.to_dict(),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "normalizer": {"scale": model.scale.tolist()},
        "rate_hz": model.rate_hz,
        "data_hash": data_hash,
        "git_rev": _git_rev(),
        "metrics": {k: float(v) for k, v in (metrics or {}).items()},
    }
    with atomic_open(path, "wb") as f:
        torch.save(ckpt, f)
    return path


def load_checkpoint(path) -> tuple[LearnedPredictor, dict[str, Any]]:
    """-> (model in eval mode, the checkpoint dict). FileNotFoundError / ValueError with the reason."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"predictor checkpoint not found: {path}")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - torch raises many types for a corrupt file
        raise ValueError(f"{path}: not a readable predictor checkpoint ({type(e).__name__}: {e})") from e
    if not isinstance(ckpt, dict) or "format_version" not in ckpt:
        raise ValueError(f"{path}: not a predictor checkpoint (no format_version)")
    if ckpt["format_version"] != FORMAT_VERSION:
        raise ValueError(
            f"{path}: checkpoint format {ckpt['format_version']}, this code reads {FORMAT_VERSION}"
        )
    name = ckpt.get("model_name")
    if name not in MODEL_NAMES:
        raise ValueError(f"{path}: unknown model {name!r} (available: {', '.join(MODEL_NAMES)})")
    cfg = PredictorConfig.from_dict(ckpt["config"])
    model = LearnedPredictor(cfg, rate_hz=ckpt.get("rate_hz"))
    model.load_state_dict(ckpt["state_dict"])
    model.eval()
    return model, ckpt
