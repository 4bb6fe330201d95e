"""Diffusion refinement of the decoupled predictor (Table I rows "ours-ddpm" / "ours-ddim").

The trained predictor gives a coarse forecast C (B, A, 12, 3) [m]; per present agent the diffusion core
(:mod:`swarmrt.diffusion`) generates the correction D = fine - C over the 12 future frames, conditioned on the
agent's past and its coarse forecast. Prediction = C + mean over S samples of D.

Per agent, with ``last`` = its last observed position and ``scale`` (3,) the predictor's normaliser [m]:
cond (24,) = ((past - last) / scale) flattened; local (12, 3) = (C - last) / scale (a per-frame channel input
of the U-Net); x0 (12, 3) = (D / scale) / ``res_std`` with ``res_std`` (3,) the per-axis std of D / scale on the
training windows. Agents are refined independently (interaction is the predictor's job); absent agents stay NaN.

Checkpoint: the :mod:`swarmrt.checkpoint` format, kind ``"refiner"``, ``model`` "diffusion", ``config``
(RefinerConfig), ``state_dict`` (the diffusion net), ``normalizer`` {scale, res_std}, ``extra`` {``predictor``:
the whole predictor checkpoint dict, embedded, so a refiner file is self-contained; ``predictor_path``,
``predictor_sha256`` of the file it was trained on; ``rate_hz``}.

CLI: ``python -m swarmrt.predictor.refine --predictor CKPT --data DIR --out CKPT [--sampler ddpm|ddim]
[--steps N] [--set key=value ...]``.
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import math
import sys
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from swarmrt import checkpoint
from swarmrt.config import ConfigError, parse_overrides
from swarmrt.config.learned import ModelConfig
from swarmrt.diffusion.ddpm import GaussianDiffusion
from swarmrt.diffusion.unet import TemporalUNet
from swarmrt.predictor.model import LearnedPredictor, load_checkpoint, predictor_from_checkpoint

OBS, PRED = 8, 12


class RefinerConfig(ModelConfig):
    """Diffusion core (K, beta_max, clip, predict, width), training (lr, steps, batch, val_every) and sampling
    (sampler, ddim_steps, eta, samples S). See :mod:`swarmrt.residual.diffusion` for why ``predict="x0"``.
    ``aug_rotate``: train on randomly rotated (about z) and x-flipped agents (past, coarse and residual together;
    without it the net memorises the training headings: docs/PREDICTION.md, "the diffusion forecast as a
    generative model")."""

    K: int = 20
    beta_max: float = 0.8
    clip: float | None = 5.0
    predict: Literal["x0", "eps"] = "x0"
    width: int = 32
    lr: float = 1e-3
    steps: int = 3000
    batch: int = 256
    val_every: int = 500
    sampler: Literal["ddim", "ddpm"] = "ddim"
    ddim_steps: int = 5
    eta: float = 0.0
    samples: int = 8
    seed: int = 0
    num_threads: int = 1
    aug_rotate: bool = False


def rotate_xy(xs: list[torch.Tensor], generator=None) -> list[torch.Tensor]:
    """Tensors (N, T_i, 3) [m, relative to each agent's last observed point] -> the same with one random
    rotation about z and a random x flip (p = 0.5) per agent, shared by all tensors of the list."""
    n = xs[0].shape[0]
    th = torch.rand(n, generator=generator) * (2 * math.pi)
    flip = torch.where(torch.rand(n, generator=generator) < 0.5, -1.0, 1.0)
    c, s = torch.cos(th), torch.sin(th)
    rot = torch.stack([torch.stack([c * flip, -s], -1), torch.stack([s * flip, c], -1)], -2)  # (N, 2, 2)
    return [
        torch.cat([torch.einsum("nij,ntj->nti", rot.to(x.dtype), x[..., :2]), x[..., 2:]], -1) for x in xs
    ]


class Refiner:
    """Window interface of the predictors: ``predict(past (B, A, 8, 3), mask (B, A), rate_hz) -> (B, A, 12, 3)``."""

    def __init__(
        self, predictor: LearnedPredictor, cfg: RefinerConfig, res_std: np.ndarray | None = None
    ) -> None:
        self.predictor, self.cfg = predictor.eval(), cfg
        torch.manual_seed(cfg.seed)
        net = TemporalUNet(3, cond_dim=OBS * 3, local_dim=3, width=cfg.width)
        self.diff = GaussianDiffusion(
            net, K=cfg.K, clip=cfg.clip, beta_max=cfg.beta_max, predict=cfg.predict
        ).eval()
        self.scale = predictor.scale.detach().double().numpy()
        self.res_std = np.ones(3) if res_std is None else np.asarray(res_std, float)
        self.rate = float(predictor.rate_hz or 0.0)
        self.generator = torch.Generator().manual_seed(cfg.seed)
        self.sampler = cfg.sampler

    @property
    def name(self) -> str:
        return f"ours-{self.sampler}"

    @property
    def params_m(self) -> float:
        n = sum(p.numel() for p in self.diff.parameters()) + sum(
            p.numel() for p in self.predictor.parameters()
        )
        return n / 1e6

    def features(self, past: np.ndarray, coarse: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Present agents' past (N, 8, 3), coarse (N, 12, 3) [m] -> cond (N, 24), local (N, 12, 3) float32."""
        last = past[:, -1:, :]
        cond = ((past - last) / self.scale).reshape(len(past), -1)
        local = (coarse - last) / self.scale
        return torch.as_tensor(cond, dtype=torch.float32), torch.as_tensor(local, dtype=torch.float32)

    @property
    def mean_of(self) -> int:
        """Samples averaged by ``predict`` (the deterministic row)."""
        return int(self.cfg.samples)

    @property
    def samples(self) -> int:
        """S of the deterministic row's mean (``cfg.samples``); ``methods.n_samples`` gives best-of rows."""
        return int(self.cfg.samples)

    def draw(
        self, past: np.ndarray, coarse: np.ndarray, S: int, generator=None, batch: int = 4096
    ) -> np.ndarray:
        """(N, 8, 3), (N, 12, 3) [m] -> S sampled corrections (N, S, 12, 3) [m]; all S samples of a chunk of
        ``batch`` agents go through the net as one batch of chunk * S sequences per denoising step."""
        out = np.zeros((len(past), S, PRED, 3))
        steps = self.cfg.ddim_steps if self.sampler == "ddim" else None
        with torch.inference_mode():
            for i in range(0, len(past), batch):
                cond, local = self.features(past[i : i + batch], coarse[i : i + batch])
                z = self.diff.sample(
                    cond, S, (PRED, 3), local=local, sampler=self.sampler, steps=steps,
                    eta=self.cfg.eta, generator=generator or self.generator,
                )  # fmt: skip
                out[i : i + batch] = z.double().numpy() * self.res_std * self.scale
        return out

    def correction(self, past: np.ndarray, coarse: np.ndarray, generator=None) -> np.ndarray:
        """(N, 8, 3), (N, 12, 3) [m] -> mean correction (N, 12, 3) [m] over S = ``cfg.samples`` samples."""
        return self.draw(past, coarse, self.cfg.samples, generator).mean(1)

    def predict(self, past: np.ndarray, mask: np.ndarray, rate_hz: float | None = None) -> np.ndarray:
        """past (B, A, 8, 3) [m], mask (B, A) -> (B, A, 12, 3) [m], NaN rows for absent agents. ValueError on bad
        shapes, NaN for a present agent, or another frame rate (checked by the predictor). The deterministic
        row: coarse + the mean of ``cfg.samples`` sampled corrections."""
        coarse = self.predictor.predict(past, mask, rate_hz)
        mask = np.asarray(mask, bool)
        if mask.any():
            p = np.asarray(past, float)[mask]
            coarse[mask] = coarse[mask] + self.correction(p, coarse[mask])
        return coarse

    def predict_samples(
        self, past: np.ndarray, mask: np.ndarray, rate_hz: float | None = None, samples: int | None = None
    ) -> np.ndarray:
        """Same inputs -> (B, A, S, 12, 3) [m] (S = ``samples``, default ``cfg.samples``): coarse + each sampled
        correction; NaN for absent agents."""
        S = int(samples or self.cfg.samples)
        coarse = self.predictor.predict(past, mask, rate_hz)
        mask = np.asarray(mask, bool)
        out = np.repeat(coarse[:, :, None], S, axis=2)
        if mask.any():
            p = np.asarray(past, float)[mask]
            out[mask] = out[mask] + self.draw(p, coarse[mask], S)
        return out


def training_batches(ref: Refiner, past: np.ndarray, coarse: np.ndarray, fut: np.ndarray):
    """Training agents past (N, 8, 3), coarse, fut (N, 12, 3) [m] -> ``batch(generator) -> (x0 (b, 12, 3),
    cond (b, 24), local (b, 12, 3))`` float32 of ``cfg.batch`` random agents (rotated/flipped when
    ``cfg.aug_rotate``: past, coarse and residual together, before normalising)."""
    last = past[:, -1:, :]
    rel = [torch.as_tensor(x, dtype=torch.float32) for x in (past - last, coarse - last, fut - coarse)]
    scale = torch.as_tensor(ref.scale, dtype=torch.float32)
    res = scale * torch.as_tensor(ref.res_std, dtype=torch.float32)

    def batch(g: torch.Generator):
        j = torch.randint(0, len(past), (ref.cfg.batch,), generator=g)
        p, c, d = [x[j] for x in rel]
        if ref.cfg.aug_rotate:
            p, c, d = rotate_xy([p, c, d], g)
        return d / res, (p / scale).reshape(len(j), -1), c / scale

    return batch


def _agents(w, predictor: LearnedPredictor):
    """Windows -> present agents' past (N, 8, 3), coarse (N, 12, 3), future (N, 12, 3) [m]."""
    coarse = predictor.predict(w.past, w.mask, w.rate_hz)
    return w.past[w.mask], coarse[w.mask], w.future[w.mask]


def _ade_fde(pred: np.ndarray, fut: np.ndarray) -> tuple[float, float]:
    d = np.linalg.norm(pred - fut, axis=-1)
    return float(d.mean()), float(d[:, -1].mean())


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def train_refiner(
    predictor_ckpt,
    data_dir,
    out,
    cfg: RefinerConfig | None = None,
    progress: bool = True,
    report: bool = True,
) -> dict:
    """Fit the refiner on the train split of ``data_dir`` (model selection on val), report test ADE/FDE [m] of
    coarse vs refined (deterministic protocol: one prediction per agent; ``report=False``: skip that report,
    which samples val and test with both samplers), write the checkpoint ``out``."""
    from tqdm import tqdm

    from swarmrt.predictor.train import data_hash
    from swarmrt.predictor.windows import windows_from_dataset

    cfg = cfg or RefinerConfig()
    threads = torch.get_num_threads()
    torch.set_num_threads(cfg.num_threads)
    predictor, pckpt = load_checkpoint(predictor_ckpt)
    ws = {s: windows_from_dataset(data_dir, None, s) for s in ("train", "val", "test")}
    data = {s: _agents(w, predictor) for s, w in ws.items()}
    past, coarse, fut = data["train"]
    ref = Refiner(predictor, cfg)
    d = (fut - coarse) / ref.scale
    ref.res_std = np.maximum(d.reshape(-1, 3).std(0), 1e-6)
    batch_of = training_batches(ref, past, coarse, fut)
    opt = torch.optim.Adam(ref.diff.parameters(), lr=cfg.lr)
    g = torch.Generator().manual_seed(cfg.seed)
    metrics: dict[str, Any] = {"steps": cfg.steps, "train_agents": len(past)}
    best, best_state, ema = math.inf, None, None
    vp, vc, vf = data["val"]
    bar = tqdm(range(1, cfg.steps + 1), disable=not progress, desc="train refiner")
    try:
        for step in bar:
            ref.diff.train()
            x0, cond, local = batch_of(g)
            loss = ref.diff.loss(x0, cond, local, generator=g)
            opt.zero_grad()
            loss.backward()
            opt.step()
            ema = float(loss.detach()) if ema is None else 0.98 * ema + 0.02 * float(loss.detach())
            if len(vp) and (step % cfg.val_every == 0 or step == cfg.steps):
                ref.diff.eval()
                ade = _ade_fde(vc + ref.correction(vp, vc, torch.Generator().manual_seed(1)), vf)[0]
                if ade < best:
                    best, best_state, metrics["best_step"] = ade, copy.deepcopy(ref.diff.state_dict()), step
                bar.set_postfix(loss=f"{ema:.4f}", val_ade=f"{ade:.3f}")
    finally:
        torch.set_num_threads(threads)
    if best_state is not None:
        ref.diff.load_state_dict(best_state)
    ref.diff.eval()
    metrics["train_loss"] = ema
    for split in ("val", "test") if report else ():
        p, c, f = data[split]
        if len(p):
            metrics[f"{split}_ade_coarse"], metrics[f"{split}_fde_coarse"] = _ade_fde(c, f)
            for s in ("ddim", "ddpm"):
                ref.sampler = s
                r = c + ref.correction(p, c, torch.Generator().manual_seed(1))
                metrics[f"{split}_ade_{s}"], metrics[f"{split}_fde_{s}"] = _ade_fde(r, f)
    ref.sampler = cfg.sampler
    save_refiner(out, ref, pckpt, Path(predictor_ckpt), data_hash(*ws.values()), metrics)
    return metrics


def save_refiner(path, ref: Refiner, pckpt: dict, ppath: Path, data_hash: str | None, metrics: dict) -> Path:
    """Write the refiner checkpoint (module docstring) atomically; ``pckpt`` is the predictor's checkpoint dict
    (``model.load_checkpoint``), read from ``ppath``."""
    ppath = Path(ppath)
    ckpt = checkpoint.make_checkpoint(
        "refiner",
        "diffusion",
        ref.cfg.to_dict(),
        {"scale": ref.scale.tolist(), "res_std": ref.res_std.tolist()},
        ref.diff.net.state_dict(),
        data_hash=data_hash,
        metrics={k: float(v) for k, v in metrics.items()},
        extra={
            "predictor": pckpt,
            "predictor_path": str(ppath),
            "predictor_sha256": _sha256(ppath) if ppath.is_file() else None,
            "rate_hz": ref.rate or None,
        },
    )
    return checkpoint.save_checkpoint(path, ckpt)


def load_refiner(path, sampler: str | None = None) -> Refiner:
    """-> Refiner (eval mode), sampler from the checkpoint unless given. FileNotFoundError / ValueError."""
    return refiner_from_checkpoint(checkpoint.load_checkpoint(path, "refiner"), sampler, str(path))


def refiner_from_checkpoint(
    ckpt: dict, sampler: str | None = None, where: str = "refiner checkpoint"
) -> Refiner:
    """A checked refiner checkpoint dict -> Refiner (eval mode) with its embedded predictor."""
    if sampler is not None and sampler not in ("ddim", "ddpm"):
        raise ValueError(f"sampler must be 'ddim' or 'ddpm', got {sampler!r}")
    predictor = predictor_from_checkpoint(ckpt["extra"]["predictor"], f"{where} (embedded predictor)")
    cfg = RefinerConfig.from_dict(ckpt["config"], where=f"{where}: config")
    ref = Refiner(predictor, cfg, np.asarray(ckpt["normalizer"]["res_std"]))
    ref.diff.net.load_state_dict(ckpt["state_dict"])
    ref.diff.eval()
    if sampler is not None:
        ref.sampler = sampler
    return ref


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="swarmrt train refiner",
        description=__doc__.splitlines()[0],
        epilog="Duration: about 15-30 min on the 2-core machine on the full dataset (measured 2026-12-15 under "
        "load: about 2 min on a 1,200-frame subset for 20 or 60 steps alike, nearly all of it the validation and "
        "test sampling, which grows with the number of windows). Progress bar on stderr (--quiet: none).",
    )
    ap.add_argument("--predictor", required=True, type=Path, help="trained predictor checkpoint")
    ap.add_argument("--data", required=True, type=Path, help="dataset directory")
    ap.add_argument("--out", required=True, type=Path, help="refiner checkpoint to write")
    ap.add_argument("--sampler", choices=("ddim", "ddpm"), default="ddim", help="default sampler stored")
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="RefinerConfig field")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument(
        "--no-report", action="store_true", help="skip the final val/test report of both samplers"
    )
    a = ap.parse_args(argv)
    values: dict[str, Any] = {"sampler": a.sampler}
    try:
        values.update(parse_overrides(a.set))
        if a.steps is not None:
            values["steps"] = a.steps
        cfg = RefinerConfig.from_dict(values)
    except ConfigError as e:
        print(f"swarmrt train refiner: {e}", file=sys.stderr)
        return 2
    metrics = train_refiner(a.predictor, a.data, a.out, cfg, progress=not a.quiet, report=not a.no_report)
    print(f"wrote {a.out}")
    for k, v in metrics.items():
        print(f"  {k}: {v:.4f}" if isinstance(v, float) else f"  {k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
