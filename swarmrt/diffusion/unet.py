"""Noise predictor eps_theta: a small temporal U-Net over sequences (diffuser / diffusion_policy style).

``TemporalUNet(channels=C, cond_dim=Dc, local_dim=Cl)(x (B, T, C), k (B,) int, cond (B, Dc), local (B, T, Cl))
-> eps (B, T, C)``. Layout (``d = width * mults``, default width 32 -> d = 32, 64, 64):

* input: x and the optional per-step local condition concatenated on channels, (B, T, C + Cl); T is
  zero-padded at the end to a multiple of 4 (two halvings) and cropped back, so any T >= 1 works (T = 8, 12: no pad);
* three encoder residual stages at lengths L, L/2, L/4 (stride-2 conv between), a middle block at L/4, two
  decoder stages (skip concatenation, nearest x2 upsampling + conv) back to L, then Conv1d(k) + GroupNorm +
  Mish and a 1x1 conv to C channels; tensors stay channels-last (N, L, C) and convs are GEMMs (``TemporalConv``);
* every residual block = two (Conv1d(kernel) + GroupNorm + Mish) with a 1x1 conv shortcut when channels change;
  the embedding e = [time_emb(k) (16), cond_emb(cond) (16)] (B, 32) enters each block as FiLM (Mish -> Linear ->
  per-channel scale and shift after the first conv);
* time_emb: sinusoidal(k) (16) -> Linear(16, 64) -> Mish -> Linear(64, 16); cond_emb: Linear(Dc, 64) -> Mish ->
  Linear(64, 16) (paper: two-layer MLPs, 64 hidden units, 16-dimensional embeddings).

``embed_cond(cond)`` and ``forward(..., cond_e=...)`` let a sampler embed the condition once per call.
"""

from __future__ import annotations

import math
import warnings

import torch
from torch import nn
from torch.nn import functional as F


def _groups(ch: int, want: int = 8) -> int:
    return math.gcd(ch, want)


def mish(x: torch.Tensor) -> torch.Tensor:
    """Mish x tanh(softplus(x)): ``F.mish`` when training; in inference the same values in-place, at about half
    its CPU time."""
    if x.requires_grad and torch.is_grad_enabled():
        return F.mish(x)
    return F.softplus(x).tanh_().mul_(x)


class SinusoidalEmbedding(nn.Module):
    """k (B,) -> (B, dim): [sin(k w_i), cos(k w_i)], w_i geometric from 1 to 1/10000."""

    def __init__(self, dim: int = 16) -> None:
        super().__init__()
        half = dim // 2
        self.register_buffer("freq", torch.exp(-math.log(10000.0) * torch.arange(half) / max(half - 1, 1)))

    def forward(self, k: torch.Tensor) -> torch.Tensor:
        a = k.float()[:, None] * self.freq[None]
        return torch.cat([a.sin(), a.cos()], dim=-1)


def mlp(d_in: int, hidden: int = 64, d_out: int = 16) -> nn.Sequential:
    """Two-layer MLP d_in -> hidden -> d_out with Mish in between."""
    return nn.Sequential(nn.Linear(d_in, hidden), nn.Mish(), nn.Linear(hidden, d_out))


class TemporalConv(nn.Module):
    """Conv1d over time on channels-last x (N, L, cin) -> (N, ceil(L / stride), cout), zero 'same' padding.

    Computed as one GEMM on the stacked shifted copies (N * L_out, kernel * cin) @ (kernel * cin, cout): for
    these tiny sequences several times faster on CPU than ``nn.Conv1d`` (oneDNN). ``weight`` (kernel * cin, cout)
    row ``j * cin + c`` multiplies x[t + j - kernel // 2, c]; initialised like ``nn.Conv1d``."""

    def __init__(self, cin: int, cout: int, kernel: int = 3, stride: int = 1) -> None:
        super().__init__()
        self.kernel, self.stride = kernel, stride
        bound = 1 / math.sqrt(cin * kernel)
        self.weight = nn.Parameter(torch.empty(kernel * cin, cout).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(cout).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        N, L, _ = x.shape
        k, s = self.kernel, self.stride
        if k > 1:
            xp = F.pad(x, (0, 0, k // 2, k // 2))
            n = (L + s - 1) // s
            x = torch.cat([xp[:, j : j + s * (n - 1) + 1 : s] for j in range(k)], dim=-1)
        return (x.reshape(-1, x.shape[-1]) @ self.weight + self.bias).view(N, -1, self.bias.shape[0])


class ConvBlock(nn.Module):
    """(N, L, cin) -> (N, L, cout): TemporalConv(kernel) + GroupNorm + Mish (channels-last)."""

    def __init__(self, cin: int, cout: int, kernel: int = 3) -> None:
        super().__init__()
        self.conv, self.norm = TemporalConv(cin, cout, kernel), nn.GroupNorm(_groups(cout), cout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return mish(self.norm(self.conv(x).transpose(1, 2)).transpose(1, 2))


class ResidualBlock(nn.Module):
    """x (N, L, cin), e (N, E) -> (N, L, cout): two ConvBlocks, FiLM(e) in between, 1x1-conv shortcut."""

    def __init__(self, cin: int, cout: int, emb_dim: int, kernel: int = 3) -> None:
        super().__init__()
        self.block1, self.block2 = ConvBlock(cin, cout, kernel), ConvBlock(cout, cout, kernel)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(emb_dim, 2 * cout))
        self.skip = TemporalConv(cin, cout, 1) if cin != cout else nn.Identity()

    def forward(self, x: torch.Tensor, e: torch.Tensor) -> torch.Tensor:
        scale, shift = self.film(e)[:, None, :].chunk(2, dim=-1)
        h = torch.addcmul(shift, self.block1(x), 1 + scale)
        return self.block2(h) + self.skip(x)


class TemporalUNet(nn.Module):
    """eps_theta over x (B, T, C); see the module docstring. ``cond_dim`` 0: no global condition; ``local_dim``
    0: no per-step condition."""

    def __init__(
        self,
        channels: int,
        cond_dim: int = 0,
        local_dim: int = 0,
        width: int = 32,
        mults: tuple[int, ...] = (1, 2, 2),
        kernel: int = 3,
        emb_hidden: int = 64,
        emb_dim: int = 16,
    ) -> None:
        super().__init__()
        if len(mults) != 3:
            raise ValueError(f"TemporalUNet: three residual stages expected, got mults={mults}")
        self.channels, self.cond_dim, self.local_dim = channels, cond_dim, local_dim
        self.time_emb = nn.Sequential(SinusoidalEmbedding(emb_dim), *mlp(emb_dim, emb_hidden, emb_dim))
        self.cond_emb = mlp(cond_dim, emb_hidden, emb_dim) if cond_dim else None
        e = emb_dim * (2 if cond_dim else 1)
        d = [width * m for m in mults]
        self.down = nn.ModuleList(
            [ResidualBlock(channels + local_dim, d[0], e, kernel), ResidualBlock(d[0], d[1], e, kernel),
             ResidualBlock(d[1], d[2], e, kernel)]
        )  # fmt: skip
        self.downsample = nn.ModuleList([TemporalConv(d[0], d[0], 3, 2), TemporalConv(d[1], d[1], 3, 2)])
        self.mid = ResidualBlock(d[2], d[2], e, kernel)
        self.up = nn.ModuleList(
            [ResidualBlock(2 * d[2], d[1], e, kernel), ResidualBlock(2 * d[1], d[0], e, kernel)]
        )
        self.upsample = nn.ModuleList([TemporalConv(d[1], d[1], 3), TemporalConv(d[0], d[0], 3)])
        self.final = nn.Sequential(ConvBlock(d[0], d[0], kernel), TemporalConv(d[0], channels, 1))

    def embed_cond(self, cond: torch.Tensor | None) -> torch.Tensor | None:
        """cond (B, Dc) -> (B, 16), or None for an unconditional net."""
        if self.cond_emb is None:
            return None
        if cond is None or cond.shape[-1] != self.cond_dim:
            got = None if cond is None else tuple(cond.shape)
            raise ValueError(f"TemporalUNet: cond must be (B, {self.cond_dim}), got {got}")
        return self.cond_emb(cond)

    def forward(
        self,
        x: torch.Tensor,
        k: torch.Tensor,
        cond: torch.Tensor | None = None,
        local: torch.Tensor | None = None,
        cond_e: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """x (B, T, C), k (B,) int in [0, K), cond (B, Dc) (or its embedding cond_e (B, 16)), local (B, T, Cl)
        -> eps (B, T, C)."""
        T = x.shape[1]
        h = x
        if self.local_dim:
            if local is None or local.shape[:2] != x.shape[:2] or local.shape[2] != self.local_dim:
                raise ValueError(
                    f"TemporalUNet: local must be (B, T, {self.local_dim}) = {tuple(x.shape[:2])}"
                )
            h = torch.cat([h, local], dim=-1)
        pad = (-T) % 4
        if pad:
            h = F.pad(h, (0, 0, 0, pad))
        t = self.time_emb(k)
        if self.cond_emb is not None:
            t = torch.cat([t, cond_e if cond_e is not None else self.embed_cond(cond)], dim=-1)
        skips = []
        for i, block in enumerate(self.down):
            h = block(h, t)
            skips.append(h)
            if i < 2:
                h = self.downsample[i](h)
        h = self.mid(h, t)
        for i, block in enumerate(self.up):
            h = block(torch.cat([h, skips[2 - i]], dim=-1), t)
            h = self.upsample[i](h.repeat_interleave(2, dim=1))
        return self.final(h)[:, :T]


class _StepNet(nn.Module):
    """net(x, k, cond_e) with the embedded condition as a positional input (traceable)."""

    def __init__(self, net: TemporalUNet) -> None:
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor, k: torch.Tensor, cond_e: torch.Tensor) -> torch.Tensor:
        return self.net(x, k, cond_e=cond_e)


def trace_for_sampling(net: TemporalUNet, n: int, T: int):
    """A frozen TorchScript trace of a conditional, local-free ``net`` for step batches x (n, T, C), k (n,),
    cond_e (n, 16), callable with the samplers' keyword signature ``(x, k, local=None, cond_e=...)``. The weights
    are frozen in: trace again after changing them."""
    ex = (
        torch.zeros(n, T, net.channels),
        torch.zeros(n, dtype=torch.long),
        torch.zeros(n, net.cond_emb[-1].out_features),
    )
    with torch.jit.optimized_execution(True), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the T padding branch is a constant for a fixed T: intended
        traced = torch.jit.freeze(torch.jit.trace(_StepNet(net).eval(), ex, check_trace=False))

    def step(x: torch.Tensor, k: torch.Tensor, local=None, cond_e=None) -> torch.Tensor:
        return traced(x, k, cond_e)

    return step
