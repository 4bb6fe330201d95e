"""Scenario statistics in the layout of the paper's Table II, and the comparison with the paper.

Inputs are one scenario's frames: ``pos``, ``vel``, ``acc`` (K, M, 3) [m, m/s, m/s^2] (ENU) at ``rate_hz``,
and the frame labels ``intention`` (K,) (codes of :class:`swarmrt.dataset.annotate.Intention`) and ``sector``
(K,) in 1..8. Definitions:

* ``inter_uav_distance_m``: ``||p_i - p_j||`` (3D) over every pair i < j and every frame;
* ``speed_mps``: ``||v_i||`` per UAV per frame;
* ``turning_intensity_inv_m``: path curvature ``kappa = ||v x a|| / ||v||^3`` per UAV per frame, frames
  with ``||v|| < min_speed_mps`` (0.5 m/s) excluded (curvature of a near-hover is noise over a tiny number);
* ``intention_counts``: frames per label (``accelerating`` / ``decelerating`` / ``steady``);
* ``sector_counts``: frames per sector ``"1"``..``"8"``.

Each ``{mean, std}`` is the population mean / std (ddof = 0). The dict is JSON-serialisable and has the same
shape as the rows of :data:`swarmrt.dataset.table2.PAPER_TABLE`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from swarmrt.dataset.annotate import N_SECTORS, Intention
from swarmrt.dataset.table2 import PAPER_TABLE
from swarmrt.metrics import pair_distances

MIN_SPEED_MPS = 0.5
MOMENTS = ("inter_uav_distance_m", "speed_mps", "turning_intensity_inv_m")
INTENTIONS = {"accelerating": Intention.ACCELERATING, "decelerating": Intention.DECELERATING,
              "steady": Intention.STEADY}  # fmt: skip
SECTORS = tuple(str(s) for s in range(1, N_SECTORS + 1))


def _moments(x: np.ndarray) -> dict[str, float]:
    x = np.asarray(x, dtype=float).reshape(-1)
    if x.size == 0:
        return {"mean": float("nan"), "std": float("nan")}
    return {"mean": float(x.mean()), "std": float(x.std())}


def turning_intensity(vel: np.ndarray, acc: np.ndarray, min_speed_mps: float = MIN_SPEED_MPS) -> np.ndarray:
    """Curvature ``||v x a|| / ||v||^3`` [1/m], same leading shape as ``vel`` (..., 3); NaN where slow."""
    vel, acc = np.asarray(vel, dtype=float), np.asarray(acc, dtype=float)
    speed = np.linalg.norm(vel, axis=-1)
    cross = np.linalg.norm(np.cross(vel, acc), axis=-1)
    fast = speed >= min_speed_mps
    return np.where(fast, cross / np.where(fast, speed, 1.0) ** 3, np.nan)


def scenario_stats(
    pos: np.ndarray,
    vel: np.ndarray,
    acc: np.ndarray,
    rate_hz: float,
    intention: np.ndarray,
    sector: np.ndarray,
    min_speed_mps: float = MIN_SPEED_MPS,
) -> dict:
    """Table II statistics of one scenario; see the module docstring for the definitions."""
    pos, vel, acc = (np.asarray(a, dtype=float) for a in (pos, vel, acc))
    if pos.ndim != 3 or pos.shape[2] != 3 or vel.shape != pos.shape or acc.shape != pos.shape:
        raise ValueError(f"pos, vel, acc must all be (K, M, 3); got {pos.shape}, {vel.shape}, {acc.shape}")
    k = pos.shape[0]
    intention, sector = np.asarray(intention).reshape(-1), np.asarray(sector).reshape(-1)
    if intention.shape != (k,) or sector.shape != (k,):
        raise ValueError(f"intention and sector must be ({k},), got {intention.shape}, {sector.shape}")
    kap = turning_intensity(vel, acc, min_speed_mps)
    return {
        "frames": int(k),
        "rate_hz": float(rate_hz),
        "inter_uav_distance_m": _moments(pair_distances(pos)[0]) if pos.shape[1] > 1 else _moments([]),
        "speed_mps": _moments(np.linalg.norm(vel, axis=-1)),
        "turning_intensity_inv_m": _moments(kap[np.isfinite(kap)]),
        "intention_counts": {name: int(np.sum(intention == code)) for name, code in INTENTIONS.items()},
        "sector_counts": {s: int(np.sum(sector == int(s))) for s in SECTORS},
    }


def _rel(ours: float, paper: float) -> float:
    return float("nan") if paper == 0 else (ours - paper) / paper


def compare_to_paper(name: str, stats: Mapping, paper: Mapping | None = None) -> list[dict]:
    """Rows ``{quantity, paper, ours, rel_diff}`` (rel_diff = (ours - paper) / paper) for scenario ``name``.

    Quantities: ``frames``, ``<moment>.mean`` / ``<moment>.std`` for the three moments, intention counts
    ``intention.<label>`` and their shares ``intention_share.<label>`` (rel_diff of the share), and
    ``sector.<1..8>``. ``paper`` defaults to ``PAPER_TABLE[name]``.
    """
    if paper is None:
        if name not in PAPER_TABLE:
            raise KeyError(f"unknown paper scenario {name!r}; known: {', '.join(PAPER_TABLE)}")
        paper = PAPER_TABLE[name]
    rows = []

    def add(q: str, p: float, o: float) -> None:
        rows.append({"quantity": q, "paper": float(p), "ours": float(o), "rel_diff": _rel(o, p)})

    add("frames", paper["frames"], stats["frames"])
    for m in MOMENTS:
        for part in ("mean", "std"):
            add(f"{m}.{part}", paper[m][part], stats[m][part])
    p_tot = sum(paper["intention_counts"].values()) or 1
    o_tot = sum(stats["intention_counts"].values()) or 1
    for lab in INTENTIONS:
        add(f"intention.{lab}", paper["intention_counts"][lab], stats["intention_counts"][lab])
    for lab in INTENTIONS:
        add(f"intention_share.{lab}", paper["intention_counts"][lab] / p_tot,
            stats["intention_counts"][lab] / o_tot)  # fmt: skip
    for s in SECTORS:
        add(f"sector.{s}", paper["sector_counts"][s], stats["sector_counts"][s])
    return rows


def _pct(x: float) -> str:
    return "  n/a" if not np.isfinite(x) else f"{100 * x:+.0f}%"


def format_table(all_stats: Mapping[str, Mapping], paper: Mapping[str, Mapping] | None = None) -> str:
    """Table II as text: one column per scenario, each cell ``ours | paper | rel. diff``.

    ``all_stats`` maps a scenario name (a key of ``PAPER_TABLE``) to :func:`scenario_stats` output; scenarios
    missing from the paper table show ``-`` for the paper values. Moments print as ``mean±std`` and their
    diff is that of the mean.
    """
    if paper is None:
        paper = PAPER_TABLE
    names = list(all_stats)
    lab_w, col_w = 26, 30

    def cell(o: str, p: str, r: str) -> str:
        return f"{o:>11} |{p:>11} |{r:>5}".ljust(col_w)

    def fmt(x: object) -> str:
        return f"{x['mean']:.2f}±{x['std']:.2f}" if isinstance(x, Mapping) else str(x)

    def num(x: object) -> float:
        return float(x["mean"]) if isinstance(x, Mapping) else float(x)

    quantities: list[tuple[str, tuple[str, ...]]] = [("Frame number", ("frames",))]
    quantities += [
        ("Inter-UAV distance (m)", ("inter_uav_distance_m",)),
        ("Speed (m/s)", ("speed_mps",)),
        ("Turning intensity (1/m)", ("turning_intensity_inv_m",)),
    ]
    arrows = {"accelerating": "up", "decelerating": "down", "steady": "->"}
    quantities += [(f"Speed intention {arrows[lab]}", ("intention_counts", lab)) for lab in INTENTIONS]
    quantities += [(f"Target sector #{s}", ("sector_counts", s)) for s in SECTORS]

    def get(tree: Mapping, path: tuple[str, ...]) -> object:
        for key in path:
            tree = tree[key]
        return tree

    lines = ["".ljust(lab_w) + "".join(n.center(col_w) for n in names)]
    lines.append("".ljust(lab_w) + "".join(cell("ours", "paper", "diff") for _ in names))
    for title, path in quantities:
        cells = []
        for n in names:
            o = get(all_stats[n], path)
            if n in paper:
                p = get(paper[n], path)
                cells.append(cell(fmt(o), fmt(p), _pct(_rel(num(o), num(p)))))
            else:
                cells.append(cell(fmt(o), "-", ""))
        lines.append(title.ljust(lab_w) + "".join(cells))
    lines.append("diff: (ours - paper) / paper of the mean (moments) or of the count")
    return "\n".join(lines)
