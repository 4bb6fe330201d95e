"""``python -m swarmrt.bench.regime``: the magnitude of every second-round simulator effect, and what the
regime does to the one-step observer ``hold`` (docs/RESIDUAL.md, "Second-round simulator regime").

Open loop (:mod:`swarmrt.bench.regime_probes`): the wake of a pass, the actuator lag's step response, the
drags, the wind field, the sensor's residual noise.

Closed loop: each case (a Table II scenario or a new downwash scenario) flown in lockstep in-process with
``agent.residual`` = ``hold`` and = ``zero``, in today's environment ("old") and in the ``regime2`` preset
("regime2"), ``--duration`` s, seed ``--seed``; metrics after 2 s. Per run, with Delta_k the true residual of
tick k (:attr:`sim.world.World.last_residual`) and Delta-hat_k hold's forecast (row 0):

* ``hold_err_n``: RMS over ticks and UAVs of ||Delta-hat_k - Delta_k|| (the force error of Table III);
  ``hold_err_h7_n``: the same against Delta_{k+7} (the forecast's last row, held over 8 ticks);
* the white part of hold's error, exactly: the force noise differenced (its draws reproduced from the seed,
  ``-(m_bar / m_true) n_k`` in Delta_k) plus the sensor noise in the velocities hold differences
  (``-m_bar (eps_k - eps_{k-1}) / dt``); ``white_share`` = its share of the error's energy (the first round's
  "97 %"); ``rest_n``: RMS of the remainder (what a better model could predict), ``rest_share`` its share
  (the two shares need not add up to 1: the parts may correlate);
* ``d_delta_tick_n``: RMS ||Delta_k - Delta_{k-1}||; ``d_smooth_tick_n`` / ``d_smooth_8tick_n``: the same for the
  noise-free residual s_k = Delta_k + (m_bar / m_true) n_k over 1 and 8 ticks (the predictable change);
* ``hold_peak_hz``: the dominant frequency of hold's forecast (a delayed observer oscillates, see the docs);
* ``track_m`` / ``track_z_m``: RMS of the TRUE position's error to the reference (3D / z only): the published
  state minus its reproduced sensor noise, ``delay_ticks`` later.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from sim.core import Simulator
from sim.disturbances import ForceNoise
from swarmrt.bench import machine_info
from swarmrt.bench.regime_probes import drag_table, lag_step, sensor_noise, wake_pass, wind_field_table
from swarmrt.config import RunConfig
from swarmrt.config.disturbances import REGIME2, DisturbanceConfig
from swarmrt.fileio import atomic_write_text

SKIP_S = 2.0
NEW_SCENARIOS = {  # today's environment for them: the lab's (strongest static downwash)
    "downwash-cross": {"scenario": {"name": "downwash-cross"}, "nmpc": {"d_min": 0.3}},
    "stack-tight": {"scenario": {"name": "stack-tight"}},
}
PAPER = ("L1-Indoor", "U1-Dense")
ABLATIONS: dict[str, dict[str, Any]] = {  # "old+NAME": today's environment plus one regime2 effect
    "sensor-noise": {"sensor": {**REGIME2["sensor"], "delay_ticks": 0}},
    "delay": {"sensor": {**REGIME2["sensor"], "pos_std": 0.0, "vel_std": 0.0}},
    "actuator": {"actuator": REGIME2["actuator"]},
    "aero": {"aero": REGIME2["aero"]},
    "wind-field": {"wind_field": REGIME2["wind_field"]},
    "wake": {"downwash": REGIME2["downwash"]},
}


def case_config(
    case: str, regime: str, method: str, seed: int, duration: float, extra: dict[str, Any] | None = None
) -> RunConfig:
    """The RunConfig of one closed-loop run (``regime``: ``old``, ``old+ABLATION`` or a disturbance preset,
    with ``extra`` overriding parts of the preset's tree, e.g. ``{"sensor": {"delay_ticks": 0}}``)."""
    from swarmrt.dataset.paper import ENVIRONMENTS, paper_scenario_config

    if case in PAPER:
        tree = paper_scenario_config(case, seed, int(round(duration * 10))).model_dump(mode="json")
    else:
        tree = {**NEW_SCENARIOS[case], "seed": seed, "duration_s": duration,
                "sim": {"disturbances": ENVIRONMENTS["lab"]}}  # fmt: skip
        tree["scenario"] = {**tree["scenario"], "params": {"duration": duration}}
    if regime.startswith("old+"):
        dist = tree["sim"]["disturbances"]
        tree["sim"]["disturbances"] = {**dist, **ABLATIONS[regime[4:]]}
    elif regime != "old":
        tree["sim"] = {**tree.get("sim", {}), "disturbances": {"preset": regime, **(extra or {})}}
    tree["agent"] = {**tree.get("agent", {}), "residual": method}
    return RunConfig.model_validate(tree)


def _noise(cfg: RunConfig, K: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sensor noise published at ticks 0..K (K+1, M, 6), force noise of ticks 0..K-1 (K, M, 3) [N] and the true
    masses (M,): a world of the same config and seed draws the same (every effect has its own stream)."""
    sim = Simulator(cfg)
    w, M = sim.world, sim.n_uav
    fn = next((e for e in w.disturbances.effects if isinstance(e, ForceNoise)), None)
    if fn is not None and fn.substep_varying:
        raise ValueError("the white-noise split needs noise.resample = tick")
    eps, force = np.zeros((K + 1, M, 6)), np.zeros((K, M, 3))
    eps[0] = w.measurement_noise
    u = np.tile(sim.hover, (M, 1))
    for k in range(K):
        w.step(u)
        force[k] = 0.0 if fn is None else fn.value
        eps[k + 1] = w.measurement_noise
    return eps, force, w.true_mass


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(x * x, axis=-1)))) if x.size else float("nan")


def _peak_hz(x: np.ndarray, dt: float) -> float:
    """Frequency [Hz] of the largest peak of the periodogram of ``x`` (K, M, 3), summed over UAVs and axes."""
    x = x - x.mean(axis=0)
    power = np.sum(np.abs(np.fft.rfft(x, axis=0)) ** 2, axis=(1, 2))
    return float(np.fft.rfftfreq(x.shape[0], dt)[1 + int(np.argmax(power[1:]))])


def analyse(cfg: RunConfig, rec: Any) -> dict[str, float]:
    """The metrics of the module docstring for one run ``rec`` (:class:`swarmrt.run.inprocess.RunRecord`)."""
    K, dt, mb = rec.t.size, cfg.nmpc.dt, cfg.nmpc.mass
    sens = cfg.sim.disturbances.sensor
    d = sens.delay_ticks if sens.enabled else 0
    eps, force, mt = _noise(cfg, K)
    k0 = max(int(round(SKIP_S / dt)), d + 2)
    R = rec.residual
    wn = -(mb / mt)[None, :, None] * force  # white part of Delta_k (K, M, 3)
    s = R - wn
    p_true = rec.pos[d:] - eps[d:K, :, :3]  # ticks 0 .. K-1-d
    err_p = p_true[k0:] - rec.ref[k0 : K - d]
    out = {
        "d_delta_tick_n": _rms(np.diff(R[k0:], axis=0)),
        "d_smooth_tick_n": _rms(np.diff(s[k0:], axis=0)),
        "d_smooth_8tick_n": _rms(s[k0 + 8 :] - s[k0:-8]),
        "track_m": _rms(err_p),
        "track_z_m": _rms(err_p[..., 2:]),
        "min_separation_m": float(min(np.min(np.linalg.norm(p_true[:, i] - p_true[:, j], axis=-1))
                                      for i in range(R.shape[1]) for j in range(i + 1, R.shape[1]))),
    }  # fmt: skip
    if cfg.agent.residual == "hold":
        ks = np.arange(k0, K)
        e = rec.delta_hat[ks] - R[ks]
        white = -mb * (eps[ks, :, 3:] - eps[ks - 1, :, 3:]) / dt + wn[ks - 1 - d] - wn[ks]
        rest = e - white
        out.update({
            "hold_err_n": _rms(e),
            "hold_err_h7_n": _rms(rec.delta_hat[k0 : K - 7] - R[k0 + 7 :]),
            "white_n": _rms(white),
            "rest_n": _rms(rest),
            "white_share": float(np.sum(white * white) / np.sum(e * e)),
            "rest_share": float(np.sum(rest * rest) / np.sum(e * e)),
            "hold_peak_hz": _peak_hz(rec.delta_hat[ks], dt),
        })  # fmt: skip
    return out


def closed_loop(cases, regimes, seed: int, duration: float, methods=("hold", "zero"), extra=None,
                progress=print) -> list[dict[str, Any]]:  # fmt: skip
    from swarmrt.run.inprocess import run_inprocess

    rows = []
    for case in cases:
        for regime in regimes:
            for method in methods:
                cfg = case_config(case, regime, method, seed, duration, extra)
                rows.append(
                    {"case": case, "regime": regime, "method": method, **analyse(cfg, run_inprocess(cfg))}
                )
                progress(json.dumps(rows[-1]))
    return rows


def probes(cfg: DisturbanceConfig) -> dict[str, Any]:
    passes = [wake_pass(cfg, dz, v) for dz in (0.3, 0.45, 0.6) for v in (2.0, 3.0, 4.0)]
    return {"wake_pass": passes, "lag_step": lag_step(cfg), "drag": drag_table(cfg),
            "wind_field": wind_field_table(cfg), "sensor": sensor_noise(cfg)}  # fmt: skip


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The options of ``swarmrt bench regime`` (and ``python -m swarmrt.bench.regime``)."""
    ap.epilog = (
        "Duration: about 3-5 min on the 2-core machine with the defaults (6 cases x 2 regimes x 2 methods x 20 s; "
        "scaled from `--cases stack-tight --duration 5`, 10 s under load on 2026-12-21); --ablations adds "
        "about 6 min (6 effects x 6 cases x 20 s of hold). The probes alone (--no-closed-loop): about 2 s."
    )
    ap.add_argument("--preset", default="regime2", help="disturbance preset of the new regime")
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds per closed-loop run")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--cases", default=",".join([*NEW_SCENARIOS, *PAPER]))
    ap.add_argument("--no-closed-loop", action="store_true", help="open-loop probes only")
    ap.add_argument(
        "--ablations", action="store_true", help="also hold in old+EFFECT for each regime2 effect"
    )
    ap.add_argument(
        "--regime-set",
        default="{}",
        metavar="YAML",
        help="a YAML mapping overriding parts of the new regime's tree, e.g. '{sensor: {delay_ticks: 0}}'",
    )
    ap.add_argument("--json", type=Path, default=None)


def run(args: argparse.Namespace) -> int:
    extra = yaml.safe_load(args.regime_set) or {}
    if not isinstance(extra, dict):
        print("swarmrt bench regime: --regime-set: not a YAML mapping", file=sys.stderr)
        return 2
    cfg = DisturbanceConfig.model_validate({"preset": args.preset, **extra})
    out: dict[str, Any] = {
        "preset": args.preset,
        "regime_set": extra,
        "probes": probes(cfg),
        "machine": machine_info("numpy default; one process"),
    }
    print(json.dumps(out["probes"], indent=1))
    cases = [c for c in args.cases.split(",") if c]
    if not args.no_closed_loop:
        out["closed_loop"] = closed_loop(cases, ("old", args.preset), args.seed, args.duration, extra=extra)
    if args.ablations:
        regimes = [f"old+{a}" for a in ABLATIONS]
        out["ablations"] = closed_loop(cases, regimes, args.seed, args.duration, ("hold",))
    out["command"] = "swarmrt bench regime " + " ".join(
        sys.argv[3:] if sys.argv[1:3] == ["bench", "regime"] else sys.argv[1:]
    )
    if args.json is not None:
        atomic_write_text(args.json, json.dumps(out, indent=1))
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m swarmrt.bench.regime", description=__doc__.splitlines()[0])
    add_arguments(ap)
    return run(ap.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
