"""Learned neighbour predictor: config, wrapper with the window interface, checkpoints, key-point reference.

Window interface (batch of scenes): ``LearnedPredictor.predict(past (B, A, 8, 3), mask (B, A), rate_hz)
-> (B, A, 12, 3)`` positions [m] in the world frame of ``past``, one row per future frame at ``rate_hz``; rows of
absent agents (mask False) are NaN. ``predict_keypoints`` gives (B, A, 4, 3) at future steps 3, 6, 9, 12.

Normalisation (buffers, part of the state dict): the nets see past positions relative to each agent's last
observed position divided per axis by ``scale`` (3,) [m] (per-axis RMS of the training future displacements).
Coarse-to-fine prior (``cfg.prior``): with ``"cv"`` the net's raw output ``o`` (B, A, F, 3) is a correction on
top of the constant-velocity extrapolation of the last observed step, ``future - last = cv + o * res_scale``
with ``res_scale`` (3,) [m] the per-axis RMS of the training CV residuals; with ``"none"`` ``cv = 0`` and
``res_scale = scale``. Key points get the same prior at steps 3, 6, 9, 12. The training loss is the Euclidean
error in metres divided by ``loss_unit = RMS(res_scale)`` (one scalar, so the axes weigh as in ADE).

Multimodal nets (``transformer``, ``cvae``, ``gan``) also give ``predict_samples(past, mask, rate_hz, S)
-> (B, A, S, 12, 3)`` for best-of-S evaluation; ``predict`` is their deterministic output (top-scoring mode,
or the latent at its prior mean z = 0).

Checkpoint: the :mod:`swarmrt.checkpoint` format, kind ``"predictor"``, ``model`` the net name, ``config``
(``PredictorConfig.to_dict``), ``state_dict`` (this module's, buffers included), ``normalizer`` ({"scale": [3],
"res_scale": [3]}, the same values as the buffers), ``extra`` {"rate_hz": frame rate of the training windows,
or None}.

This module imports torch; ``swarmrt.predictor`` (the package) does not.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from pydantic import Field, field_validator
from torch import nn

from swarmrt import checkpoint
from swarmrt.config.learned import ModelConfig
from swarmrt.predictor.keypoints import KP_STEPS, keypoints_to_reference  # noqa: F401 (re-export)
from swarmrt.predictor.nets import MODEL_NAMES, build_net


class PredictorConfig(ModelConfig):
    """Model and training settings (saved with the checkpoint). ``lr_milestones``: epochs after which the
    learning rate is multiplied by ``lr_gamma`` (paper: halved after epoch 5 -> ``(5,)``, ``0.5``). ``pred``
    is 12 because the key points sit at future steps 3, 6, 9, 12."""

    model: str = "decoupled"
    width: int = 64
    key_width: int = 32
    obs: int = Field(8, ge=2)
    pred: Literal[12] = 12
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
    aug_slow: float = Field(0.0, ge=0.0, le=1.0)
    aug_vertical: float = Field(0.0, ge=0.0, le=1.0)
    prior: Literal["cv", "none"] = "cv"
    samples: int = Field(20, ge=1)
    latent: int = 8
    kl_weight: float = 0.1
    adv_weight: float = 0.05
    extra: dict[str, Any] = {}

    @field_validator("model")
    @classmethod
    def _known_model(cls, name: str) -> str:
        if name not in MODEL_NAMES:
            raise ValueError(f"unknown model {name!r} (available: {', '.join(MODEL_NAMES)})")
        return name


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
        self.net = build_net(cfg.model, cfg.obs, cfg.pred, cfg.width, cfg.key_width, cfg)
        self.register_buffer("scale", torch.ones(3))
        self.register_buffer("res_scale", torch.ones(3))
        self.register_buffer("steps", torch.arange(1, cfg.pred + 1, dtype=torch.float32), persistent=False)
        self.register_buffer("kp_index", torch.tensor([s - 1 for s in KP_STEPS]), persistent=False)

    # -- normalisation ----------------------------------------------------------------------------------------
    def fit_scale(self, past: np.ndarray, future: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """scale (3,) = per-axis RMS of (future - last past) over present agents, floored at 1e-3 m; res_scale
        the same for the residual of the prior (= scale without prior). Returns scale."""
        past, future = np.asarray(past)[mask], np.asarray(future)[mask]
        d = future - past[:, -1:, :]  # (N, F, 3)
        ok = np.isfinite(d).all((-1, -2))
        d = d[ok]
        s = np.sqrt(np.mean(d**2, axis=(0, 1))) if d.size else np.ones(3)
        s = np.maximum(s, 1e-3)
        r = s
        if self.cfg.prior == "cv" and d.size:
            step = (past[ok][:, -1] - past[ok][:, -2])[:, None, :]
            res = d - np.arange(1, d.shape[1] + 1)[None, :, None] * step
            r = np.maximum(np.sqrt(np.mean(res**2, axis=(0, 1))), 1e-3)
        self.scale.copy_(torch.as_tensor(s, dtype=self.scale.dtype))
        self.res_scale.copy_(torch.as_tensor(r, dtype=self.res_scale.dtype))
        return s

    @property
    def loss_weights(self) -> torch.Tensor:
        """(3,) multipliers turning a net-unit error into metres / loss_unit (see module docstring)."""
        return self.res_scale / torch.sqrt(torch.mean(self.res_scale**2))

    def features(self, past: torch.Tensor, mask: torch.Tensor):
        """past (B, A, H, 3) [m], mask (B, A) -> rel, vel (B, A, H, 3), last (B, A, 3), all normalised, and the
        prior (B, A, F, 3) in metres relative to the last observed point."""
        past = torch.where(mask[..., None, None], past, torch.zeros_like(past))
        past = torch.nan_to_num(past)
        last = past[:, :, -1, :]
        rel = (past - last[:, :, None, :]) / self.scale
        vel = torch.diff(rel, dim=2, prepend=rel[:, :, :1, :])
        if self.cfg.prior == "cv":
            prior = self.steps[:, None] * (past[:, :, -1:, :] - past[:, :, -2:-1, :])
        else:
            prior = torch.zeros(past.shape[:2] + (self.cfg.pred, 3), dtype=past.dtype, device=past.device)
        return rel, vel, last / self.scale, prior

    def _out(self, o: torch.Tensor, prior: torch.Tensor) -> torch.Tensor:
        """net output (..., T, 3) [net units] + prior (B, A, T, 3) [m] -> normalised relative (..., T, 3)."""
        if o.dim() == prior.dim() + 1:
            prior = prior[:, :, None]
        return (prior + o * self.res_scale) / self.scale

    def net_target(self, past: torch.Tensor, future: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """future (B, A, F, 3) [m] -> the net's target in net units (residual of the prior / res_scale)."""
        prior = self.features(past, mask)[3]
        last = torch.nan_to_num(past[:, :, -1:, :])
        return (torch.nan_to_num(future) - last - prior) / self.res_scale

    def forward(self, past: torch.Tensor, mask: torch.Tensor):
        """-> traj_n (B, A, F, 3), kp_n (B, A, 4, 3): normalised, relative to the last observed point. Nets
        without a key-point head give ``traj_n`` at the key-point steps as ``kp_n``."""
        rel, vel, last_n, prior = self.features(past, mask)
        traj, kp = self.net(rel, vel, last_n, mask)
        traj = self._out(traj, prior)
        if kp is None:
            return traj, traj.index_select(2, self.kp_index)
        return traj, self._out(kp, prior.index_select(2, self.kp_index))

    def sample(self, past: torch.Tensor, mask: torch.Tensor, n: int, generator=None) -> torch.Tensor:
        """-> (B, A, n, F, 3) normalised relative samples (``n`` copies of ``forward`` for deterministic nets)."""
        rel, vel, last_n, prior = self.features(past, mask)
        if hasattr(self.net, "sample"):
            return self._out(self.net.sample(rel, vel, last_n, mask, n, generator), prior)
        traj = self._out(self.net(rel, vel, last_n, mask)[0], prior)
        return traj[:, :, None].expand(-1, -1, n, -1, -1)

    @property
    def multimodal(self) -> bool:
        return hasattr(self.net, "sample")

    def to_world(self, rel_n: torch.Tensor, past: torch.Tensor) -> torch.Tensor:
        """rel_n (B, A, T, 3) or (B, A, S, T, 3) normalised relative -> world positions [m] (past[:, :, -1])."""
        last = past[:, :, -1:, :]
        if rel_n.dim() == 5:
            last = last[:, :, None]
        return rel_n * self.scale + last

    # -- numpy interface --------------------------------------------------------------------------------------
    def _check_rate(self, rate_hz):
        if (
            self.rate_hz is not None
            and rate_hz is not None
            and abs(rate_hz - self.rate_hz) > 1e-3 * self.rate_hz
        ):
            raise ValueError(f"predictor was trained at {self.rate_hz} Hz, asked to predict at {rate_hz} Hz")

    def _run(self, past, mask, rate_hz, samples: int = 0, pairs: int = 100_000):
        """-> [traj, kp] (deterministic) or [samples (B, A, S, F, 3)]; windows are processed in chunks of at most
        ``pairs`` agent pairs (the pooling is O(A^2)), each cropped to its present agents."""
        self._check_rate(rate_hz)
        past, mask = check_inputs(past, mask, self.cfg.obs)
        B, A = mask.shape
        F = self.cfg.pred
        shapes = [(B, A, samples, F, 3)] if samples else [(B, A, F, 3), (B, A, len(KP_STEPS), 3)]
        out = [np.full(sh, np.nan) for sh in shapes]
        self.eval()
        chunk = max(1, pairs // max(A * A, 1))
        gen = torch.Generator().manual_seed(self.cfg.seed)
        with torch.inference_mode():
            for i in range(0, B, chunk):
                m_np = mask[i : i + chunk]
                cols = np.flatnonzero(m_np.any(0))
                if cols.size == 0:
                    continue
                a = cols[-1] + 1
                p = torch.as_tensor(past[i : i + chunk, :a], dtype=torch.float32)
                m = torch.as_tensor(m_np[:, :a])
                res = [self.sample(p, m, samples, gen)] if samples else list(self(p, m))
                for o, r in zip(out, res, strict=True):
                    o[i : i + chunk, :a] = self.to_world(r, p).double().numpy()
        for x in out:
            x[~mask] = np.nan
        return out

    def predict(self, past: np.ndarray, mask: np.ndarray, rate_hz: float | None = None) -> np.ndarray:
        """past (B, A, 8, 3) [m], mask (B, A) -> (B, A, 12, 3) [m]; NaN rows for absent agents.
        ValueError on a wrong shape, NaN in a present agent's past, or a frame rate other than training's."""
        return self._run(past, mask, rate_hz)[0]

    def predict_samples(
        self, past: np.ndarray, mask: np.ndarray, rate_hz: float | None = None, samples: int | None = None
    ) -> np.ndarray:
        """Same inputs -> (B, A, S, 12, 3) [m], S = ``samples`` (default ``cfg.samples``); for deterministic
        nets S copies of ``predict``. Sampling uses its own generator seeded with ``cfg.seed`` (reproducible)."""
        return self._run(past, mask, rate_hz, samples=int(samples or self.cfg.samples))[0]

    def predict_keypoints(
        self, past: np.ndarray, mask: np.ndarray, rate_hz: float | None = None
    ) -> np.ndarray:
        """Same inputs -> key points (B, A, 4, 3) [m] at future steps 3, 6, 9, 12."""
        return self._run(past, mask, rate_hz)[1]


# -- checkpoints ----------------------------------------------------------------------------------------------
def save_checkpoint(
    path,
    model: LearnedPredictor,
    cfg: PredictorConfig,
    data_hash: str | None = None,
    metrics: dict | None = None,
) -> Path:
    """Write the predictor checkpoint (module docstring) atomically; returns the path."""
    ckpt = checkpoint.make_checkpoint(
        "predictor",
        cfg.model,
        cfg.to_dict(),
        {"scale": model.scale.tolist(), "res_scale": model.res_scale.tolist()},
        model.state_dict(),
        data_hash=data_hash,
        metrics={k: float(v) for k, v in (metrics or {}).items()},
        extra={"rate_hz": model.rate_hz},
    )
    return checkpoint.save_checkpoint(path, ckpt)


def load_checkpoint(path) -> tuple[LearnedPredictor, dict[str, Any]]:
    """-> (model in eval mode, the checkpoint dict). FileNotFoundError / ValueError with the reason."""
    ckpt = checkpoint.load_checkpoint(path, "predictor")
    return predictor_from_checkpoint(ckpt, str(path)), ckpt


def predictor_from_checkpoint(ckpt: dict[str, Any], where: str = "predictor checkpoint") -> LearnedPredictor:
    """A checked predictor checkpoint dict (also the one a refiner embeds) -> model in eval mode."""
    name = ckpt["model"]
    if name not in MODEL_NAMES:
        raise ValueError(f"{where}: unknown model {name!r} (available: {', '.join(MODEL_NAMES)})")
    cfg = PredictorConfig.from_dict(ckpt["config"], where=f"{where}: config")
    if cfg.model != name:
        raise ValueError(f"{where}: model {name!r} but config.model {cfg.model!r}")
    model = LearnedPredictor(cfg, rate_hz=ckpt["extra"].get("rate_hz"))
    model.load_state_dict(ckpt["state_dict"])
    return model.eval()
