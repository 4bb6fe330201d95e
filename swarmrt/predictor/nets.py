"""Torch networks for the learned neighbour predictor (paper §III-A). Imported only by ``model``/``train``.

Shapes: B scenes (windows), A agents per scene, H = 8 past frames, F = 12 future frames, E encoder width.
All networks see *normalised agent-centric* inputs and emit *normalised relative* outputs:

* input ``rel`` (B, A, H, 3): past positions minus the agent's last observed position, divided by the per-axis
  scale (see ``model.LearnedPredictor``); ``vel`` (B, A, H, 3): frame-to-frame differences of ``rel``
  (``vel[..., 0, :] = 0``); ``last`` (B, A, 3): last observed positions divided by the scale (for the
  neighbours' relative positions); ``mask`` (B, A) bool, True = agent present.
* output ``traj`` (B, A, F, 3): future positions minus the last observed position, normalised; ``kp``
  (B, A, 4, 3) key points (future steps 3, 6, 9, 12) in the same units, or ``None`` for nets without a
  key-point head.

Outputs are in *net units*: ``model.LearnedPredictor`` adds them, times ``res_scale``, to the coarse prior
(constant-velocity extrapolation, or zero), see its docstring.

Every net has ``forward(rel, vel, last, mask) -> (traj, kp)``. Learned baselines (``LSTMSeq2Seq``, ``TCN``)
are per-agent (no interaction) and use the same interface; the multimodal Transformer/CVAE/GAN baselines live in
``nets_gen`` and add ``sample(..., n, generator) -> (B, A, n, F, 3)`` and their own training ``loss``.
"""

from __future__ import annotations

import torch
from torch import nn

from swarmrt.predictor.blocks import PastEncoder, mlp

__all__ = ["MODEL_NAMES", "METHOD_NAMES", "PastEncoder", "build_net", "mlp"]

N_KP = 4  # key points at future steps 3, 6, 9, 12


class DecoupledHead(nn.Module):
    """Axis-wise key points and decoders (the paper's predictor).

    q^λ = Φ_λ(ξ_e) (B, A, 4) for λ in x, y, z; ξ_k = Ψ([q^x; q^y; q^z]) (B, A, K);
    T^λ = Γ_λ([ξ_e, ξ_k]) (B, A, F). Γ_λ's parameters only reach the λ output; Φ_λ reaches the other axes
    only through Ψ.
    """

    def __init__(self, width: int = 64, key_width: int = 32, pred: int = 12):
        super().__init__()
        self.pred = pred
        self.phi = nn.ModuleList([mlp(width, width, N_KP) for _ in range(3)])
        self.psi = mlp(3 * N_KP, key_width, key_width)
        self.gamma = nn.ModuleList([mlp(width + key_width, width, pred) for _ in range(3)])

    def forward(self, xi_e: torch.Tensor):
        q = [phi(xi_e) for phi in self.phi]  # 3 x (B, A, 4)
        xi_k = self.psi(torch.cat(q, dim=-1))  # (B, A, K)
        z = torch.cat([xi_e, xi_k], dim=-1)
        traj = torch.stack([g(z) for g in self.gamma], dim=-1)  # (B, A, F, 3)
        return traj, torch.stack(q, dim=-1)  # kp (B, A, 4, 3)


class CoupledHead(nn.Module):
    """Ablation: one key-point head for all axes (ξ_e -> (4, 3)), Ψ over them, one joint decoder -> (F, 3)."""

    def __init__(self, width: int = 64, key_width: int = 32, pred: int = 12):
        super().__init__()
        self.pred = pred
        self.phi = mlp(width, width, N_KP * 3)
        self.psi = mlp(3 * N_KP, key_width, key_width)
        self.gamma = mlp(width + key_width, width, pred * 3)

    def forward(self, xi_e: torch.Tensor):
        q = self.phi(xi_e)  # (B, A, 12)
        xi_k = self.psi(q)
        traj = self.gamma(torch.cat([xi_e, xi_k], dim=-1))
        return traj.unflatten(-1, (self.pred, 3)), q.unflatten(-1, (N_KP, 3))


class KeypointNet(nn.Module):
    """PastEncoder + a key-point head (``DecoupledHead`` or ``CoupledHead``)."""

    def __init__(self, head: str, obs: int = 8, pred: int = 12, width: int = 64, key_width: int = 32):
        super().__init__()
        self.encoder = PastEncoder(obs, width)
        cls = {"decoupled": DecoupledHead, "coupled": CoupledHead}[head]
        self.head = cls(width, key_width, pred)

    def forward(self, rel, vel, last, mask):
        return self.head(self.encoder(rel, vel, last, mask))


class LSTMSeq2Seq(nn.Module):
    """Per-agent LSTM encoder over the H frames of [rel, vel] (6,), LSTMCell decoder unrolled F steps.

    The decoder input is its previous output position (starting at 0, the last observed point); each step
    emits a normalised displacement added to the previous position. No interaction, no key points.
    """

    def __init__(self, obs: int = 8, pred: int = 12, width: int = 64, **_):
        super().__init__()
        self.pred = pred
        self.enc = nn.LSTM(6, width, batch_first=True)
        self.dec = nn.LSTMCell(3, width)
        self.out = nn.Linear(width, 3)

    def forward(self, rel, vel, last, mask):
        B, A, H, _ = rel.shape
        x = torch.cat([rel, vel], dim=-1).reshape(B * A, H, 6)
        _, (h, c) = self.enc(x)
        h, c = h[0], c[0]
        p = torch.zeros(B * A, 3, dtype=rel.dtype, device=rel.device)
        outs = []
        for _ in range(self.pred):
            h, c = self.dec(p, (h, c))
            p = p + self.out(h)
            outs.append(p)
        return torch.stack(outs, dim=1).reshape(B, A, self.pred, 3), None


class TCN(nn.Module):
    """Per-agent 1-D temporal conv over the past: [rel, vel] (6 channels, H frames) -> 3 dilated causal-ish
    conv layers (kernel 3, dilations 1, 2, 4, ReLU, same length) -> flatten -> Linear -> (F, 3). No interaction.
    """

    def __init__(self, obs: int = 8, pred: int = 12, width: int = 64, **_):
        super().__init__()
        self.pred = pred
        layers: list[nn.Module] = []
        c = 6
        for dil in (1, 2, 4):
            layers += [nn.Conv1d(c, width, 3, padding=dil, dilation=dil), nn.ReLU()]
            c = width
        self.conv = nn.Sequential(*layers)
        self.out = nn.Linear(width * obs, pred * 3)

    def forward(self, rel, vel, last, mask):
        B, A, H, _ = rel.shape
        x = torch.cat([rel, vel], dim=-1).reshape(B * A, H, 6).transpose(1, 2)  # (B*A, 6, H)
        y = self.out(self.conv(x).flatten(1))
        return y.reshape(B, A, self.pred, 3), None


MODEL_NAMES = ("decoupled", "coupled", "lstm", "tcn", "transformer", "cvae", "gan")
# names in tables (paper Table I): the decoupled net is "ours", the coupled-head ablation "lbebm-coupled"
METHOD_NAMES = {"decoupled": "ours", "coupled": "lbebm-coupled"}


def build_net(
    name: str, obs: int = 8, pred: int = 12, width: int = 64, key_width: int = 32, cfg=None
) -> nn.Module:
    """Factory over ``MODEL_NAMES``; ValueError on an unknown name. ``cfg`` (a ``PredictorConfig``) gives the
    multimodal nets their sample count / latent size."""
    if name in ("transformer", "cvae", "gan"):
        from swarmrt.predictor.nets_gen import build_gen

        return build_gen(name, obs, pred, width, cfg)
    if name in ("decoupled", "coupled"):
        return KeypointNet(name, obs, pred, width, key_width)
    if name == "lstm":
        return LSTMSeq2Seq(obs, pred, width)
    if name == "tcn":
        return TCN(obs, pred, width)
    raise ValueError(f"unknown predictor model {name!r} (available: {', '.join(MODEL_NAMES)})")
