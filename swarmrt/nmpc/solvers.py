"""Solvers for the local problem of :mod:`swarmrt.nmpc.problem`, all behind one ``solve()`` call.

* ``RtiSolver`` — Gauss-Newton real-time iteration: the problem is linearised at the (shifted) previous
  solution, the Hessian is ``J_R^T J_R`` and the structured QP is solved by HPIPM through
  ``casadi.conic``. One QP per tick, and up to ``rti_iterations`` when the step on the forces exceeds
  ``rti_tol`` (the linearisation was poor: a separation constraint becoming active). The default.
* ``NlpSolver`` — the converged reference: the same NLP solved to tolerance by ipopt (tuned, warm
  started) or fatrop (structure detection).
* ``OptiBaseline`` — the same problem written the obvious way with ``casadi.Opti`` and ipopt at its
  defaults: the benchmark's baseline.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from swarmrt.dynamics import NX
from swarmrt.nmpc.config import NmpcConfig
from swarmrt.nmpc.problem import OcpExpressions, build_expressions, variable_bounds

HPIPM_INF = 1e8


@dataclass
class SolveOutput:
    w: np.ndarray  # (nw,) primal solution
    ok: bool
    status: str
    iterations: int = 0
    lam_g: np.ndarray | None = None  # (ng,) constraint multipliers, where the solver gives them
    extra: dict = field(default_factory=dict)


class RtiSolver:
    """GN-RTI. The QP is built and solved in one fused CasADi Function (``w, P, lbw, ubw -> w+dw``) so that
    no Jacobian or Hessian crosses into Python. HPIPM's own status is not visible inside a Function, so a
    step counts as solved when ``dw`` is finite and satisfies the QP's constraints to ``FEAS_TOL``."""

    name = "rti"
    FEAS_TOL = 1e-5

    def __init__(self, cfg: NmpcConfig, ocp: OcpExpressions | None = None) -> None:
        ocp = ocp or build_expressions(cfg)
        self.ocp, self.iterations, self.tol = ocp, cfg.rti_iterations, cfg.rti_tol
        self._u_idx = ocp.layout.z_idx[:, :3].ravel()
        w, P = ocp.w, ocp.P
        jr = ca.jacobian(ocp.residual, w)
        qp_data = ca.Function(
            "qp_data",
            [w, P],
            [
                ca.mtimes(jr.T, jr),
                ca.mtimes(jr.T, ocp.residual) + ca.DM(ocp.lin_cost),
                ca.jacobian(ocp.g, w),
                ocp.g,
            ],
        )
        lay = ocp.layout
        opts = {
            "N": lay.N,
            "nx": [NX] * (lay.N + 1),
            "nu": [lay.nz] * lay.N + [0],
            "ng": ocp.ng_stage,
            "inf": HPIPM_INF,
            "error_on_fail": False,
            "hpipm": {"mode": "speed", "mu0": 1e2, "iter_max": 50, "abs_form": 1},
        }
        qp = ca.conic("rti_qp", "hpipm", {"h": qp_data.sparsity_out(0), "a": qp_data.sparsity_out(2)}, opts)
        W, Pm = ca.MX.sym("w", lay.nw), ca.MX.sym("P", lay.np_)
        lb, ub = ca.MX.sym("lbw", lay.nw), ca.MX.sym("ubw", lay.nw)
        h, grad, a, g = qp_data(W, Pm)
        lba, uba = ca.DM(ocp.lbg) - g, ca.fmin(ca.DM(np.minimum(ocp.ubg, HPIPM_INF)) - g, HPIPM_INF)
        sol = qp(h=h, g=grad, a=a, lba=lba, uba=uba, lbx=lb - W, ubx=ub - W)
        dw, adw = sol["x"], ca.mtimes(a, sol["x"])
        viol = ca.mmax(ca.vertcat(lba - adw, adw - uba, lb - W - dw, dw - (ub - W)))
        self._step = ca.Function(
            "rti_step",
            [W, Pm, lb, ub],
            [W + dw, sol["lam_a"], viol],
            ["w", "p", "lbw", "ubw"],
            ["w_next", "lam_g", "viol"],
        )
        # Zero-copy evaluation: numpy <-> DM conversion costs ~50 us per argument, the whole QP ~300 us.
        self._in = [np.zeros(lay.nw), np.zeros(lay.np_), np.zeros(lay.nw), np.zeros(lay.nw)]
        self._out = [np.zeros(lay.nw), np.zeros(ocp.g.shape[0]), np.zeros(1)]
        self._buf, self._eval = self._step.buffer()
        for i, arr in enumerate(self._in):
            self._buf.set_arg(i, memoryview(arr))
        for i, arr in enumerate(self._out):
            self._buf.set_res(i, memoryview(arr))

    def solve(
        self,
        w0: np.ndarray,
        P: np.ndarray,
        lbw: np.ndarray,
        ubw: np.ndarray,
        lam_g0: np.ndarray | None = None,
    ) -> SolveOutput:
        w_in, p_in, lb_in, ub_in = self._in
        w_next, lam, viol = self._out
        np.clip(w0, lbw, ubw, out=w_in)
        p_in[:], lb_in[:], ub_in[:] = P, lbw, ubw
        for it in range(self.iterations):
            self._eval()
            v = float(viol[0])
            if not (np.isfinite(v) and v <= self.FEAS_TOL and np.all(np.isfinite(w_next))):
                return SolveOutput(
                    w_in.copy(), False, f"hpipm: QP step infeasible or NaN (violation {v:.3g})", it + 1
                )
            step = float(np.max(np.abs(w_next[self._u_idx] - w_in[self._u_idx])))
            w_in[:] = w_next
            if step <= self.tol:  # the Gauss-Newton step on the forces is small: linearisation is good
                break
        return SolveOutput(w_in.copy(), True, "ok", it + 1, lam.copy())


class NlpSolver:
    def __init__(self, cfg: NmpcConfig, solver: str = "ipopt", ocp: OcpExpressions | None = None) -> None:
        ocp = ocp or build_expressions(cfg)
        self.ocp, self.name = ocp, solver
        nlp = {"x": ocp.w, "p": ocp.P, "f": ocp.objective, "g": ocp.g}
        if solver == "ipopt":
            opts = {
                "print_time": False,
                "error_on_fail": False,
                "ipopt": {
                    "print_level": 0,
                    "sb": "yes",
                    "tol": 1e-8,
                    "acceptable_tol": 1e-6,
                    "max_iter": 200,
                    "warm_start_init_point": "yes",
                    "mu_init": 1e-3,
                    "warm_start_bound_push": 1e-6,
                    "warm_start_mult_bound_push": 1e-6,
                    "hessian_approximation": "exact",
                    "linear_solver": "mumps",
                },
            }
        elif solver == "fatrop":
            equality = [bool(v) for v in np.isfinite(ocp.ubg) & (ocp.lbg == ocp.ubg)]
            opts = {
                "print_time": False,
                "error_on_fail": False,
                "structure_detection": "auto",
                "equality": equality,
                "fatrop": {"print_level": 0, "tol": 1e-8, "max_iter": 200},
            }
        else:
            raise ValueError(f"nmpc.solver: unknown NLP solver {solver!r}")
        self._nlp = ca.nlpsol(f"nmpc_{solver}", solver, nlp, opts)
        self._lbg, self._ubg = ocp.lbg, ocp.ubg

    def solve(self, w0, P, lbw, ubw, lam_g0=None) -> SolveOutput:
        args = dict(x0=np.clip(w0, lbw, ubw), p=P, lbx=lbw, ubx=ubw, lbg=self._lbg, ubg=self._ubg)
        if lam_g0 is not None and self.name == "ipopt":
            args["lam_g0"] = lam_g0
        sol = self._nlp(**args)
        st = self._nlp.stats()
        w = np.asarray(sol["x"]).ravel()
        ok = bool(st.get("success", False)) and bool(np.all(np.isfinite(w)))
        return SolveOutput(
            w,
            ok,
            str(st.get("return_status", "")),
            int(st.get("iter_count", 0)),
            np.asarray(sol["lam_g"]).ravel(),
        )


class OptiBaseline:
    """The same problem through ``casadi.Opti`` with ipopt at its defaults (printing off only)."""

    name = "opti"

    def __init__(self, cfg: NmpcConfig, ocp: OcpExpressions | None = None) -> None:
        ocp = ocp or build_expressions(cfg)
        self.ocp = ocp
        opti = ca.Opti()
        lay = ocp.layout
        w = opti.variable(lay.nw)
        P = opti.parameter(lay.np_)
        lbw = opti.parameter(lay.nw)
        ubw = opti.parameter(lay.nw)
        expr = ca.Function("ocp", [ocp.w, ocp.P], [ocp.objective, ocp.g])
        f, gv = expr(w, P)
        opti.minimize(f)
        eq = np.isfinite(ocp.ubg) & (ocp.lbg == ocp.ubg)
        opti.subject_to(gv[np.flatnonzero(eq).tolist()] == 0)
        if np.any(~eq):
            ineq = np.flatnonzero(~eq).tolist()
            opti.subject_to(gv[ineq] >= ca.DM(ocp.lbg[ineq]))
        # bounds as plain vector constraints, the way a user of Opti writes them (infinite ones skipped)
        lb_t, ub_t = variable_bounds(lay, np.zeros(NX), np.zeros(3), np.ones(3))
        fin_lb, fin_ub = np.isfinite(lb_t), np.isfinite(ub_t)
        opti.subject_to(w[np.flatnonzero(fin_lb).tolist()] >= lbw[np.flatnonzero(fin_lb).tolist()])
        opti.subject_to(w[np.flatnonzero(fin_ub).tolist()] <= ubw[np.flatnonzero(fin_ub).tolist()])
        opti.solver("ipopt", {"print_time": False, "error_on_fail": False}, {"print_level": 0, "sb": "yes"})
        self._opti, self._w, self._P, self._lbw, self._ubw = opti, w, P, lbw, ubw
        self._fin_lb, self._fin_ub = fin_lb, fin_ub

    def solve(self, w0, P, lbw, ubw, lam_g0=None) -> SolveOutput:
        o = self._opti
        o.set_value(self._P, P)
        o.set_value(self._lbw, np.where(self._fin_lb, lbw, 0.0))
        o.set_value(self._ubw, np.where(self._fin_ub, ubw, 0.0))
        o.set_initial(self._w, np.clip(w0, lbw, ubw))
        try:
            sol = o.solve()
            w = np.asarray(sol.value(self._w)).ravel()
            st = sol.stats()
        except RuntimeError as exc:  # error_on_fail=False still raises on some ipopt exits
            return SolveOutput(np.asarray(w0), False, f"opti: {exc}")
        return SolveOutput(
            w, bool(st.get("success", False)), str(st.get("return_status", "")), int(st.get("iter_count", 0))
        )


def make_solver(cfg: NmpcConfig, ocp: OcpExpressions | None = None):
    """Solver named by ``cfg.solver``: rti (default), ipopt, fatrop or opti."""
    if cfg.solver == "rti":
        return RtiSolver(cfg, ocp)
    if cfg.solver in ("ipopt", "fatrop"):
        return NlpSolver(cfg, cfg.solver, ocp)
    return OptiBaseline(cfg, ocp)
