"""``dnn``: Neural-Lander-style residual (Shi et al. 2019): a ReLU MLP with spectrally normalised layers.

A per-state regressor: for each planned row j, Delta-hat_j = f(v_j, z_j, u_{t-1}) with v_j (3,) [m/s] the planned
velocity, z_j [m] the planned absolute altitude (ground/ceiling effects; x, y are meaningless and not used) and
u_{t-1} (3,) [N] the last applied force (last row of ``hist``; the receding-horizon input proxy, so H >= 1).
Planned accelerations are not inputs (see :mod:`swarmrt.residual.base`). Deterministic: std is zeros.

As in Neural-Lander, every Linear layer is spectrally normalised
(``torch.nn.utils.parametrizations.spectral_norm``, spectral norm 1), so f is ``lipschitz``-Lipschitz in the
normalised inputs (the output is scaled by ``lipschitz``; ReLU is 1-Lipschitz). Inputs/outputs are normalised with
the training normaliser (v, u from ``Normalizer``; z with its own mean/std, kept in the state).

Training: MSE in normalised units over every (window, row) pair, Adam(``lr``), ``batch`` pairs per step,
``epochs`` passes (capped by ``max_steps``), weights of the best validation RMSE kept.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from swarmrt.residual.learned import LearnedResidual, Normalizer, ResidualWindows
from swarmrt.residual.observer_fields import ObserverFields


class DNNConfig(ObserverFields):
    """``history`` >= 1 because u_(t-1), the last row of ``hist``, is an input."""

    history: int = Field(1, ge=1)
    horizon: int = 8
    hidden: tuple[int, ...] = (64, 64, 64)
    lipschitz: float = 4.0
    lr: float = 1e-3
    batch: int = 512
    epochs: int = 20
    max_steps: int = 20000
    weight_decay: float = 0.0
    seed: int = 0
    num_threads: int = 1


def _net(cfg: DNNConfig):
    import torch
    from torch import nn
    from torch.nn.utils.parametrizations import spectral_norm

    class SNMLP(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            dims, layers = (7, *cfg.hidden, 3), []
            for i in range(len(dims) - 1):
                layers.append(spectral_norm(nn.Linear(dims[i], dims[i + 1])))
                if i < len(dims) - 2:
                    layers.append(nn.ReLU())
            self.body = nn.Sequential(*layers)
            self.register_buffer("scale", torch.tensor(float(cfg.lipschitz)))

        def forward(self, x):
            return self.scale * self.body(x)

    return SNMLP()


class DNNResidual(LearnedResidual):
    name = "dnn"
    Config = DNNConfig

    def __init__(self, cfg: DNNConfig, normalizer: Normalizer | None = None) -> None:
        super().__init__(cfg, normalizer)
        self.net = None
        self.z_mean, self.z_std = 0.0, 1.0

    def _inputs(self, hist: np.ndarray, plan: np.ndarray) -> np.ndarray:
        """-> (B, T, 7) normalised (v, z, u_{t-1})."""
        n = self.normalizer
        v = (plan[..., 3:6] - n.plan_mean[3:6]) / n.plan_std[3:6]
        z = (plan[..., 2:3] - self.z_mean) / self.z_std
        u = (hist[:, -1, 9:12] - n.hist_mean[9:12]) / n.hist_std[9:12]
        return np.concatenate([v, z, np.broadcast_to(u[:, None], v.shape)], -1).astype(np.float32)

    def _predict(self, x: np.ndarray) -> np.ndarray:
        import torch

        self.net.eval()
        with torch.no_grad():
            return self.net(torch.from_numpy(x)).numpy().astype(np.float64)

    def fit(self, train: ResidualWindows, val: ResidualWindows | None = None, progress: bool = True) -> dict:
        import torch

        from swarmrt.residual.fitloop import fit_minibatch

        if not len(train):
            raise ValueError("dnn: no training windows")
        torch.manual_seed(self.cfg.seed)
        torch.set_num_threads(self.cfg.num_threads)
        self.normalizer = Normalizer.fit(train)
        z = train.plan[..., 2]
        self.z_mean, self.z_std = float(z.mean()), float(max(z.std(), 1e-6))
        x = torch.from_numpy(self._inputs(train.hist, train.plan).reshape(-1, 7))
        y = torch.from_numpy(self.normalizer.target_to(train.target).reshape(-1, 3).astype(np.float32))
        self.net = _net(self.cfg)
        opt = torch.optim.Adam(self.net.parameters(), lr=self.cfg.lr, weight_decay=self.cfg.weight_decay)
        per_epoch = max(1, int(np.ceil(len(x) / self.cfg.batch)))
        steps = min(self.cfg.max_steps, self.cfg.epochs * per_epoch)
        return fit_minibatch(
            self,
            lambda idx: torch.mean((self.net(x[idx]) - y[idx]) ** 2),
            len(x),
            opt,
            steps,
            self.cfg.batch,
            per_epoch,  # validate once per epoch
            val,
            progress,
            self.cfg.seed,
        )

    def _forecast(self, hist: np.ndarray, plan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.net is None:
            raise RuntimeError("dnn residual model has no network")
        x = self._inputs(hist, plan)
        mean = self.normalizer.target_from(self._predict(x.reshape(-1, 7)).reshape(*plan.shape[:2], 3))
        return mean, np.zeros_like(mean)

    def get_state(self) -> dict[str, Any]:
        return {"net": self.net.state_dict(), "z_mean": self.z_mean, "z_std": self.z_std}

    def set_state(self, state: dict[str, Any]) -> None:
        self.net = _net(self.cfg)
        self.net.load_state_dict(state["net"])
        self.net.eval()
        self.z_mean, self.z_std = float(state["z_mean"]), float(state["z_std"])
