"""Building blocks shared by the deterministic (:mod:`.nets`) and multimodal (:mod:`.nets_gen`) predictors:
``mlp`` and the interaction-aware ``PastEncoder`` (xi_e)."""

from __future__ import annotations

import torch
from torch import nn


def mlp(n_in: int, hidden: int, n_out: int, depth: int = 2) -> nn.Sequential:
    """``depth`` Linear layers with ReLU between them: n_in -> hidden ... -> n_out."""
    layers: list[nn.Module] = []
    d = n_in
    for _ in range(depth - 1):
        layers += [nn.Linear(d, hidden), nn.ReLU()]
        d = hidden
    layers.append(nn.Linear(d, n_out))
    return nn.Sequential(*layers)


class PastEncoder(nn.Module):
    """LBEBM-style interaction-aware past encoder -> ξ_e (B, A, E).

    1. Per agent: h_i = MLP(flatten([rel, vel])) of (H*6,) -> (E,).
    2. Social pooling, masked dot-product attention over the scene: for agent i and every present agent j
       (itself included, so the softmax is never empty) a message m_ij = MLP([h_j, last_j - last_i]) and a key
       k_ij = W_k m_ij; weights softmax_j(q_i . k_ij / sqrt(E)) with q_i = W_q h_i; absent j get -inf.
    3. ξ_e = MLP([h_i, Σ_j w_ij m_ij]) (E,). Absent agents' rows are computed but meaningless (masked later).
    """

    def __init__(self, obs: int = 8, width: int = 64):
        super().__init__()
        self.obs, self.width = obs, width
        self.agent = mlp(obs * 6, width, width)
        self.msg = mlp(width + 3, width, width)
        self.q = nn.Linear(width, width)
        self.k = nn.Linear(width, width)
        self.out = mlp(2 * width, width, width)

    def forward(self, rel: torch.Tensor, vel: torch.Tensor, last: torch.Tensor, mask: torch.Tensor):
        B, A, H, _ = rel.shape
        h = self.agent(torch.cat([rel, vel], dim=-1).reshape(B, A, H * 6))  # (B, A, E)
        d = last[:, None, :, :] - last[:, :, None, :]  # (B, A_i, A_j, 3): last_j - last_i
        m = self.msg(torch.cat([h[:, None, :, :].expand(B, A, A, self.width), d], dim=-1))  # (B, A, A, E)
        score = (self.q(h)[:, :, None, :] * self.k(m)).sum(-1) / self.width**0.5  # (B, A, A)
        eye = torch.eye(A, dtype=torch.bool, device=rel.device)[None]
        allowed = mask[:, None, :] | eye  # j present, or j == i
        w = torch.softmax(score.masked_fill(~allowed, float("-inf")), dim=-1)
        pooled = (w[..., None] * m).sum(2)  # (B, A, E)
        return self.out(torch.cat([h, pooled], dim=-1))
