"""Train a learned neighbour predictor on scene windows (paper §III-A training recipe).

``train(windows_train, windows_val, cfg) -> (model, history)``. Windows: any object with ``past`` (N, A, 8, 3),
``future`` (N, A, 12, 3) [m], ``mask`` (N, A) bool and ``rate_hz`` (``swarmrt.predictor.windows.Windows``).

Loss (metres / ``loss_unit``, see ``model``), over present agents and finite future frames only:
``ADE-L2 = mean_{agents, frames} ||T̂ - T||_2`` on the 12 frames plus ``kp_weight * mean ||q̂ - T[3,6,9,12]||_2``
on the key points (for nets without a key-point head q̂ is T̂ at those steps, i.e. those frames weigh more).
Multimodal nets (``nets_gen``) bring their own ``loss`` (winner-takes-all, CVAE ELBO, GAN variety +
adversarial); the GAN's discriminator takes one step with its own Adam (same lr) after each generator step.
Each batch is cropped to its largest present-agent count (the windows are packed, present agents first).
Optimiser: Adam(lr) with MultiStepLR(``lr_milestones``, ``lr_gamma``) stepped per epoch (paper: 5e-4, halved
after epoch 5); ``batch`` windows per step. The returned model holds the weights of the epoch with the best
validation ADE (the last epoch without validation windows).

Augmentation, per window, applied to past and future together in the world frame: ``aug_rotate`` a uniform
random rotation about z; ``aug_flip`` negate x and/or y, each with p = 0.5; ``aug_time_reverse`` with p = 0.5
concatenate past + future (20 frames), reverse the time order, and re-split into the first 8 (new past) and the
last 12 (new future) -- the scene played backwards, valid for kinematics without a preferred time direction;
``aug_vertical`` (probability) swap the x and z axes, so horizontal manoeuvres become climbs and descents (the
simulator has little vertical motion); ``aug_slow`` (probability) scale the window's motion about each agent's
last observed point by ``u^2``, u ~ U(0, 1): the same paths flown slower, down to hover (near-still tracks).

``--recordings DIR...`` adds the *train* files of those folders (whole-file split of
``swarmrt.predictor.recordings``, 10 Hz) to the training windows and their *val* files to the validation ones.

Deterministic for a given ``cfg.seed`` (torch and numpy seeded, ``torch.set_num_threads(cfg.num_threads)``).

CLI (``swarmrt train predictor``): ``--data DIR`` (our dataset: train split, val for the best epoch) or
``--eth-ucy ROOT --scene eth|hotel|univ|zara1|zara2`` (leave-one-out: that scene folder's train split, val for
the best epoch, 2.5 Hz, z = 0), ``--out CKPT [--model NAME] [--epochs N] [--config FILE.yaml|json] [--set k=v]``.
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import sys
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from swarmrt.config import parse_overrides
from swarmrt.predictor.model import LearnedPredictor, PredictorConfig, save_checkpoint
from swarmrt.predictor.nets import MODEL_NAMES


def _arrays(w):
    past = np.asarray(w.past, dtype=np.float32)
    future = np.asarray(w.future, dtype=np.float32)
    mask = np.asarray(w.mask, dtype=bool)
    if past.ndim != 4 or future.shape[:2] != past.shape[:2] or mask.shape != past.shape[:2]:
        raise ValueError(
            f"windows: inconsistent shapes past {past.shape}, future {future.shape}, mask {mask.shape}"
        )
    return past, future, mask


def augment(past: np.ndarray, future: np.ndarray, cfg: PredictorConfig, rng: np.random.Generator):
    """past (B, A, H, 3), future (B, A, F, 3) -> augmented copies (see module docstring)."""
    past, future = past.copy(), future.copy()
    B, H = past.shape[0], past.shape[2]
    if cfg.aug_time_reverse:
        rev = rng.random(B) < 0.5
        if rev.any():
            seq = np.concatenate([past[rev], future[rev]], axis=2)[:, :, ::-1]
            past[rev], future[rev] = seq[:, :, :H], seq[:, :, H:]
    if cfg.aug_rotate:
        th = rng.uniform(0, 2 * np.pi, B)
        c, s = np.cos(th)[:, None, None], np.sin(th)[:, None, None]
        for a in (past, future):
            x, y = a[..., 0].copy(), a[..., 1].copy()
            a[..., 0], a[..., 1] = c * x - s * y, s * x + c * y
    if cfg.aug_flip:
        sign = np.where(rng.random((B, 2)) < 0.5, -1.0, 1.0).astype(past.dtype)
        for a in (past, future):
            a[..., :2] *= sign[:, None, None, :]
    if cfg.aug_vertical:
        sw = rng.random(B) < cfg.aug_vertical
        for a in (past, future):
            a[sw] = a[sw][..., [2, 1, 0]]
    if cfg.aug_slow:
        k = np.where(rng.random(B) < cfg.aug_slow, rng.random(B) ** 2, 1.0).astype(past.dtype)[
            :, None, None, None
        ]
        last = past[:, :, -1:].copy()
        past, future = last + k * (past - last), last + k * (future - last)
    return past, future


def masked_loss(
    model: LearnedPredictor, past: torch.Tensor, future: torch.Tensor, mask: torch.Tensor, kp_weight: float
):
    """-> (loss, ADE-L2 term, key-point term), scalar tensors in metres / loss unit (key-point term 0 for nets
    with their own loss)."""
    valid = (mask[:, :, None] & torch.isfinite(future).all(-1)).float()  # (B, A, F)
    w = model.loss_weights
    net = model.net
    if hasattr(net, "loss"):
        rel, vel, last_n, _ = model.features(past, mask)
        loss, ade = net.loss(rel, vel, last_n, mask, model.net_target(past, future, mask), valid, w)
        return loss, ade, torch.zeros(())
    traj, kp = model(past, mask)
    target = (torch.nan_to_num(future) - torch.nan_to_num(past[:, :, -1:, :])) / model.scale
    unit = model.scale / model.res_scale * w  # normalised -> metres / loss unit, per axis
    d = torch.sqrt((((traj - target) * unit) ** 2).sum(-1) + 1e-12)
    ade = (d * valid).sum() / valid.sum().clamp(min=1)
    idx = model.kp_index
    vk = valid.index_select(2, idx)
    dk = torch.sqrt((((kp - target.index_select(2, idx)) * unit) ** 2).sum(-1) + 1e-12)
    kpl = (dk * vk).sum() / vk.sum().clamp(min=1)
    return ade + kp_weight * kpl, ade, kpl


def _d_loss(model: LearnedPredictor, past, future, mask):
    valid = (mask[:, :, None] & torch.isfinite(future).all(-1)).float()
    rel, vel, last_n, _ = model.features(past, mask)
    return model.net.d_loss(rel, vel, last_n, mask, model.net_target(past, future, mask), valid)


def evaluate(model: LearnedPredictor, past, future, mask, batch: int = 1024) -> dict[str, float]:
    """Deterministic ADE/FDE [m] over present agents (finite future frames) -> {"ade", "fde"}."""
    past, future, mask = np.asarray(past), np.asarray(future), np.asarray(mask, bool)
    pred = model.predict(past, mask, None)
    d = np.linalg.norm(pred - future, axis=-1)  # (B, A, F)
    ok = mask[:, :, None] & np.isfinite(d)
    return {
        "ade": float(d[ok].sum() / max(ok.sum(), 1)),
        "fde": float(d[..., -1][ok[..., -1]].sum() / max(ok[..., -1].sum(), 1)),
    }


def _crop(mask: np.ndarray) -> int:
    cols = np.flatnonzero(mask.any(0))
    return int(cols[-1]) + 1 if cols.size else 1


def train(windows_train, windows_val, cfg: PredictorConfig, progress: bool = True):
    """-> (LearnedPredictor in eval mode, history: list of per-epoch dicts epoch/loss/lr/val_ade/val_fde)."""
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.num_threads)
    rng = np.random.default_rng(cfg.seed)
    past, future, mask = _arrays(windows_train)
    if past.shape[2] != cfg.obs or future.shape[2] != cfg.pred:
        raise ValueError(
            f"windows have {past.shape[2]}/{future.shape[2]} frames, config wants {cfg.obs}/{cfg.pred}"
        )
    val = _arrays(windows_val) if windows_val is not None and len(windows_val.past) else None
    model = LearnedPredictor(cfg, rate_hz=getattr(windows_train, "rate_hz", None))
    model.fit_scale(past, future, mask)
    disc = getattr(model.net, "disc", None)
    d_ids = {id(p) for p in disc.parameters()} if disc is not None else set()
    opt = torch.optim.Adam([p for p in model.parameters() if id(p) not in d_ids], lr=cfg.lr)
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, milestones=list(cfg.lr_milestones), gamma=cfg.lr_gamma)
    d_opt = torch.optim.Adam(disc.parameters(), lr=cfg.lr) if disc is not None else None
    history, best, best_state = [], float("inf"), None
    bar = tqdm(range(cfg.epochs), disable=not progress, desc=f"train {cfg.model}")
    for epoch in bar:
        model.train()
        order = rng.permutation(len(past))
        tot, n = 0.0, 0
        for i in range(0, len(order), cfg.batch):
            j = order[i : i + cfg.batch]
            a = _crop(mask[j])
            p, f = augment(past[j, :a], future[j, :a], cfg, rng)
            p, f, m = torch.as_tensor(p), torch.as_tensor(f), torch.as_tensor(mask[j, :a])
            loss, _, _ = masked_loss(model, p, f, m, cfg.kp_weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            if d_opt is not None:
                d_opt.zero_grad()
                _d_loss(model, p, f, m).backward()
                d_opt.step()
            tot += float(loss.detach()) * len(j)
            n += len(j)
        rec = {"epoch": epoch + 1, "loss": tot / max(n, 1), "lr": opt.param_groups[0]["lr"]}
        sched.step()
        if val is not None:
            m = evaluate(model, *val)
            rec.update(val_ade=m["ade"], val_fde=m["fde"])
            if m["ade"] < best:
                best, best_state = m["ade"], copy.deepcopy(model.state_dict())
            bar.set_postfix(loss=f"{rec['loss']:.4f}", ade=f"{m['ade']:.3f}", fde=f"{m['fde']:.3f}")
            if progress:
                tqdm.write(
                    f"epoch {epoch + 1}: loss {rec['loss']:.4f} val ADE {m['ade']:.3f} FDE {m['fde']:.3f} m"
                )
        history.append(rec)
    if best_state is not None:
        model.load_state_dict(best_state)
    model.eval()
    return model, history


def data_hash(*ws) -> str:
    """sha256 (16 hex) over the past/future/mask bytes of the given windows."""
    h = hashlib.sha256()
    for w in ws:
        for a in _arrays(w):
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def _load_config_file(path: Path) -> dict:
    import json

    text = path.read_text()
    if path.suffix in (".yaml", ".yml"):
        import yaml

        d = yaml.safe_load(text) or {}
    else:
        d = json.loads(text)
    if not isinstance(d, dict):
        raise ValueError(f"{path}: expected a mapping of PredictorConfig keys")
    return d


def build_config(a: argparse.Namespace) -> PredictorConfig:
    """Config file < explicit flags < --set overrides (``swarmrt.config.parse_overrides``); ConfigError (a
    ValueError) naming each bad key as the run config does (``bogus: Extra inputs are not permitted``)."""
    d = _load_config_file(a.config) if a.config else {}
    for key, val in (
        ("model", a.model),
        ("epochs", a.epochs),
        ("width", a.width),
        ("seed", a.seed),
        ("num_threads", a.threads),
        ("prior", a.prior),
    ):
        if val is not None:
            d[key] = val
    if a.time_reverse:
        d["aug_time_reverse"] = True
    d.update(parse_overrides(a.set))
    return PredictorConfig.from_dict(d)


def load_training_windows(a: argparse.Namespace):
    """-> (train windows, val windows) for --data or --eth-ucy/--scene."""
    if a.eth_ucy is not None:
        from swarmrt.predictor.windows import windows_from_eth_ucy

        if not a.scene:
            raise ValueError("--eth-ucy needs --scene (eth, hotel, univ, zara1, zara2)")
        return (
            windows_from_eth_ucy(a.eth_ucy, a.scene, "train"),
            windows_from_eth_ucy(a.eth_ucy, a.scene, "val"),
        )
    from swarmrt.predictor.windows import windows_from_dataset  # lazy: not needed by train()

    out = [windows_from_dataset(a.data, a.scenarios, split) for split in ("train", "val")]
    if getattr(a, "recordings", None):
        from swarmrt.predictor.recordings import recording_windows
        from swarmrt.predictor.windows import concat_windows

        for i, split in enumerate(("train", "val")):
            rec, _ = recording_windows(a.recordings, split, out[i].rate_hz)
            out[i] = concat_windows([out[i], *rec.values()])
    return out[0], out[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="swarmrt train predictor",
        description=__doc__.splitlines()[0],
        epilog="Duration: about 30 min on the 2-core machine for 100 epochs of the decoupled model on the full "
        "dataset, --threads 1 (measured 2026-12-15 under load: 2.7 s per epoch on a 1,200-frame subset, scaled "
        "by the 8,000 frames). Progress bar on stderr (--quiet: none).",
    )
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", type=Path, help="our dataset directory")
    src.add_argument("--eth-ucy", type=Path, help="ETH/UCY leave-one-out root (../shared/data/real/eth_ucy)")
    ap.add_argument("--scene", default=None, help="ETH/UCY held-out scene (with --eth-ucy)")
    ap.add_argument(
        "--recordings", nargs="*", default=[], help="with --data: real recording folders (train/val files)"
    )
    ap.add_argument("--out", required=True, type=Path, help="checkpoint path to write")
    ap.add_argument("--config", type=Path, default=None, help="YAML/JSON file of PredictorConfig keys")
    ap.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="PredictorConfig override"
    )
    ap.add_argument("--model", default=None, choices=MODEL_NAMES)
    ap.add_argument("--epochs", type=int, default=None)
    ap.add_argument("--scenarios", nargs="*", default=None, help="scenario names (default: all)")
    ap.add_argument("--width", type=int, default=None)
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--prior", choices=("cv", "none"), default=None, help="coarse prior (default cv)")
    ap.add_argument("--time-reverse", action="store_true", help="enable time-reversal augmentation")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    try:
        cfg = build_config(a)
        wt, wv = load_training_windows(a)
    except ValueError as e:
        print(f"swarmrt train predictor: {e}", file=sys.stderr)
        return 2
    model, hist = train(wt, wv, cfg, progress=not a.quiet)
    metrics = {k: hist[-1][k] for k in ("val_ade", "val_fde") if hist and k in hist[-1]}
    if hist and "val_ade" in hist[0]:
        b = min(hist, key=lambda r: r["val_ade"])
        metrics = {"val_ade": b["val_ade"], "val_fde": b["val_fde"], "best_epoch": b["epoch"]}
    save_checkpoint(a.out, model, cfg, data_hash=data_hash(wt, wv), metrics=metrics)
    print(f"wrote {a.out} {metrics}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
