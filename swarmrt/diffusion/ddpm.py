"""DDPM with K steps (paper: K = 20): schedule, eps-prediction loss, ancestral DDPM and DDIM samplers.

Notation (index k = 0 .. K-1, the net sees k): ``alpha_k = 1 - beta_k``, ``abar_k = prod_{i <= k} alpha_i``,
``abar_{-1} = 1``; forward process ``x_k = sqrt(abar_k) x_0 + sqrt(1 - abar_k) eps``, eps ~ N(0, I).

* Schedule: cosine (Nichol & Dhariwal 2021, as in diffuser): ``abar(t) = f(t) / f(0)``,
  ``f(t) = cos^2(((t / K) + s) / (1 + s) * pi / 2)``, s = 0.008, ``beta_k = 1 - abar(k + 1) / abar(k)`` clipped to
  [0, beta_max]. With K = 20, beta_0 ~ 0.008; the unclipped last beta is ~1 (abar_{K-1} ~ 6e-6 with diffuser's
  0.999), which makes x0_hat = (x - sqrt(1 - abar) eps_hat) / sqrt(abar) amplify eps errors 400x at the first
  reverse step (a 300-step toy model sampled means of 6 for a truth of 0.5). Default ``beta_max = 0.8``:
  abar_{K-1} ~ 1.2e-3, amplification 29x; the price is the signal left in x_{K-1} (sqrt(abar) = 0.035) while
  sampling starts from N(0, I): deterministic DDIM shrinks the sampled mean by ~3.5 % towards 0 (0.5: 8 %).
  A linear 1e-4..0.02 schedule would leave abar_{K-1} ~ 0.8 at K = 20.
* Loss: ``E_{k, eps} || eps - eps_theta(x_k, k, cond) ||^2`` (mean over all elements), k uniform in 0..K-1
  (``predict="x0"``: the net predicts x_0 instead, loss ``|| x0 - net ||^2``, as diffuser's ``predict_epsilon=False``;
  the samplers then use eps_hat = (x_k - sqrt(abar_k) x0_hat) / sqrt(1 - abar_k)).
* DDPM (ancestral): x_{K-1} ~ N(0, I); for k = K-1 .. 0: x0_hat from eps_theta, then
  ``x_{k-1} = c0_k x0_hat + c1_k x_k + sqrt(betatilde_k) z`` with the Gaussian posterior q(x_{k-1} | x_k, x0)
  (``c0 = beta sqrt(abar_{k-1}) / (1 - abar_k)``, ``c1 = (1 - abar_{k-1}) sqrt(alpha_k) / (1 - abar_k)``,
  ``betatilde_k = beta_k (1 - abar_{k-1}) / (1 - abar_k)``; no noise at k = 0).
* DDIM (Song et al. 2021): on a descending subsequence tau of 0..K-1 (``steps`` evenly spaced, always ending at
  0), ``x_prev = sqrt(abar_prev) x0_hat + sqrt(1 - abar_prev - sigma^2) eps_hat + sigma z`` with
  ``sigma = eta sqrt((1 - abar_prev) / (1 - abar_k)) sqrt(1 - abar_k / abar_prev)``. eta = 0: deterministic given
  x_{K-1}; steps = K and eta = 1: the same update as DDPM, draw for draw (tested).
* Optional ``clip``: x0_hat clamped to [-clip, clip] (and eps_hat recomputed from it for DDIM).

Samples: a condition batch of B gives S samples each, drawn as one batch of B * S -> (B, S, T, C). Noise comes
from the ``generator`` (a seeded ``torch.Generator``) when given.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn


def cosine_betas(K: int, s: float = 0.008, beta_max: float = 0.8) -> np.ndarray:
    """(K,) float64 betas of the cosine schedule, clipped to [0, beta_max] (see module docstring)."""
    t = np.arange(K + 1, dtype=np.float64) / K
    f = np.cos((t + s) / (1 + s) * math.pi / 2) ** 2
    abar = f / f[0]
    return np.clip(1 - abar[1:] / abar[:-1], 0.0, beta_max)


def ddim_timesteps(K: int, steps: int) -> list[int]:
    """Descending DDIM subsequence of 0..K-1 with ``steps`` entries (evenly spaced, from K-1 down to 0)."""
    if not 1 <= steps <= K:
        raise ValueError(f"DDIM steps must be in 1..{K}, got {steps}")
    if steps == 1:
        return [K - 1]
    return sorted({int(round(x)) for x in np.linspace(0, K - 1, steps)}, reverse=True)


class GaussianDiffusion(nn.Module):
    """Wraps a noise predictor ``net(x (N, T, C), k (N,), cond=, local=, cond_e=) -> (N, T, C)`` (e.g.
    :class:`~swarmrt.diffusion.unet.TemporalUNet`) with the K-step schedule, the loss and the samplers."""

    def __init__(
        self,
        net: nn.Module,
        K: int = 20,
        clip: float | None = None,
        beta_max: float = 0.8,
        predict: str = "eps",
    ) -> None:
        super().__init__()
        if K < 2:
            raise ValueError(f"GaussianDiffusion: K must be >= 2, got {K}")
        if predict not in ("eps", "x0"):
            raise ValueError(f"GaussianDiffusion: predict must be 'eps' or 'x0', got {predict!r}")
        self.net, self.K, self.clip, self.predict = net, int(K), clip, predict
        beta = cosine_betas(self.K, beta_max=beta_max)
        alpha = 1 - beta
        abar = np.cumprod(alpha)
        abar_prev = np.concatenate([[1.0], abar[:-1]])
        sched = {
            "beta": beta,
            "abar": abar,
            "abar_prev": abar_prev,
            "sqrt_abar": np.sqrt(abar),
            "sqrt_1m_abar": np.sqrt(1 - abar),
            "post_c0": beta * np.sqrt(abar_prev) / (1 - abar),
            "post_c1": (1 - abar_prev) * np.sqrt(alpha) / (1 - abar),
            "post_std": np.sqrt(beta * (1 - abar_prev) / (1 - abar)),
        }
        for name, v in sched.items():
            self.register_buffer(name, torch.as_tensor(v, dtype=torch.float32), persistent=False)
        self._abar64 = abar  # float64 copy for DDIM coefficients

    # -- training -------------------------------------------------------------------------------------------------
    def loss(
        self,
        x0: torch.Tensor,
        cond: torch.Tensor | None = None,
        local: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """x0 (B, T, C) clean (normalised) data, cond (B, Dc), local (B, T, Cl) -> scalar eps-MSE."""
        B = x0.shape[0]
        k = torch.randint(0, self.K, (B,), generator=generator, device=x0.device)
        eps = torch.randn(x0.shape, generator=generator, device=x0.device, dtype=x0.dtype)
        xk = self.sqrt_abar[k, None, None] * x0 + self.sqrt_1m_abar[k, None, None] * eps
        return torch.mean(
            (self.net(xk, k, cond=cond, local=local) - (eps if self.predict == "eps" else x0)) ** 2
        )

    # -- sampling -------------------------------------------------------------------------------------------------
    def _x0_eps(self, out: torch.Tensor, x: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Net output at step k -> (x0_hat (clamped if ``clip``), eps_hat consistent with it and x)."""
        if self.predict == "eps":
            x0 = (x - self.sqrt_1m_abar[k] * out) / self.sqrt_abar[k]
            if not self.clip:
                return x0, out
        else:
            x0 = out
        if self.clip:
            x0 = x0.clamp(-self.clip, self.clip)
        return x0, (x - self.sqrt_abar[k] * x0) / self.sqrt_1m_abar[k]

    @torch.no_grad()
    def sample(
        self,
        cond: torch.Tensor | None = None,
        samples: int = 1,
        shape: tuple[int, int] | None = None,
        *,
        local: torch.Tensor | None = None,
        batch: int | None = None,
        sampler: str = "ddim",
        steps: int | None = None,
        eta: float = 0.0,
        generator: torch.Generator | None = None,
        x_init: torch.Tensor | None = None,
        net: nn.Module | None = None,
    ) -> torch.Tensor:
        """-> (B, S, T, C) samples. ``net``: a stand-in for ``self.net`` with the same call signature (e.g. a
        traced copy for fast inference); the condition is still embedded by ``self.net``. cond (B, Dc), local (B, T, Cl), shape (T, C), S = ``samples``; B comes from
        cond, local, x_init or ``batch``. ``sampler`` "ddpm" (all K steps; ``steps``/``eta`` ignored) or "ddim"
        (``steps`` default K, ``eta``). ``x_init`` (B, S, T, C): the starting noise x_{K-1} (drawn if None)."""
        if sampler not in ("ddpm", "ddim"):
            raise ValueError(f"sampler must be 'ddpm' or 'ddim', got {sampler!r}")
        ref = next(t for t in (cond, local, x_init) if t is not None) if batch is None else None
        B = batch if batch is not None else ref.shape[0]
        if x_init is not None:
            B, S, T, C = x_init.shape
        else:
            S, (T, C) = samples, shape
        N = B * S
        cond_e = None
        if cond is not None:
            cond_e = self.net.embed_cond(cond).repeat_interleave(S, dim=0)
        if local is not None:
            local = local.repeat_interleave(S, dim=0)
        x = (
            x_init.reshape(N, T, C).to(self.beta.dtype)
            if x_init is not None
            else torch.randn((N, T, C), generator=generator, device=self.beta.device)
        )
        kv = torch.empty(N, dtype=torch.long, device=x.device)

        step_net = net or self.net

        def x0_eps(x: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
            return self._x0_eps(step_net(x, kv.fill_(k), local=local, cond_e=cond_e), x, k)

        if sampler == "ddpm":
            for k in range(self.K - 1, -1, -1):
                x0, _ = x0_eps(x, k)
                x = self.post_c0[k] * x0 + self.post_c1[k] * x
                if k > 0:
                    x = x + self.post_std[k] * torch.randn(x.shape, generator=generator, device=x.device)
        else:
            taus = ddim_timesteps(self.K, steps or self.K)
            for i, k in enumerate(taus):
                x0, eps = x0_eps(x, k)
                ab = self._abar64[k]
                ab_prev = self._abar64[taus[i + 1]] if i + 1 < len(taus) else 1.0
                sigma = eta * math.sqrt((1 - ab_prev) / (1 - ab) * (1 - ab / ab_prev))
                x = math.sqrt(ab_prev) * x0 + math.sqrt(max(1 - ab_prev - sigma**2, 0.0)) * eps
                if sigma > 0:
                    x = x + sigma * torch.randn(x.shape, generator=generator, device=x.device)
        return x.reshape(B, S, T, C)
