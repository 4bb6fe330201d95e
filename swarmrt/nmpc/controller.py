"""``NmpcController``: one call per tick — validate, align neighbours, warm start, solve, fall back.

``step(t, x0, x_ref, neighbours, delta)`` returns an :class:`NmpcResult` with the first force ``u0`` to
apply and the full predicted plan to broadcast. It never raises on bad run-time data; instead:

* NaN/inf or wrong shape in ``x0``, ``x_ref`` or ``delta`` -> status ``bad_input``, safe fallback command;
* NaN/inf in a neighbour plan -> that plan is rejected and the neighbour handled as stale
  (:mod:`swarmrt.neighbours`), counted in ``stats.rejected_plans``;
* solver failure -> status ``fallback_shift`` (previous plan shifted by the ticks elapsed since it was
  made) or ``fallback_hover`` (no usable plan: hover force ``m g + delta_0``), counted in ``stats.failures``.

Fallback commands are clipped to the input bounds.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from swarmrt.dynamics import NU, NX, PointMassParams, lifted_zoh
from swarmrt.neighbours import AlignedNeighbour, NeighbourInput, align_neighbours, select_slots
from swarmrt.nmpc.config import NmpcConfig
from swarmrt.nmpc.margin import uncertainty_margin
from swarmrt.nmpc.problem import build_expressions, variable_bounds
from swarmrt.nmpc.solvers import make_solver


@dataclass
class NmpcResult:
    u0: np.ndarray  # (3,) force to apply now [N]
    x_plan: np.ndarray  # (N+1, 6) predicted states on t + k dt
    u_plan: np.ndarray  # (N, 3) planned forces
    t0: float  # absolute time of x_plan[0] [s]
    status: str  # ok | bad_input | fallback_shift | fallback_hover
    solve_ms: float
    iterations: int = 0
    max_slack: float = 0.0
    neighbours: list[AlignedNeighbour] = field(default_factory=list)
    detail: str = ""
    sep_extra: float = 0.0  # uncertainty margin added to every neighbour's separation [m]

    @property
    def ok(self) -> bool:
        return self.status == "ok"


@dataclass
class ControllerStats:
    ticks: int = 0
    failures: int = 0  # solver failures (fallback used)
    bad_inputs: int = 0
    rejected_plans: int = 0
    stale_neighbours: int = 0  # neighbour-ticks handled with the stale fallback
    solve_ms: list[float] = field(default_factory=list)


class NmpcController:
    """Local DNMPC of one UAV; see :mod:`swarmrt.nmpc.problem` for the problem it solves."""

    def __init__(self, cfg: NmpcConfig | None = None) -> None:
        self.cfg = cfg = cfg or NmpcConfig()
        self.params = PointMassParams(cfg.mass, cfg.g0)
        self.ocp = build_expressions(cfg)
        self.layout = self.ocp.layout
        self.solver = make_solver(cfg, self.ocp)
        self.u_min, self.u_max = np.array(cfg.u_min), np.array(cfg.u_max)
        self.stats = ControllerStats()
        self._phi, self._gamma = lifted_zoh(cfg.dt, cfg.horizon)
        self.grid = cfg.dt * np.arange(cfg.horizon + 1)  # (N+1,) [s] horizon offsets: stage k at t + grid[k]
        # the bounds are the same every tick except x_0 (pinned to the measured state): built once
        self._bounds = variable_bounds(self.layout, np.zeros(NX), self.u_min, self.u_max)
        self._x0_idx = self.layout.x_index(0)
        self._prev: NmpcResult | None = None
        self._w: np.ndarray | None = None
        self._lam: np.ndarray | None = None

    @property
    def N(self) -> int:
        return self.cfg.horizon

    def reset(self) -> None:
        self._prev, self._w, self._lam = None, None, None

    # ------------------------------------------------------------------ public
    @property
    def previous(self) -> NmpcResult | None:
        """The last successful solve (its plan warm-starts the next one), or None."""
        return self._prev

    def step(
        self,
        t: float,
        x0: np.ndarray,
        x_ref: np.ndarray,
        neighbours: Sequence[NeighbourInput] = (),
        delta: np.ndarray | None = None,
        delta_std: np.ndarray | None = None,
    ) -> NmpcResult:
        """One receding-horizon step at absolute time ``t`` [s].

        x0 (6,) measured state; x_ref (N+1, 6) reference on ``t + k dt``; delta (T, 3) residual forecast
        [N] with 1 <= T <= N (the last value is held beyond T) or None for zero; delta_std (T, 3) [N] its
        spread, which widens every neighbour's separation by :func:`swarmrt.nmpc.margin.uncertainty_margin`.
        """
        self.stats.ticks += 1
        err = self._validate(x0, x_ref, delta)
        d = self._delta_seq(delta) if err is None else None
        if err is not None:
            self.stats.bad_inputs += 1
            return self._fallback(t, np.zeros((self.N, NU)), "bad_input", err)
        x0 = np.asarray(x0, dtype=float).reshape(NX)
        x_ref = np.asarray(x_ref, dtype=float)
        aligned = self._align(t, x0, neighbours)
        c = self.cfg
        extra = uncertainty_margin(delta_std, self.N, c.dt, c.mass, c.uncertainty_kappa, c.uncertainty_cap)
        for a in aligned:
            a.d_sep += extra
        P = self._params(x_ref, d, aligned)
        lbw, ubw = self._bounds[0].copy(), self._bounds[1].copy()
        lbw[self._x0_idx] = ubw[self._x0_idx] = x0
        w0 = self._warm_start(t, x0, d)
        tic = time.perf_counter()
        try:
            out = self.solver.solve(w0, P, lbw, ubw, self._shifted_duals(t))
        except RuntimeError as exc:  # a CasADi plugin exception must not kill the agent
            out = None
            detail = f"solver exception: {exc}"
        solve_ms = 1e3 * (time.perf_counter() - tic)
        self.stats.solve_ms.append(solve_ms)
        if out is None or not out.ok:
            self.stats.failures += 1
            res = self._fallback(t, d, None, detail if out is None else out.status)
            res.solve_ms, res.neighbours, res.sep_extra = solve_ms, aligned, extra
            return res
        xs, us, ss = self.layout.split_w(out.w)
        self._w, self._lam = out.w, out.lam_g
        res = NmpcResult(
            us[0].copy(),
            xs,
            us,
            t,
            "ok",
            solve_ms,
            out.iterations,
            float(ss.max()) if ss.size else 0.0,
            aligned,
            sep_extra=extra,
        )
        self._prev = res
        return res

    # ------------------------------------------------------------------ internals
    def _validate(self, x0, x_ref, delta) -> str | None:
        x0, x_ref = np.asarray(x0), np.asarray(x_ref)
        if x0.shape != (NX,):
            return f"x0 must have shape (6,), got {x0.shape}"
        if x_ref.shape != (self.N + 1, NX):
            return f"x_ref must have shape ({self.N + 1}, 6), got {x_ref.shape}"
        if not np.all(np.isfinite(x0)):
            return "x0 contains NaN/inf"
        if not np.all(np.isfinite(x_ref)):
            return "x_ref contains NaN/inf"
        if delta is not None:
            delta = np.asarray(delta)
            if delta.ndim != 2 or delta.shape[1] != NU or not 1 <= delta.shape[0] <= self.N:
                return f"delta must have shape (T, 3) with 1 <= T <= {self.N}, got {delta.shape}"
            if not np.all(np.isfinite(delta)):
                return "delta contains NaN/inf"
        return None

    def _delta_seq(self, delta) -> np.ndarray:
        """(T,3) -> (N,3), last value held beyond T; None -> zeros."""
        if delta is None:
            return np.zeros((self.N, NU))
        delta = np.asarray(delta, dtype=float)
        out = np.empty((self.N, NU))
        out[: delta.shape[0]] = delta
        out[delta.shape[0] :] = delta[-1]
        return out

    def _align(self, t, x0, neighbours) -> list[AlignedNeighbour]:
        c = self.cfg
        aligned = align_neighbours(
            list(neighbours), t, t + self.grid, c.d_min, c.sep_margin, c.stale_after, c.stale_margin
        )
        for a in aligned:
            self.stats.rejected_plans += int(a.rejected)
            self.stats.stale_neighbours += int(a.stale)
        return select_slots(aligned, x0[:3], c.max_neighbours)

    def _params(self, x_ref, d, aligned) -> np.ndarray:
        n, N = self.layout.n_nb, self.N
        a_ref = np.diff(x_ref[:, 3:6], axis=0) / self.cfg.dt
        u_ff = self.params.mass * (a_ref - self.params.gravity) + d
        p_nb = np.zeros((n, N + 1, 3))
        d_ref, d_sep, m_f, m_s = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
        for j, a in enumerate(aligned):
            p_nb[j], d_ref[j], d_sep[j] = a.pos, a.d_ref, a.d_sep
            m_f[j], m_s[j] = float(a.formation), 1.0
        return self.layout.pack_p(x_ref, u_ff, d, p_nb, d_ref, d_sep, m_f, m_s)

    def _warm_start(self, t, x0, d) -> np.ndarray:
        """Previous primal shifted by the ticks elapsed (last stage propagated), or a hover rollout."""
        lay, N = self.layout, self.N
        prev = self._prev
        shift = 0 if prev is None else int(round((t - prev.t0) / self.cfg.dt))
        if prev is not None and 0 <= shift < N:
            us = np.vstack([prev.u_plan[shift:], np.repeat(prev.u_plan[-1:], shift, axis=0)])
            _, _, ss = lay.split_w(self._w)
            ss = np.vstack([ss[shift:], np.repeat(ss[-1:], shift, axis=0)])
        else:
            us = np.tile(self.params.hover_force(), (N, 1)) + d
            ss = np.zeros((N, lay.ns))
        return lay.join_w(self._rollout(x0, us, d), us, ss)

    def _shifted_duals(self, t: float) -> np.ndarray | None:
        """Previous constraint multipliers shifted by the ticks elapsed (stage blocks of 6 + n_nb rows,
        the last block repeated); used by solvers that take a dual warm start (ipopt)."""
        if self._lam is None or self._prev is None:
            return None
        shift = int(round((t - self._prev.t0) / self.cfg.dt))
        if not 0 <= shift < self.N:
            return None
        blocks = self._lam.reshape(self.N, -1)
        return np.vstack([blocks[shift:], np.repeat(blocks[-1:], shift, axis=0)]).ravel()

    def _rollout(self, x0: np.ndarray, us: np.ndarray, d: np.ndarray) -> np.ndarray:
        """States (N+1, 6) of the exact-ZOH model from x0 (6,) under forces us (N, 3), residual d (N, 3):
        the lifted form x = Phi x0 + Gamma a of the linear dynamics, a the (N, 3) accelerations."""
        a = (us - d) / self.params.mass + self.params.gravity
        return (self._phi @ x0 + self._gamma @ a.ravel()).reshape(self.N + 1, NX)

    def _fallback(self, t, d, status: str | None, detail: str) -> NmpcResult:
        """Shifted previous plan if one covers ``t``, else hover; forces clipped to the bounds."""
        prev = self._prev
        shift = None if prev is None else int(round((t - prev.t0) / self.cfg.dt))
        if prev is not None and 0 <= shift < self.N:
            us = np.vstack([prev.u_plan[shift:], np.repeat(prev.u_plan[-1:], shift, axis=0)])
            xs = np.vstack([prev.x_plan[shift:], np.repeat(prev.x_plan[-1:], shift, axis=0)])
            st = status or "fallback_shift"
        else:
            us = np.tile(self.params.hover_force(), (self.N, 1)) + d
            xs = np.full((self.N + 1, NX), np.nan)
            st = status or "fallback_hover"
        us = np.clip(us, self.u_min, self.u_max)
        return NmpcResult(us[0].copy(), xs, us, t, st, 0.0, detail=detail)
