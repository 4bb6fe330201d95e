"""Residual-dynamics models Delta-hat for the NMPC (paper §III-B). Contract: :mod:`swarmrt.residual.base`.

``make_residual(name, ckpt, horizon)``: ``"zero"`` (the nominal DNMPC) or a learned model loaded from its
checkpoint: ``"gp"`` (:mod:`.gp`), ``"dnn"`` (:mod:`.dnn`), ``"gpt"`` (:mod:`.gpt`), ``"diffusion"``
(:mod:`.diffusion`). Importing this package does not import torch; learned models import it when loaded.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping
from pathlib import Path

from swarmrt.residual.base import HoldLastResidual, ResidualModel, ZeroResidual

NO_CHECKPOINT = ("zero", "hold")  # models that need no checkpoint (and no torch)
CHECKPOINT_DIR = Path(__file__).parent / "checkpoints"  # the shipped ones: <model>.pt


def shipped_checkpoint(name: str) -> Path:
    """The shipped checkpoint of learned model ``name`` (may not exist)."""
    return CHECKPOINT_DIR / f"{name}.pt"


__all__ = [
    "CHECKPOINT_DIR",
    "NO_CHECKPOINT",
    "MODELS",
    "ResidualModel",
    "ZeroResidual",
    "make_residual",
    "residual_class",
    "registry",
    "shipped_checkpoint",
]

# registry name -> (module, class); imported only when asked for
MODELS: dict[str, tuple[str, str]] = {
    "gp": ("swarmrt.residual.gp", "GPResidual"),
    "dnn": ("swarmrt.residual.dnn", "DNNResidual"),
    "gpt": ("swarmrt.residual.gpt", "GPTResidual"),
    "diffusion": ("swarmrt.residual.diffusion", "DiffusionResidual"),
}


def residual_class(name: str) -> type:
    """The LearnedResidual subclass registered as ``name`` (imports its module)."""
    if name not in MODELS:
        raise ValueError(f"unknown learned residual model {name!r} (available: {', '.join(MODELS)})")
    module, cls = MODELS[name]
    return getattr(importlib.import_module(module), cls)


class _LazyRegistry(Mapping):
    """name -> class, importing a model's module only when its class is looked up (for ``load_residual``)."""

    def __getitem__(self, name: str) -> type:
        if name not in MODELS:
            raise KeyError(name)
        return residual_class(name)

    def __iter__(self) -> Iterator[str]:
        return iter(MODELS)

    def __len__(self) -> int:
        return len(MODELS)


registry: Mapping[str, type] = _LazyRegistry()


def make_residual(name: str, ckpt: str | Path | None = None, horizon: int = 1):
    """A residual model for the agent's config: ``name`` is ``agent.residual``, ``ckpt`` ``agent.residual_ckpt``.

    ``horizon`` is the zero model's T; learned models take history H and horizon T from their checkpoint (the
    caller checks T <= N). Raises ValueError (naming the config keys) for an unknown name, a learned model
    without a checkpoint, or a checkpoint that holds another model; FileNotFoundError for a missing file.
    """
    if name == "zero":
        return ZeroResidual(horizon)
    if name == "hold":
        return HoldLastResidual(min(horizon, 8))
    if name not in MODELS:
        raise ValueError(
            f"agent.residual: unknown residual model {name!r} (available: zero, {', '.join(MODELS)})"
        )
    if ckpt is None or str(ckpt) == "":
        raise ValueError(
            f"agent.residual is {name!r}, a learned model: set agent.residual_ckpt to its checkpoint"
        )
    from swarmrt.residual.learned import load_residual

    path = Path(ckpt)
    if not path.is_file():
        raise FileNotFoundError(f"agent.residual_ckpt: residual checkpoint {path} does not exist")
    model, raw = load_residual(path, registry)
    if raw["model"] != name:
        raise ValueError(
            f"agent.residual is {name!r} but agent.residual_ckpt {path} holds a {raw['model']!r} model"
        )
    return model
