"""Tune the observer baselines by a stated protocol: ``python -m swarmrt.residual.sweep --data DIR``.

Protocol. Windows of the dataset's **val** split (held-out flights of the training seed; the evaluations fly
other seeds) with H = ``--history`` (default 100, enough for the lowest cutoff, :func:`dob_history`) and T = 8,
stride ``--stride``; every configuration sees the same windows. Score = force RMSE [N] (vector RMSE,
:func:`swarmrt.residual.data.rmse`) of the whole T-tick forecast (``horizon``) and of its first row
(``one_step``). The pick is the configuration with the lowest val ``horizon`` RMSE; the test split is
scored for every configuration too, and the whole sweep is reported (``--json``).

* ``dob``: cutoff f_c in ``--cutoffs`` (Hz; ``inf`` is the ``hold`` reference);
* ``l1``: C(s) cutoff in ``--cutoffs`` x adaptation bandwidth in ``--adapt`` (Hz); a bandwidth whose
  discrete adaptation loop is unstable at dt is listed with its error, not scored.

``--compare NAME=CKPT ...`` also scores residual models (e.g. ``dnn+dob=swarmrt/residual/checkpoints/dnn+dob.pt``)
beside hold and the picked dob and l1 on every 4th test window, each fed its own last rows of the same windows.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from swarmrt.residual.data import forecast_windows, rmse, windows_from_dataset
from swarmrt.residual.l1 import L1Residual
from swarmrt.residual.observer import DOBResidual


def _score(model, w) -> dict:
    """{"horizon", "one_step"} force RMSE [N] of ``model`` (fed the last model.history rows) on windows ``w``."""
    sub = type(w)(w.hist[:, w.hist.shape[1] - model.history :], w.plan, w.target, w.source)
    mean = forecast_windows(model, sub)[0]
    return {"horizon": rmse(mean, w.target)["rmse"], "one_step": rmse(mean[:, :1], w.target[:, :1])["rmse"]}


def _hz(f: float) -> float | str:
    return f if math.isfinite(f) else "inf"  # JSON has no infinity


def sweep(splits: dict, cutoffs: list[float], adapt: list[float], horizon: int = 8) -> dict:
    """``splits`` {"val": ResidualWindows, "test": ...} (hist (B, H, 15) with H >= every model's history) ->
    {"rows": [{"method", "cutoff_hz", "adapt_hz", "val": {...}, "test": {...}}], "best": {"dob": row, "l1": row}}."""
    rows = []
    for fc in cutoffs:
        m = DOBResidual(horizon, fc)
        rows.append({"method": "dob", "cutoff_hz": _hz(fc), "history": m.history})
        rows[-1].update({s: _score(m, w) for s, w in splits.items()})
    for fc in cutoffs:
        for fa in adapt:
            try:
                m = L1Residual(horizon, cutoff_hz=fc, adapt_hz=fa)
            except ValueError as exc:  # a discretely unstable adaptation loop: reported, not scored
                rows.append({"method": "l1", "cutoff_hz": _hz(fc), "adapt_hz": fa, "error": str(exc)})
                continue
            rows.append({"method": "l1", "cutoff_hz": _hz(fc), "adapt_hz": fa, "history": m.history})
            rows[-1].update({s: _score(m, w) for s, w in splits.items()})
    best = {
        name: min((r for r in rows if r["method"] == name and "val" in r), key=lambda r: r["val"]["horizon"])
        for name in ("dob", "l1")
    }
    return {"rows": rows, "best": best}


def compare(data: Path, history: int, specs: list[str]) -> dict:
    """{"windows": n, label: {"horizon", "one_step"}} for hold, the default dob and l1, and each ``NAME=CKPT``
    (``make_residual(NAME, CKPT)``, sampling models reseeded to 0) on every 4th test window."""
    from swarmrt.residual import make_residual

    w = windows_from_dataset(data, history, 8, "test", stride=4)
    out: dict = {"windows": len(w)}
    models = {n: make_residual(n, horizon=8) for n in ("hold", "dob", "l1")}
    for spec in specs:
        name, _, ckpt = spec.partition("=")
        models[spec] = make_residual(name, ckpt)
    for label, m in models.items():
        if hasattr(m, "generator"):
            m.generator.manual_seed(0)
        out[label] = _score(m, w)
        print(f"  {label:<48} horizon {out[label]['horizon']:.4f}  one-step {out[label]['one_step']:.4f}")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m swarmrt.residual.sweep", description=__doc__.split("\n\n")[0])
    p.add_argument("--data", required=True, type=Path, help="dataset folder (swarmrt dataset generate)")
    p.add_argument("--cutoffs", default="0.25,0.5,1,2,3,5,8,inf", help="comma list of cutoffs [Hz]")
    p.add_argument("--adapt", default="0.5,1,2,3,4", help="comma list of L1 adaptation bandwidths [Hz]")
    p.add_argument("--history", type=int, default=100, help="rows per window (>= every model's history)")
    p.add_argument("--stride", type=int, default=2, help="window stride [ticks]")
    p.add_argument(
        "--compare",
        nargs="*",
        default=[],
        metavar="NAME=CKPT",
        help="also score these residual models (agent.residual name = checkpoint) and the picked dob, l1 and "
        "hold on the same test windows (every 4th, --history rows loaded)",
    )
    p.add_argument("--json", type=Path, help="write the sweep here")
    a = p.parse_args(argv)
    cutoffs = [float(c) for c in a.cutoffs.split(",")]
    adapt = [float(c) for c in a.adapt.split(",")]
    splits = {s: windows_from_dataset(a.data, a.history, 8, s, stride=a.stride) for s in ("val", "test")}
    out = sweep(splits, cutoffs, adapt)
    out.update({"protocol": __doc__.strip(), "windows": {s: len(w) for s, w in splits.items()}})
    print(f"windows: {out['windows']}; force RMSE [N] (val horizon / one-step | test horizon / one-step)")
    for r in out["rows"]:
        if "error" in r:
            print(f"  {r['method']} fc={r['cutoff_hz']} fa={r['adapt_hz']}: {r['error']}")
            continue
        label = f"{r['method']} fc={r['cutoff_hz']}" + (f" fa={r['adapt_hz']:g}" if "adapt_hz" in r else "")
        v, t = r["val"], r["test"]
        print(
            f"  {label:<22} {v['horizon']:.4f} / {v['one_step']:.4f} | {t['horizon']:.4f} / {t['one_step']:.4f}"
        )
    for name, r in out["best"].items():
        print(
            f"best {name}: cutoff {r['cutoff_hz']} Hz"
            + (f", adapt {r['adapt_hz']:g} Hz" if name == "l1" else "")
        )
    if a.compare:
        out["compare"] = compare(a.data, a.history, a.compare)
    if a.json:
        a.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
