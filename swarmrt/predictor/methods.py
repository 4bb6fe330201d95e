"""Predictor registry for evaluation and benchmarks: classical baselines, learned checkpoints, refiners, FLOPs.

Every method exposes ``predict(past (B, A, 8, 3) [m], mask (B, A), rate_hz) -> (B, A, 12, 3) [m]`` plus
``params_m`` (million parameters, 0 for classical) and ``rate`` (training frame rate [Hz], 0/None = any).
Multimodal ones also ``predict_samples(past, mask, rate_hz, S) -> (B, A, S, 12, 3)`` and ``samples`` (S > 1).

Checkpoints (:mod:`swarmrt.checkpoint`): ``load_checkpoint_specs(["NAME=PATH", ...])`` dispatches on the
checkpoint's ``kind``: ``"refiner"`` -> ``swarmrt.predictor.refine.refiner_from_checkpoint`` (diffusion
refinement of the coarse forecast; same interface), ``"predictor"`` -> ``model.predictor_from_checkpoint``;
any other kind is refused by name. Shipped checkpoints live in ``CKPT_DIR``
(``swarmrt/predictor/checkpoints/``): ``<method>.pt`` (trained on our dataset, 10 Hz) and
``eth_ucy/<method>-<scene>.pt`` (leave-one-out ETH/UCY, 2.5 Hz); ``shipped_specs()`` lists the former.
A predictor checkpoint whose ``extra`` holds a ``gate`` (``swarmrt.predictor.gate``) loads as a
``GatedPredictor`` (the model shrunk toward constant velocity). Second-round checkpoints (trained on or gated
for real flights) live in ``REAL_DIR`` (``swarmrt/predictor/checkpoints_real/``, listed by ``real_specs()``).

This module imports torch only inside the functions that need it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

CKPT_DIR = Path(__file__).parent / "checkpoints"
REAL_DIR = Path(__file__).parent / "checkpoints_real"
# Table I order (paper names, lower case); checkpoints named otherwise are appended in name order
TABLE_ORDER = (
    "cv",
    "cp",
    "kf",
    "kf-ca",
    "ukf",
    "tcn",
    "lstm",
    "transformer",
    "cvae",
    "gan",
    "lbebm-coupled",
    "ours",
    "ours-gated",
    "ours-real",
    "ours-real-gated",
    "ours-ddpm",
    "ours-ddim",
)


def order_key(name: str) -> tuple[int, str]:
    return (TABLE_ORDER.index(name) if name in TABLE_ORDER else len(TABLE_ORDER), name)


def classical_methods() -> dict:
    from swarmrt.predictor.classical import CLASSICAL, make_classical

    return {name: make_classical(name) for name in CLASSICAL}


def reference_methods() -> dict:
    """The two references of every recordings table: constant velocity ``cv`` and constant position ``cp``."""
    from swarmrt.predictor.classical import make_classical

    return {name: make_classical(name) for name in ("cv", "cp")}


def shipped_specs(folder: Path = CKPT_DIR) -> list[str]:
    """``NAME=PATH`` for every ``folder/*.pt`` (NAME = file stem), Table I order."""
    paths = (
        sorted(Path(folder).glob("*.pt"), key=lambda p: order_key(p.stem)) if Path(folder).is_dir() else []
    )
    return [f"{p.stem}={p}" for p in paths]


def real_specs(folder: Path = REAL_DIR) -> list[str]:
    """``NAME=PATH`` for every second-round checkpoint ``folder/*.pt`` (trained or gated on real flights)."""
    return shipped_specs(folder)


def scene_specs(folder: Path, scene: str) -> list[str]:
    """``NAME=PATH`` for ``folder/<NAME>-<scene>.pt`` (per-scene ETH/UCY checkpoints)."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    suffix = f"-{scene}"
    out = [(p.stem[: -len(suffix)], p) for p in folder.glob(f"*{suffix}.pt")]
    return [f"{n}={p}" for n, p in sorted(out, key=lambda x: order_key(x[0]))]


def load_one(path) -> object:
    """One checkpoint -> predictor object with ``params_m`` and ``rate`` (dispatch on ``kind``)."""
    return _from_checkpoint(_load(path), str(path))


def _load(path) -> dict:
    from swarmrt.checkpoint import load_checkpoint

    return load_checkpoint(path, ("predictor", "refiner"))


def _from_checkpoint(ckpt: dict, where: str, sampler: str | None = None, name: str | None = None) -> object:
    if ckpt["kind"] == "refiner":
        from swarmrt.predictor.refine import refiner_from_checkpoint

        return refiner_from_checkpoint(ckpt, sampler, where)
    from swarmrt.predictor.model import predictor_from_checkpoint

    model = predictor_from_checkpoint(ckpt, where)
    model.params_m = sum(p.numel() for p in model.parameters()) / 1e6
    model.rate = float(ckpt["extra"].get("rate_hz") or 0.0)
    model.samples = model.cfg.samples if model.multimodal else 1
    if "gate" in ckpt["extra"]:
        from swarmrt.predictor.gate import GatedPredictor

        return GatedPredictor(model, ckpt["extra"]["gate"], name or Path(where).stem)
    return model


def load_checkpoint_specs(ckpts: list[str], samplers: tuple[str, ...] = ("ddim", "ddpm")) -> dict:
    """``NAME=PATH`` specs -> {NAME: predictor}, each with ``params_m`` and its training ``rate``. A refiner
    checkpoint gives one row per sampler of ``samplers``, ``ours-ddim`` and ``ours-ddpm`` (same weights)."""
    out = {}
    for spec in ckpts:
        name, sep, path = spec.partition("=")
        if not sep or not name:
            raise ValueError(f"--ckpt expects NAME=PATH, got {spec!r}")
        ckpt = _load(path)
        if ckpt["kind"] == "refiner":
            for sampler in samplers:
                r = _from_checkpoint(ckpt, path, sampler)
                out[r.name] = r
            continue
        out[name] = _from_checkpoint(ckpt, path, name=name)
    return out


def n_samples(method) -> int:
    """S > 1 for methods evaluated best-of-S (``predict_samples`` and ``samples`` > 1), else 1."""
    s = int(getattr(method, "samples", 1) or 1)
    return s if s > 1 and hasattr(method, "predict_samples") else 1


def gflops(method, agents: int = 70, rate_hz: float = 10.0, samples: int = 0) -> float | None:
    """GFLOPs of one ``predict`` (or ``predict_samples`` with ``samples``) on 1 scene x ``agents`` x 8 x 3,
    counted by ``torch.utils.flop_counter.FlopCounterMode`` (matmuls/convs/attention; elementwise ops are not
    counted). None for numpy-only methods, or a method's own ``gflops`` attribute when it has one."""
    own = getattr(method, "gflops", None)
    if own is not None and not callable(own):
        return float(own)
    if not getattr(method, "params_m", 0):
        return None
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    rng = np.random.default_rng(0)
    past = np.cumsum(rng.normal(size=(1, agents, 8, 3)) * 0.1, axis=2)
    mask = np.ones((1, agents), dtype=bool)
    rate = getattr(method, "rate", None) or rate_hz
    fast = torch.backends.mha.get_fastpath_enabled()
    torch.backends.mha.set_fastpath_enabled(False)  # the fused fast path is invisible to the counter
    try:
        with FlopCounterMode(display=False) as fc:
            if samples:
                method.predict_samples(past, mask, rate, samples)
            else:
                method.predict(past, mask, rate)
    finally:
        torch.backends.mha.set_fastpath_enabled(fast)
    return fc.get_total_flops() / 1e9
