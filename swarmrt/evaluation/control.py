"""``swarmrt eval control``: force-prediction and tracking error of nominal DNMPC and GP/DNN/GPT/DM-NMPC in
the Urban, Lab, Factory and Rural scenarios (paper Table III), with the observer baselines hold, dob and l1
(and, by name, the variants dm-fast, dnn+dob, dm+dob: :data:`swarmrt.evaluation.common.METHODS`).

Protocol. Scenario U/L/F/R = our Table II scenario U1-Dense / L1-Indoor / F1-Large / R1-Open (3-UAV triangle on
its seeded ``triangle-wander`` path in that environment's disturbances, :mod:`swarmrt.dataset.paper`), flown
for ``--duration`` simulated seconds in lockstep with each method's residual model in every agent; trial s uses
seed 1000 + s (the training data used seed 0). Metrics per trial after 2 s of warm-up, see
:mod:`swarmrt.evaluation.common`; the table shows mean ± std over the trials.

Second round (issue 14): ``--scenarios`` also takes ``downwash-cross`` and ``stack-tight``
(:mod:`swarmrt.scenarios.layers`, flown as ``deploy/configs/residual-regime2.yaml`` /
``residual-stack-tight.yaml`` fly them: nmpc horizon 16, d_min 0.3 / 0.5 m), and ``--regime`` picks the
disturbances: ``old`` (default: each Table II scenario its own environment, the new ones the lab's, as
``python -m swarmrt.bench.regime`` does; the negative control) or a preset of ``sim.disturbances`` (``regime2``),
which replaces the environment's tree. Each row has ``paired_vs`` on ``tracking_err_m`` and
``paired_vs_by_metric`` on ``z_pass_err_m`` (RMS z error during passes, the downwash target), separation
violations and the force errors (:mod:`swarmrt.evaluation.paired`), and ``training_seed``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from swarmrt.evaluation.common import (
    EVAL_SEED0,
    Case,
    add_common_arguments,
    add_row_fields,
    case_tree,
    check_methods,
    fmt,
    group,
    grouped_bars,
    parse_methods,
    run_cases,
    save_outputs,
)

SCENARIOS = {"U": "U1-Dense", "L": "L1-Indoor", "F": "F1-Large", "R": "R1-Open"}
LAYERS = {  # the second round's scenarios, as their deploy/configs fly them
    "downwash-cross": {"nmpc": {"horizon": 16, "d_min": 0.3}},
    "stack-tight": {"nmpc": {"horizon": 16, "d_min": 0.5}},
}
PAIRED_METRICS = ("tracking_err_m", "z_pass_err_m", "z_tracking_err_m", "separation_violations",
                  "force_err_n", "force_err_horizon_n")  # fmt: skip
# default --methods of eval control / formation / noise: the paper's, the observer baselines; the variants
# (dm-fast, dnn+dob, dm+dob) are asked for by name
DEFAULT_METHODS = ("dnmpc", "hold", "dob", "l1", "gp", "dnn", "gpt", "dm")


def scenario_tree(sc: str, seed: int, duration: float, regime: str = "old") -> dict:
    """The RunConfig tree of scenario ``sc`` (U/L/F/R or a :data:`LAYERS` name) in ``regime``."""
    from swarmrt.dataset.paper import ENVIRONMENTS, paper_scenario_config

    if sc in SCENARIOS:
        tree = paper_scenario_config(SCENARIOS[sc], seed, int(round(duration * 10))).model_dump(mode="json")
    else:
        tree = {"swarm": sc, "clock": "lockstep", "duration_s": duration, "seed": seed,
                "scenario": {"name": sc, "params": {"duration": duration}}, **LAYERS[sc],
                "sim": {"disturbances": ENVIRONMENTS["lab"]}}  # fmt: skip
    if regime != "old":
        tree["sim"] = {**tree.get("sim", {}), "disturbances": {"preset": regime}}
    return tree


def cases(methods: list[str], scenarios: list[str], seeds: int, duration: float, ckpt_dir,
          regime: str = "old") -> list[Case]:  # fmt: skip
    out = []
    for sc in scenarios:  # seed-major: a run cut short (``--partial``) has every method of its first seeds
        for s in range(seeds):
            for m in methods:
                tree = case_tree(scenario_tree(sc, EVAL_SEED0 + s, duration, regime), m, ckpt_dir)
                out.append(Case({"method": m, "scenario": sc, "regime": regime, "seed": s}, tree))
    return out


def plot(rows: list[dict], path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from swarmrt.plots import save_figure

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, key, label in zip(
        axes,
        ("force_err_n", "tracking_err_m"),
        ("force prediction error [N]", "tracking error [m]"),
        strict=True,
    ):
        grouped_bars(ax, rows, lambda r: r["scenario"], key)
        ax.set_ylabel(label)
    axes[1].legend(fontsize=8)
    fig.suptitle("swarmrt eval control (Table III): mean ± std over trials")
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = (
        "Duration: about 1 h on the 2-core machine with the defaults (4 scenarios x 6 methods x 10 seeds x 30"
        " s, --jobs 2; extrapolated from one 3 s trial per method with this module's own cases, measured "
        "2026-12-15 on the 2-core machine under load, so rather an upper bound). Progress bar with ETA on "
        "stderr when it is a terminal."
    )
    add_common_arguments(p, duration=30.0, methods=DEFAULT_METHODS)
    p.add_argument(
        "--scenarios",
        default="U,L,F,R",
        help=f"comma list of U, L, F, R, {', '.join(LAYERS)} (default U,L,F,R)",
    )
    p.add_argument(
        "--regime",
        default="old",
        help="disturbances: old (each scenario's own environment; default) or a sim.disturbances preset "
        "(regime2) replacing it",
    )
    p.add_argument(
        "--partial",
        type=Path,
        default=None,
        metavar="F",
        help="append each trial to this JSON-lines file as it completes (python -m swarmrt.evaluation.paired_merge "
        "builds the rows of the seeds every method finished)",
    )


def table_rows(results: list[dict], ckpt_dir=None) -> list[dict]:
    """The rows (mean ± std per method and scenario, ``paired_vs``, ``training_seed``) of trial results."""
    rows = group(results, ("method", "scenario", "regime"),
                 ("force_err_n", "force_err_horizon_n", "tracking_err_m", "z_tracking_err_m", "z_pass_err_m",
                  "formation_rmse_m", "min_separation_m", "separation_violations",
                  "separation_violation_events"))  # fmt: skip
    add_row_fields(rows, results, ("scenario", "regime"), PAIRED_METRICS, ckpt_dir)
    return rows


def run(args: argparse.Namespace) -> int:
    from swarmrt.config.disturbances import DisturbanceConfig

    methods = parse_methods(args.methods)
    check_methods(methods, args.ckpt_dir)
    scen = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    bad = [s for s in scen if s not in SCENARIOS and s not in LAYERS]
    if bad:
        raise SystemExit(f"--scenarios: unknown {bad} (choose from {', '.join([*SCENARIOS, *LAYERS])})")
    if args.regime != "old":
        try:
            DisturbanceConfig.model_validate({"preset": args.regime})
        except ValueError as e:
            raise SystemExit(f"--regime {args.regime!r}: {e}") from None
    todo = cases(methods, scen, args.seeds, args.duration, args.ckpt_dir, args.regime)
    results = run_cases(todo, args.jobs, "eval control", args.partial)
    rows = table_rows(results, args.ckpt_dir)
    print(f"\nTable III ({args.seeds} trials x {args.duration:g} s each, regime {args.regime}; mean ± std)")
    print(f"  {'method':<8} {'scen':<15} {'force err [N]':>16} {'horizon [N]':>14} {'tracking err [m]':>18} "
          f"{'z passes [m]':>18} {'sep viol':>9}")  # fmt: skip
    for r in rows:
        zp = fmt(r["z_pass_err_m"], 4) if r["z_pass_err_m"] else "-"
        print(f"  {r['method']:<8} {r['scenario']:<15} {fmt(r['force_err_n']):>16} "
              f"{r['force_err_horizon_n']['mean']:>14.3f} {fmt(r['tracking_err_m'], 4):>18} {zp:>18} "
              f"{r['separation_violations']['mean']:>9.1f}")  # fmt: skip
    save_outputs(args, "control", plot, rows, {"rows": rows, "trials": results, "protocol": __doc__.strip()})
    return 0
