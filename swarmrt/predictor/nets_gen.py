"""Multimodal learned baselines for Table I: a small MTR-like Transformer, a CVAE and a Social-GAN-like GAN.

Same conventions as ``nets`` (inputs ``rel, vel`` (B, A, H, 3), ``last`` (B, A, 3) normalised, ``mask`` (B, A);
outputs in net units, F future frames). Each net has

* ``forward(rel, vel, last, mask) -> (traj (B, A, F, 3), None)``: the deterministic prediction (Transformer:
  the top-scoring mode; CVAE/GAN: the latent at its prior mean, z = 0);
* ``sample(rel, vel, last, mask, n, generator) -> (B, A, n, F, 3)`` (Transformer: the n top-scoring of its
  ``modes`` queries, no randomness; CVAE/GAN: z ~ N(0, I) from ``generator``), for best-of-n evaluation;
* ``loss(rel, vel, last, mask, target, valid, w) -> (loss, ade)``: the training objective; ``target``
  (B, A, F, 3) in net units, ``valid`` (B, A, F) float, ``w`` (3,) per-axis weights so that
  ``||(o - target) * w||`` is the error in metres / loss unit. ``ade`` is that mean error (for logging).

The GAN also has ``disc`` (its discriminator, trained by its own optimiser) and ``d_loss(...)``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from swarmrt.predictor.blocks import PastEncoder, mlp


def _err(o: torch.Tensor, target: torch.Tensor, valid: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """o (B, A, K, F, 3), target (B, A, F, 3), valid (B, A, F) -> per-agent per-sample ADE (B, A, K)."""
    d = torch.sqrt((((o - target[:, :, None]) * w) ** 2).sum(-1) + 1e-12)  # (B, A, K, F)
    v = valid[:, :, None]
    return (d * v).sum(-1) / v.sum(-1).clamp(min=1)


def _present(valid: torch.Tensor) -> torch.Tensor:
    """(B, A) float: agents with at least one valid future frame."""
    return (valid.sum(-1) > 0).float()


def _mean(x: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    return (x * weight).sum() / weight.sum().clamp(min=1)


class MTRLite(nn.Module):
    """Agent-centric Transformer with learned multimodal queries (a small MTR).

    For each target agent i the scene is re-expressed around it: token j = MLP_a(past of j) + MLP_r(last_j -
    last_i) (positions of the others relative to i), one Transformer encoder layer over the present tokens
    (the target's own token always present). ``modes`` learned queries, each plus the target's encoded token,
    go through one Transformer decoder layer (self-attention among queries, cross-attention to the tokens);
    each query gives a trajectory (F, 3) and a score. Training: winner-takes-all regression on the mode closest
    to the truth plus cross-entropy of the scores towards it. Attention cost O(A^2) tokens per scene.
    """

    def __init__(self, obs: int = 8, pred: int = 12, width: int = 64, modes: int = 20, heads: int = 4):
        super().__init__()
        self.pred, self.width, self.modes = pred, width, modes
        self.agent = mlp(obs * 6, width, width)
        self.rel = mlp(3, width, width)
        self.enc = nn.TransformerEncoder(
            nn.TransformerEncoderLayer(width, heads, 2 * width, dropout=0.0, batch_first=True),
            1,
            enable_nested_tensor=False,
        )
        self.dec = nn.TransformerDecoder(
            nn.TransformerDecoderLayer(width, heads, 2 * width, dropout=0.0, batch_first=True), 1
        )
        self.query = nn.Parameter(0.1 * torch.randn(modes, width))
        self.traj = mlp(width, width, pred * 3)
        self.score = mlp(width, width, 1)

    def _modes(self, rel, vel, last, mask):
        """-> traj (B, A, K, F, 3), score logits (B, A, K)."""
        B, A, H, _ = rel.shape
        E = self.width
        h = self.agent(torch.cat([rel, vel], dim=-1).reshape(B, A, H * 6))  # (B, A, E)
        d = last[:, None, :, :] - last[:, :, None, :]  # (B, A_i, A_j, 3)
        tok = (h[:, None].expand(B, A, A, E) + self.rel(d)).reshape(B * A, A, E)
        eye = torch.eye(A, dtype=torch.bool, device=rel.device)[None]
        allowed = (mask[:, None, :] | eye).reshape(B * A, A)
        mem = self.enc(tok, src_key_padding_mask=~allowed)  # (B*A, A, E)
        own = torch.diagonal(mem.reshape(B, A, A, E), dim1=1, dim2=2).permute(0, 2, 1).reshape(B * A, 1, E)
        q = self.query[None] + own  # (B*A, K, E)
        out = self.dec(q, mem, memory_key_padding_mask=~allowed)
        traj = self.traj(out).reshape(B, A, self.modes, self.pred, 3)
        return traj, self.score(out).reshape(B, A, self.modes)

    def forward(self, rel, vel, last, mask):
        traj, score = self._modes(rel, vel, last, mask)
        best = score.argmax(-1)[..., None, None, None].expand(-1, -1, 1, self.pred, 3)
        return traj.gather(2, best)[:, :, 0], None

    def sample(self, rel, vel, last, mask, n: int, generator=None):
        traj, score = self._modes(rel, vel, last, mask)
        order = score.argsort(-1, descending=True)
        idx = order[..., torch.arange(n, device=rel.device) % self.modes]  # top-n (cycled if n > modes)
        return traj.gather(2, idx[..., None, None].expand(-1, -1, -1, self.pred, 3))

    def loss(self, rel, vel, last, mask, target, valid, w):
        traj, score = self._modes(rel, vel, last, mask)
        ade_k = _err(traj, target, valid, w)  # (B, A, K)
        best = ade_k.argmin(-1)
        reg = ade_k.gather(-1, best[..., None])[..., 0]
        ce = F.cross_entropy(score.flatten(0, 1), best.flatten(), reduction="none").reshape(best.shape)
        pw = _present(valid)
        reg = _mean(reg, pw)
        return reg + 0.1 * _mean(ce, pw), reg


class _LatentDecoder(nn.Module):
    """PastEncoder ξ_e (B, A, E) + latent z (B, A, n, L) -> MLP (3 layers) -> (B, A, n, F, 3)."""

    def __init__(self, obs: int, pred: int, width: int, latent: int):
        super().__init__()
        self.pred, self.latent = pred, latent
        self.encoder = PastEncoder(obs, width)
        self.dec = mlp(width + latent, width, pred * 3, depth=3)

    def decode(self, xi: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        B, A, n, _ = z.shape
        x = torch.cat([xi[:, :, None].expand(B, A, n, xi.shape[-1]), z], dim=-1)
        return self.dec(x).reshape(B, A, n, self.pred, 3)

    def _z(self, xi: torch.Tensor, n: int, generator=None) -> torch.Tensor:
        B, A, _ = xi.shape
        return torch.randn((B, A, n, self.latent), generator=generator, dtype=xi.dtype, device=xi.device)

    def forward(self, rel, vel, last, mask):
        xi = self.encoder(rel, vel, last, mask)
        return self.decode(xi, torch.zeros(xi.shape[:2] + (1, self.latent), dtype=xi.dtype))[:, :, 0], None

    def sample(self, rel, vel, last, mask, n: int, generator=None):
        xi = self.encoder(rel, vel, last, mask)
        return self.decode(xi, self._z(xi, n, generator))


class CVAE(_LatentDecoder):
    """Conditional VAE: prior z ~ N(0, I); posterior q(z | ξ_e, future) = N(μ, σ²) from an MLP over
    [ξ_e, flattened target]; loss = ADE-L2 of the decoded posterior sample + ``kl_weight`` * KL(q || prior)."""

    def __init__(self, obs=8, pred=12, width=64, latent=8, kl_weight=0.1):
        super().__init__(obs, pred, width, latent)
        self.kl_weight = kl_weight
        self.post = mlp(width + pred * 3, width, 2 * latent)

    def loss(self, rel, vel, last, mask, target, valid, w):
        xi = self.encoder(rel, vel, last, mask)
        mu, logvar = self.post(torch.cat([xi, target.flatten(2)], dim=-1)).chunk(2, dim=-1)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
        rec = _err(self.decode(xi, z[:, :, None]), target, valid, w)[..., 0]
        kl = 0.5 * (mu**2 + logvar.exp() - 1 - logvar).sum(-1)
        pw = _present(valid)
        rec = _mean(rec, pw)
        return rec + self.kl_weight * _mean(kl, pw), rec


class SocialGAN(_LatentDecoder):
    """Social-GAN-like generator (interaction-pooled encoder + noise + MLP decoder) with the variety loss
    (min over ``k`` samples of the ADE-L2, "kV") plus ``adv_weight`` * non-saturating adversarial loss from a
    per-agent MLP discriminator over [past rel, past vel, future] (real vs generated)."""

    def __init__(self, obs=8, pred=12, width=64, latent=8, k=20, adv_weight=0.05):
        super().__init__(obs, pred, width, latent)
        self.k, self.adv_weight = k, adv_weight
        self.disc = mlp(obs * 6 + pred * 3, width, 1, depth=3)

    def _d(self, rel, vel, fut):
        B, A, H, _ = rel.shape
        return self.disc(torch.cat([rel.reshape(B, A, H * 3), vel.reshape(B, A, H * 3), fut.flatten(2)], -1))[
            ..., 0
        ]

    def loss(self, rel, vel, last, mask, target, valid, w):
        xi = self.encoder(rel, vel, last, mask)
        o = self.decode(xi, self._z(xi, self.k))  # (B, A, k, F, 3)
        pw = _present(valid)
        variety = _mean(_err(o, target, valid, w).min(-1).values, pw)
        adv = _mean(F.softplus(-self._d(rel, vel, o[:, :, 0])), pw)
        return variety + self.adv_weight * adv, variety

    def d_loss(self, rel, vel, last, mask, target, valid):
        with torch.no_grad():
            fake = self.sample(rel, vel, last, mask, 1)[:, :, 0]
        full = (valid.min(-1).values > 0).float()  # agents with the whole future
        real = self._d(rel, vel, target)
        return _mean(F.softplus(-real), full) + _mean(F.softplus(self._d(rel, vel, fake)), full)


def build_gen(name: str, obs: int = 8, pred: int = 12, width: int = 64, cfg=None) -> nn.Module:
    """``transformer`` | ``cvae`` | ``gan``; ``cfg`` (PredictorConfig or None) gives samples/latent/weights."""
    samples = getattr(cfg, "samples", 20)
    latent = getattr(cfg, "latent", 8)
    if name == "transformer":
        return MTRLite(obs, pred, width, modes=samples)
    if name == "cvae":
        return CVAE(obs, pred, width, latent, getattr(cfg, "kl_weight", 0.1))
    if name == "gan":
        return SocialGAN(obs, pred, width, latent, samples, getattr(cfg, "adv_weight", 0.05))
    raise ValueError(f"unknown multimodal predictor {name!r} (transformer, cvae, gan)")
