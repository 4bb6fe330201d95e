"""``swarmrt eval control``: force-prediction and tracking error of nominal DNMPC and GP/DNN/GPT/DM-NMPC in
the Urban, Lab, Factory and Rural scenarios (paper Table III), with the observer baselines hold, dob and l1
(and, by name, the variants dm-fast, dnn+dob, dm+dob: :data:`swarmrt.evaluation.common.METHODS`).

Protocol. Scenario U/L/F/R = our Table II scenario U1-Dense / L1-Indoor / F1-Large / R1-Open (3-UAV triangle on
its seeded ``triangle-wander`` path in that environment's disturbances, :mod:`swarmrt.dataset.paper`), flown
for ``--duration`` simulated seconds in lockstep with each method's residual model in every agent; trial s uses
seed 1000 + s (the training data used seed 0). Metrics per trial after 2 s of warm-up, see
:mod:`swarmrt.evaluation.common`; the table shows mean ± std over the trials.
"""

from __future__ import annotations

import argparse

from swarmrt.evaluation.common import (
    EVAL_SEED0,
    Case,
    add_common_arguments,
    check_methods,
    fmt,
    group,
    grouped_bars,
    method_tree,
    parse_methods,
    run_cases,
    save_outputs,
)

SCENARIOS = {"U": "U1-Dense", "L": "L1-Indoor", "F": "F1-Large", "R": "R1-Open"}
# default --methods of eval control / formation / noise: the paper's, the observer baselines; the variants
# (dm-fast, dnn+dob, dm+dob) are asked for by name
DEFAULT_METHODS = ("dnmpc", "hold", "dob", "l1", "gp", "dnn", "gpt", "dm")


def cases(methods: list[str], scenarios: list[str], seeds: int, duration: float, ckpt_dir) -> list[Case]:
    from swarmrt.dataset.paper import paper_scenario_config

    out = []
    for sc in scenarios:
        for m in methods:
            for s in range(seeds):
                cfg = paper_scenario_config(
                    SCENARIOS[sc], EVAL_SEED0 + s, int(round(duration * 10)), method_tree(m, ckpt_dir)
                )
                out.append(Case({"method": m, "scenario": sc, "seed": s}, cfg.model_dump(mode="json")))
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
    p.add_argument("--scenarios", default="U,L,F,R", help="comma list of U, L, F, R (default all)")


def run(args: argparse.Namespace) -> int:
    methods = parse_methods(args.methods)
    check_methods(methods, args.ckpt_dir)
    scen = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    bad = [s for s in scen if s not in SCENARIOS]
    if bad:
        raise SystemExit(f"--scenarios: unknown {bad} (choose from {', '.join(SCENARIOS)})")
    results = run_cases(
        cases(methods, scen, args.seeds, args.duration, args.ckpt_dir), args.jobs, "eval control"
    )
    rows = group(
        results,
        ("method", "scenario"),
        ("force_err_n", "tracking_err_m", "formation_rmse_m", "min_separation_m"),
    )
    print(f"\nTable III ({args.seeds} trials x {args.duration:g} s each; mean ± std)")
    print(f"  {'method':<8} {'scen':<5} {'force err [N]':>16} {'tracking err [m]':>18} {'min sep [m]':>12}")
    for r in rows:
        print(
            f"  {r['method']:<8} {r['scenario']:<5} {fmt(r['force_err_n']):>16} {fmt(r['tracking_err_m']):>18} "
            f"{r['min_separation_m']['mean']:>12.3f}"
        )
    save_outputs(args, "control", plot, rows, {"rows": rows, "trials": results, "protocol": __doc__.strip()})
    return 0
