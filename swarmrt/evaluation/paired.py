"""Paired statistics and the trial metrics of issue 14 item 5 for ``swarmrt eval control|formation``.

Pairing (common random numbers): every method of a cell flies the same evaluation seeds, and a trial's config
differs from the other methods' trials of that seed only in the residual model (``agent.residual``,
``agent.residual_ckpt``); :func:`pairing_key` hashes the rest, and :func:`paired_vs` refuses to pair trials whose
keys differ. For each method A and every other method B of the cell, over the seeds both flew:

* ``mean_diff``: mean over seeds of ``metric(A, s) - metric(B, s)`` (negative: A lower, i.e. better for an
  error metric);
* ``ci95``: percentile bootstrap 95 % interval of that mean (``N_BOOT`` = 10,000 resamples of the seeds,
  numpy generator seeded with ``BOOT_SEED``, so the JSON is reproducible);
* ``wins``: seeds where A's metric is strictly below B's; ``trials``: the number of paired seeds.

Separation violations (:func:`separation_violations`): on the TRUE positions, a pair (i, j) of UAVs violates at
tick k when ``||p_i - p_j|| < nmpc.d_min``; ``ticks`` counts (tick, pair) violations over the whole run (no
warm-up skipped: a violation at start-up is one), ``events`` the maximal runs of consecutive violating ticks of
a pair (one close approach = one event, however long).

Passes (:func:`pass_mask`): UAV i is *under a pass* at tick k when another UAV's reference is above its own
(``z_ref_j - z_ref_i > PASS_DZ_MIN``) and within ``PASS_RADIUS_WIDTHS`` wake widths horizontally
(``sim.disturbances.downwash.width``: 0.5 m in ``regime2``, so 0.75 m, where the static wake is
``exp(-1.5^2)`` = 11 % of its peak). Taken from the references, not the flown positions, so every method is
scored on the same ticks. In ``downwash-cross`` (3 m/s relative, a pass every 1.57 s) a pass lasts about 0.5 s;
measured: 84 of the lower UAVs' 240 scored ticks in an 8 s trial (35 %).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from typing import Any

import numpy as np

N_BOOT = 10_000
BOOT_SEED = 0
PASS_RADIUS_WIDTHS = 1.5
PASS_DZ_MIN = 0.05  # [m]


def bootstrap_ci(
    x: Sequence[float], n_boot: int = N_BOOT, seed: int = BOOT_SEED, level: float = 0.95
) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``x`` (resampling its entries with replacement)."""
    a = np.asarray(x, dtype=float)
    if a.size == 0:
        raise ValueError("bootstrap_ci of an empty sample")
    rng = np.random.default_rng(seed)
    means = a[rng.integers(0, a.size, size=(n_boot, a.size))].mean(axis=1)
    q = 100.0 * (1.0 - level) / 2.0
    lo, hi = np.percentile(means, [q, 100.0 - q])
    return float(lo), float(hi)


def paired_diff(a: Sequence[float], b: Sequence[float], n_boot: int = N_BOOT) -> dict[str, Any]:
    """``a - b`` per paired trial: mean, bootstrap 95 % CI, wins (``a < b``) and the number of trials."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    lo, hi = bootstrap_ci(d, n_boot)
    return {"mean_diff": float(d.mean()), "ci95": [lo, hi], "wins": int(np.sum(d < 0)), "trials": int(d.size)}


def pairing_key(tree: dict[str, Any]) -> str:
    """Hash of a run-config tree without its residual model: equal for trials that are paired by design."""
    t = json.loads(json.dumps(tree, sort_keys=True, default=str))
    agent = t.get("agent", {})
    for k in ("residual", "residual_ckpt"):
        agent.pop(k, None)
    return hashlib.sha256(json.dumps(t, sort_keys=True).encode()).hexdigest()[:16]


def paired_vs(
    trials: list[dict[str, Any]], cell: dict[str, Any], method: str, metric: str, n_boot: int = N_BOOT
) -> dict[str, dict[str, Any]]:
    """``method`` against every other method of ``cell`` (label values, e.g. ``{"scenario": "U"}``) on
    ``metric``, paired by seed; trials whose metric is None are left out of that pair."""
    sel = [r for r in trials if all(r.get(k) == v for k, v in cell.items())]
    by: dict[str, dict[int, dict[str, Any]]] = {}
    for r in sel:
        by.setdefault(r["method"], {})[r["seed"]] = r
    mine = by.get(method, {})
    out: dict[str, dict[str, Any]] = {}
    for other, theirs in by.items():
        if other == method:
            continue
        seeds = sorted(s for s in mine if s in theirs and mine[s].get(metric) is not None
                       and theirs[s].get(metric) is not None)  # fmt: skip
        if not seeds:
            continue
        for s in seeds:
            ka, kb = mine[s].get("pairing_key"), theirs[s].get("pairing_key")
            if ka != kb:
                raise ValueError(
                    f"{cell} seed {s}: {method} and {other} did not fly the same config ({ka} != {kb})"
                )
        out[other] = paired_diff([mine[s][metric] for s in seeds], [theirs[s][metric] for s in seeds], n_boot)
    return out


def separation_violations(pos: np.ndarray, d_min: float) -> dict[str, int]:
    """(tick, pair) violations and events of ``||p_i - p_j|| < d_min`` over positions (K, M, 3)."""
    from swarmrt.metrics import pair_distances

    v = pair_distances(pos)[0] < d_min  # (K, P)
    ticks = int(v.sum())
    events = int(v[0].sum()) + int(np.sum(v[1:] & ~v[:-1]))
    return {"ticks": ticks, "events": events}


def pass_mask(ref: np.ndarray, radius: float, dz_min: float = PASS_DZ_MIN) -> np.ndarray:
    """(K, M) bool: UAV i has another UAV's reference above it within ``radius`` horizontally."""
    dxy = np.linalg.norm(ref[:, None, :, :2] - ref[:, :, None, :2], axis=-1)  # [k, i, j]: |xy_j - xy_i|
    dz = ref[:, None, :, 2] - ref[:, :, None, 2]  # z_j - z_i
    return np.any((dxy < radius) & (dz > dz_min), axis=-1)


def horizon_force_err(forecast: np.ndarray, residual: np.ndarray, k0: int) -> float | None:
    """RMS over ticks k >= k0, UAVs and every forecast row j with k + j < K of ``||forecast[k, :, j] -
    residual[k + j]||``: the whole forecast (K, M, T, 3) the NMPC used, not only its first row."""
    K, T = forecast.shape[0], forecast.shape[2]
    sq, n = 0.0, 0
    for j in range(T):
        e = forecast[k0 : K - j, :, j] - residual[k0 + j :]
        sq += float(np.sum(e**2))
        n += e.shape[0] * e.shape[1]
    return float(np.sqrt(sq / n)) if n else None


def add_paired(rows: list[dict[str, Any]], trials: list[dict[str, Any]], cell_keys: Sequence[str],
               metrics: Sequence[str], n_boot: int = N_BOOT) -> None:  # fmt: skip
    """Set ``row["paired_vs"]`` of every row (keys ``method`` + ``cell_keys``) on ``metrics[0]`` and
    ``row["paired_vs_by_metric"]`` on each of ``metrics`` (metrics no trial of the cell has are left out)."""
    for row in rows:
        cell = {k: row[k] for k in cell_keys}
        by = {m: paired_vs(trials, cell, row["method"], m, n_boot) for m in metrics}
        row["paired_vs"] = by[metrics[0]]
        row["paired_metric"] = metrics[0]
        row["paired_vs_by_metric"] = {m: v for m, v in by.items() if v}


OBSERVERS = (
    "hold",
    "dob",
)  # the disturbance observers of the DOB sweep flown in closed loop (f_c = inf, 1 Hz)
DETERMINISTIC = ("dnmpc", "hold", "dob", "l1", "dnn", "dnn+dob", "gpt")  # no spread: no uncertainty margin
DM_METHODS = ("dm", "dm-fast", "dm+dob")


def _row(rows: list[dict], scenario: str, method: str) -> dict | None:
    return next((r for r in rows if r["scenario"] == scenario and r["method"] == method), None)


def _vs(dm: dict, other: dict, metric: str, goal: float) -> dict[str, Any]:
    """dm against other on ``metric``: the relative reduction of the mean and the paired statistics."""
    a, b = dm[metric]["mean"], other[metric]["mean"]
    p = dm["paired_vs_by_metric"][metric][other["method"]]
    cut = None if b == 0 else 1.0 - a / b
    return {"vs": other["method"], "dm": a, "other": b, "reduction": cut, "goal": goal, **p,
            "met": None if cut is None else cut >= goal}  # fmt: skip


def targets(rows: list[dict]) -> dict[str, list[dict[str, Any]]]:
    """The targets of issue 14 as measured, for each diffusion method present:

    * ``downwash-cross``: RMS z error during passes (``z_pass_err_m``) >= 25 % below the best observer of
      :data:`OBSERVERS` (lowest mean) with >= 90 % paired wins and the CI of the difference below 0
      (``met_all``), and >= 10 % below gpt;
    * ``stack-tight``: >= 50 % fewer separation violations than each deterministic method at <= 5 % worse
      tracking (``tracking_worse``: relative tracking difference, positive = dm worse).

    ``met`` is None where the goal cannot be judged (the other method has no violations: no reduction)."""
    out: dict[str, list[dict[str, Any]]] = {"downwash-cross": [], "stack-tight": []}
    for name in DM_METHODS:
        dm = _row(rows, "downwash-cross", name)
        obs = [r for r in (_row(rows, "downwash-cross", o) for o in OBSERVERS) if r and r["z_pass_err_m"]]
        if dm and dm["z_pass_err_m"] and obs:
            best = min(obs, key=lambda r: r["z_pass_err_m"]["mean"])
            v = _vs(dm, best, "z_pass_err_m", 0.25)
            v["met_all"] = v["met"] and v["wins"] >= 0.9 * v["trials"] and v["ci95"][1] < 0
            out["downwash-cross"].append({"method": name, "target": "best observer", **v})
            gpt = _row(rows, "downwash-cross", "gpt")
            if gpt and gpt["z_pass_err_m"]:
                out["downwash-cross"].append({"method": name, "target": "gpt",
                                              **_vs(dm, gpt, "z_pass_err_m", 0.10)})  # fmt: skip
        dm = _row(rows, "stack-tight", name)
        for other in (_row(rows, "stack-tight", m) for m in DETERMINISTIC):
            if dm is None or other is None:
                continue
            v = _vs(dm, other, "separation_violations", 0.5)
            worse = dm["tracking_err_m"]["mean"] / other["tracking_err_m"]["mean"] - 1.0
            v.update(tracking_worse=worse, met=None if v["met"] is None else v["met"] and worse <= 0.05)
            out["stack-tight"].append({"method": name, "target": "deterministic", **v})
    return out
