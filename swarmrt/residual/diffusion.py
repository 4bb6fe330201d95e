"""``diffusion`` residual model (paper §III-B, "DM-NMPC"): a conditional DDPM samples Delta_{t..t+T-1}.

Condition (see :mod:`swarmrt.residual.base` for why no later plan rows): the normalised observed history
hist (B, H, 15) (positions re-centred on the last observed one, ``Normalizer.apply``) flattened, plus plan row 0
(the measured p_t, v_t, 6): cond (B, 15 H + 6). Generated: x0 = normalised Delta (B, T, 3)
(``Normalizer.target_to``). ``forecast`` draws S samples per UAV in one batch and returns their mean and std
(de-normalised, [N]); the NMPC widens its separation margin with the std.

Sampling is a run-time choice (``sampler`` "ddim" | "ddpm", ``ddim_steps``, ``eta``, ``samples``): the same
checkpoint runs either way (``set_sampling``). Noise comes from a ``torch.Generator`` seeded with ``cfg.seed``
when the model is built or loaded, so a sequence of forecasts is reproducible.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from swarmrt.residual.learned import LearnedResidual, Normalizer, ResidualWindows
from swarmrt.residual.observer_fields import ObserverFields

# ``agent.residual=diffusion-fast``: one DDIM step, S = 2, every tick -- the configuration docs/RESIDUAL.md
# ("Second round") picks from ``swarmrt bench residual`` (speed and forecast quality vs the full sampler)
FAST_SAMPLING = {"steps": 1, "samples": 2, "resample_every": 1}


class DiffusionConfig(ObserverFields):
    """history H, horizon T [ticks]; K diffusion steps; Adam ``lr`` for ``steps`` steps of ``batch`` windows
    (paper: 2e-4, 50k, 256); U-Net ``width`` (channels of the first stage; x1, x2, x2); ``clip``: x0_hat clamp
    in normalised units (None: off); ``predict``: "x0" (default) or "eps" (the paper's eps_theta) -- on synthetic
    drag + wind windows, 300 steps, eps-prediction gave a val RMSE of 2.18 N with DDIM-5 (1.03 N DDPM; zero model
    1.41 N) and x0-prediction 0.21 N with every sampler; sampling: ``sampler``, ``ddim_steps``, ``eta``, ``samples``."""

    history: int = Field(10, ge=1)
    horizon: int = Field(8, ge=1)
    K: int = 20
    beta_max: float = 0.8
    clip: float | None = 5.0
    predict: Literal["x0", "eps"] = "x0"
    lr: float = 2e-4
    steps: int = 50000
    batch: int = 256
    width: int = 32
    sampler: Literal["ddim", "ddpm"] = "ddim"
    ddim_steps: int = 5
    eta: float = 0.0
    samples: int = Field(8, ge=1)
    val_every: int = 1000
    val_max: int = 2000
    seed: int = 0
    num_threads: int = 1

    @field_validator("ddim_steps")
    @classmethod
    def _steps_within_k(cls, steps: int, info: ValidationInfo) -> int:
        K = info.data.get("K")
        if K is not None and not 1 <= steps <= K:
            raise ValueError(f"need 1 <= ddim_steps <= K = {K}, got {steps}")
        return steps


class DiffusionResidual(LearnedResidual):
    """Delta-hat (B, T, 3) [N] as the mean of S DDPM/DDIM samples; std = their spread."""

    fast_sampling: ClassVar[dict[str, int]] = FAST_SAMPLING  # what ``diffusion-fast`` flies

    name: ClassVar[str] = "diffusion"
    Config: ClassVar[type] = DiffusionConfig

    def __init__(self, cfg: DiffusionConfig | None = None, normalizer: Normalizer | None = None) -> None:
        cfg = cfg or DiffusionConfig()
        super().__init__(cfg, normalizer)
        import torch

        from swarmrt.diffusion.ddpm import GaussianDiffusion
        from swarmrt.diffusion.unet import TemporalUNet

        torch.manual_seed(cfg.seed)
        net = TemporalUNet(3, cond_dim=cfg.history * 15 + 6, width=cfg.width)
        self.diff = GaussianDiffusion(
            net, K=cfg.K, clip=cfg.clip, beta_max=cfg.beta_max, predict=cfg.predict
        ).eval()
        self.generator = torch.Generator().manual_seed(cfg.seed)
        self.sampler, self.ddim_steps, self.eta, self.samples = (
            cfg.sampler,
            cfg.ddim_steps,
            cfg.eta,
            cfg.samples,
        )
        self._norm_t: tuple | None = None
        self.resample_every = 1  # R: draw new samples every R ticks, shift the forecast in between
        self._reuse: tuple | None = None  # (last hist rows (B, 15), age [ticks], mean, std (B, T, 3))
        self.fast = True  # run-time sampling through a traced U-Net
        self._traced: dict[int, Any] = {}

    # -- sampling settings ------------------------------------------------------------------------------------
    def set_sampling(
        self,
        sampler: str | None = None,
        steps: int | None = None,
        eta: float | None = None,
        samples: int | None = None,
        resample_every: int | None = None,
    ) -> None:
        """Change the run-time sampler ("ddim" | "ddpm"), DDIM steps, eta, S or the reuse period R (ticks)
        without retraining."""
        if sampler is not None:
            if sampler not in ("ddim", "ddpm"):
                raise ValueError(f"sampler must be 'ddim' or 'ddpm', got {sampler!r}")
            self.sampler = sampler
        if steps is not None:
            if not 1 <= steps <= self.cfg.K:
                raise ValueError(f"DDIM steps must be in 1..{self.cfg.K}, got {steps}")
            self.ddim_steps = int(steps)
        if eta is not None:
            self.eta = float(eta)
        if samples is not None:
            self.samples = max(int(samples), 1)
        if resample_every is not None:
            if int(resample_every) < 1:
                raise ValueError(f"resample_every must be >= 1, got {resample_every}")
            self.resample_every = int(resample_every)
        self._reuse = None

    @property
    def params_m(self) -> float:
        return sum(p.numel() for p in self.diff.parameters()) / 1e6

    # -- condition ----------------------------------------------------------------------------------------------
    def _cond(self, hist: np.ndarray, plan: np.ndarray) -> np.ndarray:
        """hist (B, H, 15), plan (B, >=1, 6) -> cond (B, 15 H + 6) float32 (normalised)."""
        h, p = self.normalizer.apply(hist, plan[:, :1])
        return np.concatenate([h.reshape(len(h), -1), p[:, 0]], axis=1).astype(np.float32)

    def _traced_net(self, n: int):
        """The U-Net traced for a step batch of n = B * S rows (cached per n; halves the per-call overhead of
        the small net on CPU). Same numbers as eager (tested); ``fast = False`` disables it."""
        if not self.fast:
            return None
        if n not in self._traced:
            from swarmrt.diffusion.unet import trace_for_sampling

            self._traced[n] = trace_for_sampling(self.diff.net, n, self.horizon)
        return self._traced[n]

    def _sample(self, cond, generator=None):
        """cond (B, Dc) tensor -> normalised samples (B, S, T, 3) tensor."""
        return self.diff.sample(
            cond,
            self.samples,
            (self.horizon, 3),
            sampler=self.sampler,
            steps=self.ddim_steps,
            eta=self.eta,
            generator=generator or self.generator,
            net=self._traced_net(cond.shape[0] * self.samples),
        )

    def _forecast(self, hist: np.ndarray, plan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """With ``resample_every`` R > 1 (the paper's reuse): a call whose hist is the previous call's advanced
        by exactly one tick (hist[:, -2] equals the previous hist[:, -1], so a gap, a new batch or repeated
        conditions always resample) returns the previous samples' forecast shifted by one row, the last row
        held, until R - 1 shifts have been made; then it samples again."""
        r = self._reuse
        if self.resample_every > 1 and r is not None and hist.shape[1] >= 2 and r[2].shape[0] == len(hist):
            if r[1] + 1 < self.resample_every and np.array_equal(hist[:, -2], r[0]):
                mean, std = (np.concatenate([a[:, 1:], a[:, -1:]], axis=1) for a in r[2:])
                self._reuse = (hist[:, -1].copy(), r[1] + 1, mean, std)
                return mean.copy(), std.copy()
        mean, std = self._sample_forecast(hist, plan)
        if self.resample_every > 1:
            self._reuse = (hist[:, -1].copy(), 0, mean, std)
            return mean.copy(), std.copy()
        return mean, std

    def _sample_forecast(self, hist: np.ndarray, plan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """hist (B, H, 15), plan (B, T, 6) -> mean, std over S fresh samples (B, T, 3) [N]."""
        import torch

        with torch.inference_mode():
            z = self._sample(torch.from_numpy(self._cond(hist, plan)))
            if self._norm_t is None:
                n = self.normalizer
                self._norm_t = tuple(
                    torch.as_tensor(a, dtype=torch.float32) for a in (n.target_std, n.target_mean)
                )
            std_t, mean_t = self._norm_t
            y = z * std_t + mean_t  # (B, S, T, 3) [N]
            mean = y.mean(1).double().numpy()
            std = y.std(1, correction=0).double().numpy() if y.shape[1] > 1 else np.zeros_like(mean)
        return mean, std

    # -- training -----------------------------------------------------------------------------------------------
    def fit(self, train: ResidualWindows, val: ResidualWindows | None = None, progress: bool = True) -> dict:
        """Adam on the eps-MSE for ``cfg.steps`` steps; every ``val_every`` steps and at the end the validation
        RMSE [N] of the sample mean (first ``val_max`` windows). Keeps the weights of the best validation RMSE.
        Returns {"train_loss", "val_rmse", "val_rmse_zero", "val_rmse_hold", "best_step", "steps"}."""

        self._traced.clear()
        fast, self.fast = self.fast, False  # the weights change: no frozen traced copies while fitting
        try:
            return self._fit(train, val, progress)
        finally:
            self.fast = fast
            self._traced.clear()

    def _fit(self, train: ResidualWindows, val: ResidualWindows | None, progress: bool) -> dict:
        import copy

        import torch
        from tqdm import tqdm

        cfg = self.cfg
        if train.hist.shape[1:] != (cfg.history, 15) or train.target.shape[1:] != (cfg.horizon, 3):
            raise ValueError(
                f"diffusion: windows are hist {train.hist.shape[1:]}, target {train.target.shape[1:]}; "
                f"config wants ({cfg.history}, 15), ({cfg.horizon}, 3)"
            )
        threads = torch.get_num_threads()
        torch.set_num_threads(cfg.num_threads)
        torch.manual_seed(cfg.seed)
        self.normalizer = Normalizer.fit(train)
        self._norm_t = None
        cond = torch.from_numpy(self._cond(train.hist, train.plan))
        x0 = torch.from_numpy(self.normalizer.target_to(train.target).astype(np.float32))
        vw = val.subset(np.arange(min(len(val), cfg.val_max))) if val is not None and len(val) else None
        opt = torch.optim.Adam(self.diff.parameters(), lr=cfg.lr)
        g = torch.Generator().manual_seed(cfg.seed)
        metrics: dict[str, Any] = {"steps": cfg.steps}
        best, best_state, ema = math.inf, None, None
        bar = tqdm(range(1, cfg.steps + 1), disable=not progress, desc="train diffusion residual")
        try:
            for step in bar:
                self.diff.train()
                j = torch.randint(0, len(x0), (cfg.batch,), generator=g)
                loss = self.diff.loss(x0[j], cond[j], generator=g)
                opt.zero_grad()
                loss.backward()
                opt.step()
                lv = float(loss.detach())
                ema = lv if ema is None else 0.98 * ema + 0.02 * lv
                if vw is not None and (step % cfg.val_every == 0 or step == cfg.steps):
                    self.diff.eval()
                    rmse = self.val_rmse(vw)
                    if rmse < best:
                        best, best_state = rmse, copy.deepcopy(self.diff.state_dict())
                        metrics["best_step"] = step
                    bar.set_postfix(loss=f"{ema:.4f}", val_rmse=f"{rmse:.3f}N")
                elif step % 50 == 0:
                    bar.set_postfix(loss=f"{ema:.4f}")
        finally:
            torch.set_num_threads(threads)
        if best_state is not None:
            self.diff.load_state_dict(best_state)
        self.diff.eval()
        metrics["train_loss"] = ema
        if vw is not None:
            tgt = vw.target
            metrics["val_rmse"] = best
            metrics["val_rmse_zero"] = float(np.sqrt(np.mean(tgt**2)))
            metrics["val_rmse_hold"] = float(np.sqrt(np.mean((tgt - vw.hist[:, -1:, 12:15]) ** 2)))
        self.generator.manual_seed(cfg.seed)
        return metrics

    def val_rmse(self, w: ResidualWindows, batch: int = 512) -> float:
        """RMSE [N] of the sample mean vs ``w.target`` over all windows, axes and ticks (fixed seed)."""
        import torch

        g = torch.Generator().manual_seed(self.cfg.seed + 1)
        se = 0.0
        with torch.inference_mode():
            for i in range(0, len(w), batch):
                c = torch.from_numpy(self._cond(w.hist[i : i + batch], w.plan[i : i + batch]))
                z = self._sample(c, g).mean(1).double().numpy()
                se += float(np.sum((self.normalizer.target_from(z) - w.target[i : i + batch]) ** 2))
        return math.sqrt(se / max(w.target.size, 1))

    # -- checkpoints --------------------------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        return {"net": {k: v.detach().cpu().clone() for k, v in self.diff.net.state_dict().items()}}

    def set_state(self, state: dict[str, Any]) -> None:
        self.diff.net.load_state_dict(state["net"])
        self.diff.eval()
        self._norm_t = None
        self._traced.clear()  # traced copies hold frozen weights
        self.generator.manual_seed(self.cfg.seed)


def config_from_dict(d: dict[str, Any]) -> DiffusionConfig:
    """DiffusionConfig from a dict; ConfigError (a ValueError) naming each bad key."""
    return DiffusionConfig.from_dict(d)
