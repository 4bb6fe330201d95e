"""One checkpoint format for every learned model: the predictor, its refiner and the residual models.

A checkpoint is a ``torch.save`` of one plain dict::

    kind            "predictor" | "refiner" | "residual"
    format_version  FORMAT_VERSION
    model           the architecture within the kind: the predictor's net name (``nets.MODEL_NAMES``),
                    "diffusion" for the refiner, the residual registry name (gp, dnn, gpt, diffusion)
    config          the model's config as a plain dict (``ModelConfig.to_dict``)
    normalizer      plain dict of the input/output scalings (lists or tensors)
    state_dict      the weights: tensors (a residual model's ``get_state()``: tensors and numbers)
    provenance      {"git_rev": str | None, "data_hash": str | None, ...}
    metrics         numbers, strings, lists and dicts of them
    extra           kind-specific fields: {"rate_hz"} for the predictor; for the refiner also the embedded
                    predictor checkpoint ("predictor", a dict of this format) and its "predictor_path",
                    "predictor_sha256"

Every loader reads it with ``torch.load(path, map_location="cpu", weights_only=True)``. The reason: every
agent process loads a residual checkpoint, and the full unpickler would run whatever code a file names;
``weights_only`` rebuilds only tensors and plain containers. So :func:`make_checkpoint` stores nothing else:
numpy arrays become tensors (their dtype kept, so float64 values come back bit for bit), numpy scalars Python
numbers, ``Path`` strings; anything else is refused when saving, not discovered when loading.

Version 3 is the first shared one (the predictor's own format was 2, the refiner's and the residual models' 1;
the shipped checkpoints were converted once, weights unchanged). Files are written atomically
(``swarmrt.fileio``) after their bytes were read back with ``weights_only=True``. Importing this module does not
import torch (agents flying the zero model never load it); the functions that need it import it.
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

FORMAT_VERSION = 3
SUPPORTED_VERSIONS = (FORMAT_VERSION,)
KINDS = ("predictor", "refiner", "residual")
KEYS = (
    "kind",
    "format_version",
    "model",
    "config",
    "normalizer",
    "state_dict",
    "provenance",
    "metrics",
    "extra",
)


def plain(obj: Any, where: str = "checkpoint") -> Any:
    """``obj`` with only what ``weights_only`` loads: tensors (detached, on the CPU), numpy arrays as tensors,
    numpy scalars as numbers, paths as str, dicts/lists/tuples of those. TypeError naming the entry otherwise."""
    import numpy as np
    import torch

    if isinstance(obj, np.generic):  # first: np.float64 is also a float, and would pickle as numpy
        return plain(obj.item(), where)
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu()
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind not in "biuf":
            raise TypeError(f"{where}: cannot store a numpy array of dtype {obj.dtype}")
        return torch.from_numpy(np.array(obj, order="C"))
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if isinstance(obj, Mapping):
        out = {}
        for k, v in obj.items():
            if not isinstance(k, (str, int)):
                raise TypeError(f"{where}: key {k!r} is not a str or int")
            out[k] = plain(v, f"{where}.{k}")
        return out
    if isinstance(obj, (list, tuple)):
        items = [plain(v, f"{where}[{i}]") for i, v in enumerate(obj)]
        return items if isinstance(obj, list) else tuple(items)
    raise TypeError(
        f"{where}: cannot store a {type(obj).__name__} (tensors, arrays, numbers, str, containers)"
    )


def make_checkpoint(
    kind: str,
    model: str,
    config: dict[str, Any],
    normalizer: dict[str, Any],
    state_dict: dict[str, Any],
    data_hash: str | None = None,
    metrics: dict[str, Any] | None = None,
    extra: dict[str, Any] | None = None,
    provenance: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The checkpoint dict (module docstring), converted by :func:`plain`. ``provenance`` defaults to this
    source tree's git revision and ``data_hash``."""
    from swarmrt.provenance import git_revision

    _check_kind(kind)
    prov = provenance if provenance is not None else {"git_rev": git_revision(), "data_hash": data_hash}
    ckpt = {
        "kind": kind,
        "format_version": FORMAT_VERSION,
        "model": str(model),
        "config": config,
        "normalizer": normalizer,
        "state_dict": state_dict,
        "provenance": prov,
        "metrics": metrics or {},
        "extra": extra or {},
    }
    return plain(ckpt)


def save_checkpoint(path: str | os.PathLike, ckpt: dict[str, Any]) -> Path:
    """Write ``ckpt`` (checked by :func:`check_checkpoint`) to ``path`` atomically; returns the path. The bytes
    are read back with ``weights_only=True`` before they are written, so no file that a loader would refuse is
    ever written (a checkpoint is small; the extra read costs milliseconds)."""
    import torch

    from swarmrt.fileio import atomic_write_bytes

    path = Path(path)
    check_checkpoint(ckpt, ckpt.get("kind"), str(path))
    buf = io.BytesIO()
    torch.save(ckpt, buf)
    try:
        torch.load(io.BytesIO(buf.getvalue()), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - whatever the safe unpickler refuses
        raise TypeError(f"{path}: checkpoint would not load with weights_only=True ({exc})") from None
    return atomic_write_bytes(path, buf.getvalue())


def load_checkpoint(path: str | os.PathLike, kind: str | tuple[str, ...]) -> dict[str, Any]:
    """-> the checkpoint dict at ``path`` of ``kind`` (or one of several kinds). FileNotFoundError for a
    missing file; ValueError naming the path for a file that is not a checkpoint (or not loadable with
    ``weights_only=True``), another version, another kind, or missing keys."""
    import torch

    path = Path(path)
    kinds = (kind,) if isinstance(kind, str) else tuple(kind)
    for k in kinds:
        _check_kind(k)
    if not path.is_file():
        raise FileNotFoundError(f"{' or '.join(kinds)} checkpoint not found: {path}")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many types for a corrupt or pickled-code file
        raise ValueError(
            f"{path}: not a readable checkpoint (torch.load with weights_only=True: {type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else ''})"
        ) from None
    return check_checkpoint(ckpt, kinds, str(path))


def check_checkpoint(ckpt: Any, kind: str | tuple[str, ...] | None, where: str) -> dict[str, Any]:
    """``ckpt`` itself if it is a checkpoint dict of a supported version and of ``kind`` (any kind: None),
    else ValueError starting with ``where``. Also checks embedded checkpoints (a refiner's predictor)."""
    if not isinstance(ckpt, dict) or "format_version" not in ckpt:
        raise ValueError(f"{where}: not a swarmrt checkpoint (no format_version)")
    version = ckpt["format_version"]
    if version not in SUPPORTED_VERSIONS:
        raise ValueError(
            f"{where}: checkpoint format version {version!r} is not supported "
            f"(this code reads version {', '.join(map(str, SUPPORTED_VERSIONS))})"
        )
    found = ckpt.get("kind")
    kinds = None if kind is None else ((kind,) if isinstance(kind, str) else tuple(kind))
    expected = " or ".join(kinds or KINDS)
    if found not in KINDS:
        raise ValueError(f"{where}: checkpoint kind {found!r} is unknown, expected a {expected} checkpoint")
    if kinds is not None and found not in kinds:
        raise ValueError(f"{where} holds a {found} checkpoint, expected a {expected} checkpoint")
    missing = [k for k in KEYS if k not in ckpt]
    if missing:
        raise ValueError(f"{where}: {found} checkpoint lacks {', '.join(missing)}")
    if found == "refiner":
        check_checkpoint(ckpt["extra"].get("predictor"), "predictor", f"{where} (embedded predictor)")
    return ckpt


def _check_kind(kind: Any) -> None:
    if kind not in KINDS:
        raise ValueError(f"checkpoint kind must be one of {', '.join(KINDS)}, got {kind!r}")
