"""Input-dependent shrinkage of a learned forecast toward the constant-velocity prior (``ours-gated``).

For one agent with past ``p (8, 3)`` [m], the base model's forecast ``m (12, 3)`` and the constant-velocity one
``c (12, 3)`` (``c_k = p_8 + k (p_8 - p_7)``) the gated forecast is ``c + w(x) (m - c)``, with a logistic gate
``w(x) = sigmoid(b + coef . (phi(x) - mean) / std)`` in [0, 1]: w = 0 is constant velocity, w = 1 the model.

Features ``phi`` (``FEATURES``, all from the input window and the two forecasts, never from the future), at the
window's rate ``r`` [Hz], each ``log(max(value, 1e-3))``: ``speed`` = |p_8 - p_7| r [m/s]; ``mean_speed`` =
|p_8 - p_1| r / 7; ``vz`` = |z_8 - z_7| r; ``acc`` = |p_8 - 2 p_7 + p_6| r^2 [m/s^2]; ``jitter`` = RMS over the
window of the second differences r^2 [m/s^2]; ``dev`` = |m_12 - c_12| [m], how far the model leaves the prior;
plus ``turn`` = 1 - cos of the angle between the first and last 3-step displacements (0 when either is shorter
than 1 mm).

Calibration (:func:`calibrate`): on *validation* windows only (whole held-out files, see
``swarmrt.predictor.recordings``), minimise the mean over sets of the set's gated ADE relative to its
constant-velocity ADE (so a slow indoor set weighs as much as a racing one), plus ``l2 * |coef|^2``; full-batch
Adam, ``steps`` steps, from w = 0.5.
``mean``/``std`` (the feature normaliser) are the calibration windows' own.

Stored (nanoGPT style, inside the base model's checkpoint): a predictor checkpoint whose ``extra["gate"]`` is
``{"features", "mean", "std", "coef", "bias", "calibration"}``; :func:`save_gated` writes it, and
``swarmrt.predictor.methods.load_one`` returns a :class:`GatedPredictor` for it.

CLI: ``python -m swarmrt.predictor.gate --predictor CKPT --recordings DIR... [--data DS] --out GATED.pt``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

FEATURES = ("speed", "mean_speed", "vz", "acc", "jitter", "dev", "turn")
_FLOOR = 1e-3


def features(past: np.ndarray, cv: np.ndarray, model: np.ndarray, rate_hz: float) -> np.ndarray:
    """past (N, H, 3), cv and model (N, F, 3) [m] -> phi (N, len(FEATURES)) (module doc)."""
    past = np.asarray(past, float)
    r = float(rate_hz)
    d = np.diff(past, axis=1)  # (N, H-1, 3)
    dd = np.diff(d, axis=1)
    first, last = past[:, 3] - past[:, 0], past[:, -1] - past[:, -4]
    n1, n2 = np.linalg.norm(first, axis=1), np.linalg.norm(last, axis=1)
    ok = (n1 > 1e-3) & (n2 > 1e-3)
    cos = np.sum(first * last, axis=1) / np.where(ok, n1 * n2, 1.0)
    raw = [
        np.linalg.norm(d[:, -1], axis=1) * r,
        np.linalg.norm(past[:, -1] - past[:, 0], axis=1) * r / (past.shape[1] - 1),
        np.abs(d[:, -1, 2]) * r,
        np.linalg.norm(dd[:, -1], axis=1) * r * r,
        np.sqrt(np.mean(np.sum(dd**2, axis=2), axis=1)) * r * r,
        np.linalg.norm(model[:, -1] - cv[:, -1], axis=1),
    ]
    logs = [np.log(np.maximum(x, _FLOOR)) for x in raw]
    return np.column_stack([*logs, np.where(ok, 1.0 - cos, 0.0)])


def cv_forecast(past: np.ndarray, pred: int = 12) -> np.ndarray:
    """past (..., H, 3) -> constant-velocity forecast (..., pred, 3) [m]."""
    step = past[..., -1:, :] - past[..., -2:-1, :]
    return past[..., -1:, :] + np.arange(1, pred + 1)[:, None] * step


def gate_weights(gate: dict, phi: np.ndarray) -> np.ndarray:
    """gate dict (module doc), phi (N, F) -> w (N,) in [0, 1]."""
    z = (phi - np.asarray(gate["mean"])) / np.asarray(gate["std"])
    return 1.0 / (1.0 + np.exp(-(float(gate["bias"]) + z @ np.asarray(gate["coef"]))))


class GatedPredictor:
    """``base`` (any predictor with ``predict``) shrunk toward constant velocity by ``gate`` (module doc).

    ``predict(past (B, A, 8, 3), mask (B, A), rate_hz) -> (B, A, 12, 3)`` [m], NaN for absent agents;
    ``weights(...) -> (B, A)`` the gate (NaN for absent agents); ``predict_keypoints(...) -> (B, A, 4, 3)``.
    Deterministic only (no ``predict_samples``)."""

    def __init__(self, base, gate: dict, name: str = "ours-gated"):
        if list(gate.get("features", [])) != list(FEATURES):
            raise ValueError(f"gate features {gate.get('features')} are not this code's {list(FEATURES)}")
        self.base, self.gate, self.name = base, gate, name
        self.params_m = float(getattr(base, "params_m", 0.0) or 0.0) + (len(FEATURES) + 1) / 1e6
        self.rate = getattr(base, "rate", None)
        self.samples = 1

    def _parts(self, past, mask, rate_hz):
        past, mask = np.asarray(past, float), np.asarray(mask, bool)
        base = np.asarray(self.base.predict(past, mask, rate_hz), float)
        cv = cv_forecast(np.where(mask[..., None, None], past, 0.0), base.shape[2])
        w = np.full(mask.shape, np.nan)
        if mask.any():
            w[mask] = gate_weights(self.gate, features(past[mask], cv[mask], base[mask], rate_hz))
        return base, cv, w

    def weights(self, past: np.ndarray, mask: np.ndarray, rate_hz: float) -> np.ndarray:
        return self._parts(past, mask, rate_hz)[2]

    def predict(self, past: np.ndarray, mask: np.ndarray, rate_hz: float | None = None) -> np.ndarray:
        rate = rate_hz or self.rate
        base, cv, w = self._parts(past, mask, rate)
        out = cv + np.nan_to_num(w)[..., None, None] * (base - cv)
        out[~np.asarray(mask, bool)] = np.nan
        return out

    def predict_keypoints(
        self, past: np.ndarray, mask: np.ndarray, rate_hz: float | None = None
    ) -> np.ndarray:
        """Same inputs -> the gated forecast at future steps 3, 6, 9, 12: (B, A, 4, 3) [m]."""
        from swarmrt.predictor.keypoints import KP_STEPS

        return self.predict(past, mask, rate_hz)[:, :, [k - 1 for k in KP_STEPS]]


def flat(base, w, chunk: int = 256) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Windows -> present agents' (past (N, 8, 3), cv (N, 12, 3), base forecast (N, 12, 3), truth (N, 12, 3))."""
    ps, ms = [], []
    for i in range(0, len(w), chunk):
        sl = slice(i, i + chunk)
        m = w.mask[sl]
        ms.append(np.asarray(base.predict(w.past[sl], m, w.rate_hz))[m])
        ps.append(w.past[sl][m])
    past = np.concatenate(ps)
    return past, cv_forecast(past, w.pred), np.concatenate(ms), w.future[w.mask]


def calibrate(base, sets: dict, steps: int = 1000, l2: float = 1e-3, lr: float = 0.05, seed: int = 0):
    """base predictor, {name: Windows} of validation sets -> (gate dict, report {set: {ade_cv, ade_base,
    ade_gated, w_mean}}). See the module doc for the objective."""
    import torch

    torch.manual_seed(seed)
    parts = {k: flat(base, w) for k, w in sets.items() if len(w)}
    if not parts:
        raise ValueError("calibrate: no validation windows")
    rate = next(iter(sets.values())).rate_hz
    phi = np.concatenate([features(p, c, m, rate) for p, c, m, _ in parts.values()])
    mean, std = phi.mean(0), np.maximum(phi.std(0), 1e-6)
    z = torch.as_tensor((phi - mean) / std)
    c = torch.as_tensor(np.concatenate([x[1] for x in parts.values()]))
    m = torch.as_tensor(np.concatenate([x[2] for x in parts.values()]))
    y = torch.as_tensor(np.concatenate([x[3] for x in parts.values()]))
    cv_ade = [np.linalg.norm(x[1] - x[3], axis=-1).mean() for x in parts.values()]
    wt = torch.as_tensor(
        np.concatenate(
            [
                np.full(len(x[0]), 1.0 / (len(x[0]) * len(parts) * a))
                for x, a in zip(parts.values(), cv_ade, strict=True)
            ]
        )
    )
    coef = torch.zeros(len(FEATURES), dtype=torch.float64, requires_grad=True)
    bias = torch.zeros((), dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([coef, bias], lr=lr)
    for _ in range(steps):
        w = torch.sigmoid(bias + z @ coef)
        ade = torch.linalg.norm(c + w[:, None, None] * (m - c) - y, dim=-1).mean(-1)
        loss = (wt * ade).sum() + l2 * (coef**2).sum()
        opt.zero_grad()
        loss.backward()
        opt.step()
    gate = {
        "features": list(FEATURES),
        "mean": mean.tolist(),
        "std": std.tolist(),
        "coef": coef.detach().tolist(),
        "bias": float(bias.detach()),
    }
    report = {}
    for k, (p, cv, mod, tr) in parts.items():
        g = gate_weights(gate, features(p, cv, mod, rate))
        gated = cv + g[:, None, None] * (mod - cv)
        a = [float(np.linalg.norm(f - tr, axis=-1).mean()) for f in (cv, mod, gated)]
        report[k] = {"agents": len(p), "ade_cv": a[0], "ade_base": a[1], "ade_gated": a[2]}
        report[k]["w_mean"] = float(g.mean())
    gate["calibration"] = {"sets": report, "steps": steps, "l2": l2, "lr": lr}
    return gate, report


def save_gated(path, base_ckpt: dict, gate: dict) -> Path:
    """Write ``base_ckpt`` (a predictor checkpoint dict) with ``extra["gate"] = gate`` to ``path``."""
    from swarmrt import checkpoint

    ckpt = {**base_ckpt, "extra": {**base_ckpt["extra"], "gate": gate}}
    return checkpoint.save_checkpoint(path, checkpoint.plain(ckpt))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m swarmrt.predictor.gate", description=__doc__.splitlines()[0])
    ap.add_argument(
        "--predictor", required=True, type=Path, help="base predictor checkpoint (kind predictor)"
    )
    ap.add_argument("--recordings", nargs="*", default=[], help="folders/files; their *val* files calibrate")
    ap.add_argument("--data", type=Path, default=None, help="our dataset: its val split calibrates too")
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--l2", type=float, default=1e-3)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    import torch

    from swarmrt.checkpoint import load_checkpoint
    from swarmrt.predictor.model import predictor_from_checkpoint
    from swarmrt.predictor.recordings import recording_windows

    torch.set_num_threads(a.threads)
    base_ckpt = load_checkpoint(a.predictor, "predictor")
    if "gate" in base_ckpt["extra"]:
        print(f"{a.predictor}: already gated; give the base checkpoint", file=sys.stderr)
        return 2
    base = predictor_from_checkpoint(base_ckpt, str(a.predictor))
    sets, infos = recording_windows(a.recordings, "val", base.rate_hz or 10.0)
    if a.data is not None:
        from swarmrt.predictor.windows import windows_from_dataset

        sets["swarmrt"] = windows_from_dataset(a.data, None, "val")
    gate, report = calibrate(base, sets, a.steps, a.l2)
    gate["calibration"]["files"] = {k: v["files"] for k, v in infos.items()}
    gate["calibration"]["base"] = str(a.predictor)
    save_gated(a.out, base_ckpt, gate)
    for k, r in report.items():
        print(
            f"{k:<18} agents {r['agents']:>6}  ADE cv {r['ade_cv']:.4f}  base {r['ade_base']:.4f}  "
            f"gated {r['ade_gated']:.4f}  mean w {r['w_mean']:.2f}"
        )
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
