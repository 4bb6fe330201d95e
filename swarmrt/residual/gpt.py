"""``gpt``: a small GPT-style causal transformer over the (Omega, u, Delta) token sequence, generating Delta
autoregressively (the paper's generic sequence-model baseline).

Tokens (16 features, normalised with the training normaliser). Token k carries what is known at tick k: the
state measured at k and the previous tick's acceleration, force and residual (which only become known at k,
since ``a_{k-1} = (v_k - v_{k-1}) / dt``)::

    token_k = (p_k - p_{t-1}, v_k, a_{k-1}, u_{k-1}, Delta_{k-1}, flag)        flag 0: observed, 1: generated

With history H the observed tokens are k = t-H+1 .. t (built from hist rows 0..H-1 and, for k = t, plan row 0:
the measured state p_t, v_t -- sequence models use only row 0 of ``plan``, see :mod:`swarmrt.residual.base`), so
H >= 1. The causal transformer's output at token k is Delta-hat_k. Generation: after Delta-hat_t, the token for
t+1 is appended with the unknown p, v, a, u set to zero (the normalised mean), flag 1, and Delta-hat_t in the
Delta slot; and so on until Delta-hat_{t+T-1}. Training unrolls exactly this generation (free running,
gradients through the fed-back predictions) so that training and run time see the same inputs. Deterministic
(dropout only in training): std is zeros.

Architecture: Linear(16 -> d_model) + learned position embedding (H + T - 1 positions), ``n_layers`` pre-norm
blocks (causal multi-head self-attention with ``n_heads``, 4 x d_model GELU MLP, dropout), LayerNorm,
Linear(d_model -> 3); generation caches keys/values (exact for causal attention). Adam(``lr``), MSE over the T generated steps in normalised units, best-val weights kept.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from swarmrt.residual.learned import LearnedResidual, Normalizer, ResidualWindows
from swarmrt.residual.observer_fields import ObserverFields

N_TOKEN = 16


class GPTConfig(ObserverFields):
    history: int = Field(10, ge=1)
    horizon: int = 8
    d_model: int = 32
    n_heads: int = 2
    n_layers: int = 2
    dropout: float = 0.1
    lr: float = 1e-3
    batch: int = 256
    epochs: int = 10
    max_steps: int = 3000
    weight_decay: float = 0.0
    seed: int = 0
    num_threads: int = 1

    @field_validator("n_heads")
    @classmethod
    def _heads_divide_width(cls, n_heads: int, info: ValidationInfo) -> int:
        d_model = info.data.get("d_model")
        if n_heads < 1 or (d_model is not None and d_model % n_heads):
            raise ValueError(f"d_model ({d_model}) must be a multiple of n_heads ({n_heads})")
        return n_heads


def _net(cfg: GPTConfig):
    import torch
    import torch.nn.functional as F
    from torch import nn

    class Block(nn.Module):
        """Pre-norm causal self-attention + GELU MLP; keys/values of earlier tokens come from ``cache``."""

        def __init__(self) -> None:
            super().__init__()
            d = cfg.d_model
            self.n1, self.n2 = nn.LayerNorm(d), nn.LayerNorm(d)
            self.qkv, self.proj = nn.Linear(d, 3 * d), nn.Linear(d, d)
            self.mlp = nn.Sequential(nn.Linear(d, 4 * d), nn.GELU(), nn.Linear(4 * d, d))
            self.drop = nn.Dropout(cfg.dropout)

        def forward(self, x, cache=None):
            B, L, D = x.shape
            q, k, v = self.qkv(self.n1(x)).view(B, L, 3, cfg.n_heads, D // cfg.n_heads).permute(2, 0, 3, 1, 4)
            if cache is not None:  # x are new tokens after the cached ones (L == 1 while generating)
                k, v = torch.cat([cache[0], k], 2), torch.cat([cache[1], v], 2)
            a = F.scaled_dot_product_attention(
                q, k, v, is_causal=cache is None, dropout_p=cfg.dropout if self.training else 0.0
            )
            x = x + self.drop(self.proj(a.transpose(1, 2).reshape(B, L, D)))
            return x + self.drop(self.mlp(self.n2(x))), (k, v)

    class CausalGPT(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.embed = nn.Linear(N_TOKEN, cfg.d_model)
            self.pos = nn.Parameter(torch.zeros(cfg.history + cfg.horizon - 1, cfg.d_model))
            nn.init.normal_(self.pos, std=0.02)
            self.blocks = nn.ModuleList(Block() for _ in range(cfg.n_layers))
            self.norm = nn.LayerNorm(cfg.d_model)
            self.head = nn.Linear(cfg.d_model, 3)

        def step(self, tokens, caches, start: int):
            """New tokens (B, L, 16) at positions start.. -> Delta-hat at their positions (B, L, 3), caches."""
            h = self.embed(tokens) + self.pos[start : start + tokens.shape[1]]
            new = []
            for blk, c in zip(self.blocks, caches, strict=True):
                h, kv = blk(h, c)
                new.append(kv)
            return self.head(self.norm(h)), new

        def forward(self, tokens, horizon: int):
            """Observed tokens (B, H, 16) -> generated Delta-hat (B, T, 3), feeding its own predictions (exact
            key/value caching: causal attention leaves earlier positions unchanged)."""
            out, caches = [], [None] * len(self.blocks)
            pos, new = 0, tokens
            for j in range(horizon):
                d, caches = self.step(new, caches, pos)
                pos += new.shape[1]
                d = d[:, -1]
                out.append(d)
                if j + 1 < horizon:
                    flag = torch.ones(d.shape[0], 1, dtype=d.dtype)
                    zeros = torch.zeros(d.shape[0], 12, dtype=d.dtype)
                    new = torch.cat([zeros, d, flag], 1)[:, None]
            return torch.stack(out, 1)

    return CausalGPT()


class GPTResidual(LearnedResidual):
    name = "gpt"
    Config = GPTConfig

    def __init__(self, cfg: GPTConfig, normalizer: Normalizer | None = None) -> None:
        super().__init__(cfg, normalizer)
        self.net = None

    def tokens(self, hist: np.ndarray, plan: np.ndarray) -> np.ndarray:
        """hist (B, H, 15), plan (B, T, 6) -> observed tokens (B, H, 16) float32 (see module docstring)."""
        h, p = self.normalizer.apply(hist, plan)
        state = np.concatenate([h[:, 1:, :6], p[:, :1, :6]], 1)  # p, v of ticks t-H+1 .. t
        tok = np.concatenate([state, h[:, :, 6:15], np.zeros((h.shape[0], h.shape[1], 1))], -1)
        return tok.astype(np.float32)

    def _predict(self, tok: np.ndarray) -> np.ndarray:
        import torch

        self.net.eval()
        with torch.no_grad():
            return self.net(torch.from_numpy(tok), self.horizon).numpy().astype(np.float64)

    def fit(self, train: ResidualWindows, val: ResidualWindows | None = None, progress: bool = True) -> dict:
        import torch

        from swarmrt.residual.fitloop import fit_minibatch

        if not len(train):
            raise ValueError("gpt: no training windows")
        torch.manual_seed(self.cfg.seed)
        torch.set_num_threads(self.cfg.num_threads)
        self.normalizer = Normalizer.fit(train)
        x = torch.from_numpy(self.tokens(train.hist, train.plan))
        y = torch.from_numpy(self.normalizer.target_to(train.target).astype(np.float32))
        self.net = _net(self.cfg)
        opt = torch.optim.AdamW(self.net.parameters(), lr=self.cfg.lr, weight_decay=self.cfg.weight_decay)
        per_epoch = max(1, int(np.ceil(len(x) / self.cfg.batch)))
        steps = min(self.cfg.max_steps, self.cfg.epochs * per_epoch)
        return fit_minibatch(
            self,
            lambda idx: torch.mean((self.net(x[idx], self.horizon) - y[idx]) ** 2),
            len(x),
            opt,
            steps,
            self.cfg.batch,
            min(per_epoch, max(1, steps // 10)),
            val,
            progress,
            self.cfg.seed,
            clip_grad=1.0,
        )

    def _forecast(self, hist: np.ndarray, plan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.net is None:
            raise RuntimeError("gpt residual model has no network")
        mean = self.normalizer.target_from(self._predict(self.tokens(hist, plan)))
        return mean, np.zeros_like(mean)

    def get_state(self) -> dict[str, Any]:
        return {"net": self.net.state_dict()}

    def set_state(self, state: dict[str, Any]) -> None:
        self.net = _net(self.cfg)
        self.net.load_state_dict(state["net"])
        self.net.eval()
