"""Residual-dynamics models Delta-hat for the NMPC (paper §III-B). Contract: :mod:`swarmrt.residual.base`.

``make_residual(name, ckpt, horizon)``: ``"zero"`` (the nominal DNMPC), the observer baselines ``"hold"``,
``"dob"`` (:mod:`.observer`) and ``"l1"`` (:mod:`.l1`), which need no checkpoint, or a learned model loaded
from its checkpoint: ``"gp"`` (:mod:`.gp`), ``"dnn"`` (:mod:`.dnn`), ``"gpt"`` (:mod:`.gpt`), ``"diffusion"``
(:mod:`.diffusion`). Variants: ``"<model>+dob"`` is the residual-on-observer model (its checkpoint, shipped as
``<model>+dob.pt``, was trained with ``--set observer_hz=F``); ``"diffusion-fast"`` is the shipped diffusion
checkpoint with the fast sampler ``FAST_SAMPLING`` of :mod:`.diffusion`. Importing this package does not
import torch; learned models import it when loaded.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping
from pathlib import Path

from swarmrt.residual.base import HoldLastResidual, ResidualModel, ZeroResidual

NO_CHECKPOINT = ("zero", "hold", "dob", "l1")  # models that need no checkpoint (and no torch)
CHECKPOINT_DIR = Path(__file__).parent / "checkpoints"  # the shipped ones: <model>.pt
ON_OBSERVER, FAST = "+dob", "-fast"  # name suffixes of the variants (module docstring)


def base_model(name: str) -> str:
    """The registry model behind a residual name: ``diffusion+dob`` and ``diffusion-fast`` -> ``diffusion``."""
    for suffix in (ON_OBSERVER, FAST):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return name


def checkpoint_file(name: str) -> str:
    """File name of ``name``'s checkpoint: ``<model>.pt`` (``-fast`` shares the plain model's)."""
    return f"{name[: -len(FAST)] if name.endswith(FAST) else name}.pt"


def shipped_checkpoint(name: str) -> Path:
    """The shipped checkpoint of learned model ``name`` (may not exist)."""
    return CHECKPOINT_DIR / checkpoint_file(name)


__all__ = [
    "CHECKPOINT_DIR",
    "base_model",
    "checkpoint_file",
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
    if name in ("dob", "l1"):
        from swarmrt.residual.l1 import L1Residual
        from swarmrt.residual.observer import DOBResidual

        return (DOBResidual if name == "dob" else L1Residual)(min(horizon, 8))
    model_name = base_model(name)
    if model_name not in MODELS or (name.endswith(FAST) and model_name != "diffusion"):
        known = ", ".join([*NO_CHECKPOINT, *MODELS, *(m + ON_OBSERVER for m in MODELS), "diffusion" + FAST])
        raise ValueError(f"agent.residual: unknown residual model {name!r} (available: {known})")
    if ckpt is None or str(ckpt) == "":
        raise ValueError(
            f"agent.residual is {name!r}, a learned model: set agent.residual_ckpt to its checkpoint"
        )
    from swarmrt.residual.learned import load_residual

    path = Path(ckpt)
    if not path.is_file():
        raise FileNotFoundError(f"agent.residual_ckpt: residual checkpoint {path} does not exist")
    model, raw = load_residual(path, registry)
    on_obs = raw["config"].get("observer_hz") is not None
    if raw["model"] != model_name or on_obs != name.endswith(ON_OBSERVER):
        held = raw["model"] + (ON_OBSERVER if on_obs else "")
        raise ValueError(f"agent.residual is {name!r} but agent.residual_ckpt {path} holds a {held!r} model")
    if name.endswith(FAST):
        model.set_sampling(
            **model.fast_sampling
        )  # FAST_SAMPLING of .diffusion (this package never imports it)
    return model
