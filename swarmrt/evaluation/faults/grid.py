"""The link-fault sweeps of ``swarmrt eval faults``, flown in-process (bit-equal to the processes, see
:mod:`swarmrt.run.inprocess`) so the whole grid fits in minutes on 2 cores.

Protocol. Every cell is one lockstep run of the named scenario with seed 0, every UAV->UAV plan link impaired
the same way (``links.default``): Bernoulli ``loss`` and a fixed ``delay_ms``, or Gilbert-Elliott bursts
(p_good_to_bad = p_bad_to_good = 0.02, loss 0 in the good and 1 in the bad state: 50 % mean loss in bursts of
~50 plans = 1 s). Formation RMSE over the constrained pairs after the first ``SKIP_S`` = 1 s (as in
``metrics.json``); minimum separation over every tick and pair.

* circle: ``triangle-circle`` (d_ref 1.5 m, radius 6 m, 2 m/s), 20 s (quick: 8 s), loss 0/20/50/80 % x delay
  0/100/200/500 ms. Target: RMSE <= 0.05 m where loss <= 50 % and delay <= 300 ms, <= 0.10 m at 80 % loss or
  500 ms delay; min separation >= d_min everywhere.
* swap: ``triangle-swap`` (UAVs 0 and 1 trade slots, passing each other), 10 s, loss 0/50/80/100 % with
  0 ms delay, delay 0/100/200/500 ms with 0 loss, and the bursts. Target: min separation >= d_min in every cell.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Callable

import numpy as np

from swarmrt.config import load_config
from swarmrt.evaluation.faults.rows import CIRCLE, FaultRow, redo_command
from swarmrt.metrics import formation_rmse, min_separation
from swarmrt.run.inprocess import run_inprocess

log = logging.getLogger(__name__)
SKIP_S = 1.0
LOSSES = (0.0, 0.2, 0.5, 0.8)
DELAYS_MS = (0.0, 100.0, 200.0, 500.0)
GE = {"p_good_to_bad": 0.02, "p_bad_to_good": 0.02, "loss_good": 0.0, "loss_bad": 1.0}
SWAP = ["scenario.name=triangle-swap"]


def _cell(base: list[str], duration: float, link: str) -> dict[str, float]:
    """One in-process run; ``link`` is a ``links.default`` JSON override. Returns its numbers."""
    cfg = load_config(None, [*base, f"duration_s={duration:g}", f"links.default={link}"])
    rec = run_inprocess(cfg)
    scen = cfg.build_scenario()
    skip = int(round(SKIP_S / cfg.nmpc.dt))
    return {
        "formation_rmse_m": formation_rmse(rec.pos, None, scen.reference.d_ref(), skip),
        "min_separation_m": min_separation(rec.pos),
        "d_min_m": cfg.nmpc.d_min,
        "nan_states": int((~np.isfinite(rec.pos)).any(axis=(1, 2)).sum()),
    }


def _link(loss: float, delay_ms: float) -> str:
    return f'{{"loss": {loss}, "delay_ms": {delay_ms}}}'


def circle_rows(quick: bool, progress: Callable[[str], None] = print) -> list[FaultRow]:
    """One row per (loss, delay) cell of the circle scenario (quick: 8 s runs, same cells)."""
    duration = 8.0 if quick else 20.0
    rows = []
    for loss, delay in itertools.product(LOSSES, DELAYS_MS):
        m = _cell(CIRCLE, duration, _link(loss, delay))
        bound = 0.05 if loss <= 0.5 and delay <= 300 else 0.10
        ok = m["formation_rmse_m"] <= bound and m["min_separation_m"] >= m["d_min_m"] and not m["nan_states"]
        rows.append(FaultRow(
            fault=f"circle: plan loss {loss:.0%}, delay {delay:g} ms",
            command=redo_command("circle", quick),
            criterion=f"formation RMSE <= {bound} m (after {SKIP_S:g} s) and min separation >= d_min "
                      f"({duration:g} s in-process lockstep, seed 0)",
            measured=m, passed=ok))  # fmt: skip
        progress(
            f"  {rows[-1].fault}: RMSE {m['formation_rmse_m']:.4f} m, min sep {m['min_separation_m']:.3f} m"
        )
    return rows


def swap_rows(quick: bool, progress: Callable[[str], None] = print) -> list[FaultRow]:
    """Slot-swap cells: loss up to 100 %, delay up to 500 ms, Gilbert-Elliott bursts (quick: the extremes)."""
    cells = [(f"loss {x:.0%}", _link(x, 0.0)) for x in ((0.5, 1.0) if quick else (0.0, 0.5, 0.8, 1.0))]
    cells += [(f"delay {d:g} ms", _link(0.0, d)) for d in ((500.0,) if quick else (100.0, 200.0, 500.0))]
    cells.append(("Gilbert-Elliott bursts (0.02/0.02)", f'{{"ge": {_ge_json()}}}'))
    rows = []
    for name, link in cells:
        m = _cell(SWAP, 10.0, link)
        ok = m["min_separation_m"] >= m["d_min_m"] and not m["nan_states"]
        rows.append(FaultRow(
            fault=f"slot swap: {name}", command=redo_command("swap", quick),
            criterion="min separation >= d_min (10 s in-process lockstep, seed 0)", measured=m, passed=ok))  # fmt: skip
        progress(f"  {rows[-1].fault}: min sep {m['min_separation_m']:.3f} m")
    return rows


def bursts_row(quick: bool, progress: Callable[[str], None] = print) -> list[FaultRow]:
    """The circle scenario under Gilbert-Elliott bursts."""
    m = _cell(CIRCLE, 8.0 if quick else 20.0, f'{{"ge": {_ge_json()}}}')
    ok = m["formation_rmse_m"] <= 0.10 and m["min_separation_m"] >= m["d_min_m"] and not m["nan_states"]
    progress(f"  circle, bursts: RMSE {m['formation_rmse_m']:.4f} m, min sep {m['min_separation_m']:.3f} m")
    return [FaultRow(
        fault="circle: Gilbert-Elliott bursts (p_gb = p_bg = 0.02, 50 % mean loss)",
        command=redo_command("bursts", quick),
        criterion="formation RMSE <= 0.10 m (the 80 %-loss bound) and min separation >= d_min",
        measured=m, passed=ok)]  # fmt: skip


def _ge_json() -> str:
    import json

    return json.dumps(GE)
