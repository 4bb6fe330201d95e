"""Folders of real pose recordings as prediction windows, with a whole-file train / val / test split.

``folder_files(paths)`` groups the given folders and files into ``{key: [file, ...]}``: a folder gives its own
recording files (extensions ``.csv``, ``.txt``, ``.ulg``, sorted), a file joins the key of its parent folder, so
``uzh_fpv_10hz/*_davis_*`` (expanded by the shell) is one key ``uzh_fpv_10hz``. Key = folder name.

Split (``file_split``): never by window. Files are grouped by *session*: the ``YYYYMMDD`` date of a stem that
starts with one (crazyflie_mocap: one group per day), otherwise the stem without a ``_davis`` / ``_snapdragon``
camera suffix (UZH-FPV: both files of a flight in one group). Sorted groups are dealt out in turn to train, val,
test (group i -> ``("train", "val", "test")[i % 3]``). A folder with fewer than 3 groups is all ``test``: too
small to hold anything out, so it is never trained or calibrated on.

``folder_windows(files, ...)`` loads every file with :func:`swarmrt.dataset.importers.load`, resamples it to
``rate_hz`` (10 Hz; linear interpolation inside each track, as ``Recording.frames`` does) and cuts windows of
``obs`` + ``pred`` frames that never cross a file; files that are not recordings (an index ``files.csv``) are
skipped and reported. ``moving(w)`` keeps the agent-windows whose last future point is more than 0.1 m from
the last observed one (the "moving" windows of ``crazyflie_mocap/README.md``: a hover-heavy set scores well for a
predictor that only learned to hover). No torch here.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from swarmrt.predictor.windows import OBS, PRED, Windows, concat_windows, windows_from_recording

EXTENSIONS = (".csv", ".txt", ".ulg")
SPLITS = ("train", "val", "test")
_DATE = re.compile(r"^(\d{8})")
_CAMERA = re.compile(r"_(davis|snapdragon)(_.*)?$")


def folder_files(paths: list[str | Path]) -> dict[str, list[Path]]:
    """Folders and files -> {folder name: sorted recording files}; FileNotFoundError for a missing path."""
    out: dict[str, list[Path]] = {}
    for p in map(Path, paths):
        if p.is_dir():
            files = [f for f in sorted(p.iterdir()) if f.is_file() and f.suffix.lower() in EXTENSIONS]
            out.setdefault(p.resolve().name, []).extend(files)
        elif p.is_file():
            out.setdefault(p.resolve().parent.name, []).append(p)
        else:
            raise FileNotFoundError(f"{p}: no such file or folder")
    return {k: sorted(set(v)) for k, v in out.items()}


def session(path: Path) -> str:
    """Session group of a recording file (module doc): its date, or its stem without a camera suffix."""
    m = _DATE.match(path.stem)
    return m.group(1) if m else _CAMERA.sub("", path.stem)


def file_split(files: list[Path]) -> dict[Path, str]:
    """{file: "train" | "val" | "test"} by session (module doc)."""
    groups = sorted({session(f) for f in files})
    if len(groups) < len(SPLITS):
        return {f: "test" for f in files}
    which = {g: SPLITS[i % len(SPLITS)] for i, g in enumerate(groups)}
    return {f: which[session(f)] for f in files}


def select(files: list[Path], split: str | None) -> list[Path]:
    """The files of one split (all files for ``split`` None or ``"all"``)."""
    if split in (None, "all"):
        return list(files)
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS} or 'all', got {split!r}")
    s = file_split(files)
    return [f for f in files if s[f] == split]


def folder_windows(
    files: list[Path], rate_hz: float = 10.0, obs: int = OBS, pred: int = PRED, stride: int = 1
) -> tuple[Windows | None, dict]:
    """-> (windows of all files at ``rate_hz``, or None if none has ``obs + pred`` frames; info) where info =
    {"files": loaded file names, "skipped": {name: reason}}. Windows' ``meta["source"]`` is the file stem."""
    from swarmrt.dataset.importers import RecordingFormatError, load

    parts, info = [], {"files": [], "skipped": {}}
    for f in files:
        try:
            rec = load(f)
        except RecordingFormatError as e:
            info["skipped"][f.name] = str(e).removeprefix(f"{f}: ")
            continue
        w = windows_from_recording(rec, obs, pred, stride, rate_hz=rate_hz)
        info["files"].append(f.name)
        if len(w):
            parts.append(w)
    return (concat_windows(parts) if parts else None), info


def recording_windows(
    paths: list[str | Path], split: str | None = None, rate_hz: float = 10.0, stride: int = 1
) -> tuple[dict[str, Windows], dict[str, dict]]:
    """{folder key: windows of its ``split`` files} and {folder key: info + "split"} (keys without windows are
    left out of the first dict but kept in the second)."""
    out, infos = {}, {}
    for key, files in folder_files(paths).items():
        w, info = folder_windows(select(files, split), rate_hz, stride=stride)
        infos[key] = {**info, "split": split or "all"}
        if w is not None:
            out[key] = w
    return out, infos


def moving(w: Windows, min_disp: float = 0.1) -> Windows:
    """The agent-windows of ``w`` that move more than ``min_disp`` [m] from the last observation to the last
    future frame (others masked out; windows left without an agent dropped)."""
    disp = np.linalg.norm(np.nan_to_num(w.future[:, :, -1] - w.past[:, :, -1]), axis=-1)  # (B, A)
    mask = w.mask & (disp > min_disp)
    keep = mask.any(axis=1)
    src = w.meta.get("source", [""] * len(w))
    meta = {**w.meta, "source": [s for s, k in zip(src, keep, strict=True) if k], "min_disp_m": min_disp}
    meta["start"] = np.asarray(w.meta.get("start", np.zeros(len(w))), int)[keep]
    return Windows(w.past[keep], w.future[keep], mask[keep], w.rate_hz, meta)
