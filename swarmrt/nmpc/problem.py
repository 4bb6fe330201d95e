"""The local DNMPC problem of UAV i (paper eqs. 1 and 8), built once as CasADi expressions.

Decision vector (HPIPM's stage ordering)::

    w = [x_0, z_0, x_1, z_1, ..., x_{N-1}, z_{N-1}, x_N],   z_k = [u_k (3), s_k (1)]

with ``x_k = (p, v)`` (6,), the force ``u_k`` (3,) [N] and one separation slack ``s_k >= 0`` [m] per stage,
shared by all neighbour slots (it absorbs the largest violation, which keeps the stage small: HPIPM's cost
per iteration grows with the cube of the stage size). Parameters ``P`` (see :class:`OcpLayout`): reference ``x_ref`` (N+1, 6), feed-forward
``u_ff`` (N, 3), residual ``delta`` (N, 3), neighbour positions ``p_j`` (n_nb, N+1, 3) on the same absolute
time grid ``t_k = t + k dt``, ``d_ref_j``, separation distance ``d_sep_j`` and 0/1 masks for the formation
and separation terms of each slot.

Objective (least squares, so Gauss-Newton is natural)::

    sum_k  w_p|p_k - p_ref,k|^2 + w_v|v_k - v_ref,k|^2 + w_u|u_k - u_ff,k|^2
         + w_f sum_j mf_j C_ij(k)^2 + w_s2 s_k^2 + w_s1 s_k               (k = 0..N-1)
    + terminal_scale (w_p|p_N - p_ref,N|^2 + w_v|v_N - v_ref,N|^2) + w_f sum_j mf_j C_ij(N)^2

    C_ij(k) = ||p_k - p_j,k|| - d_ref_j                                    (paper eq. 1)

Constraints: exact-ZOH dynamics ``x_{k+1} = f_d(x_k, u_k, delta_k)`` (paper eq. 8), ``x_0`` fixed by bounds,
box bounds on ``u_k``, and the softened minimum separation, imposed on the *next* position so that it is a
stage-k constraint with a stage-k slack (HPIPM allows no slack at the terminal stage)::

    ms_j ||p_{k+1}(x_k, u_k) - p_j,k+1|| + s_k >= ms_j d_sep_j,   s_k >= 0,   k = 0..N-1

so positions 1..N are all covered. With ``w_s1`` above the largest multiplier the L1 penalty is exact.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from swarmrt.dynamics import NU, NX, PointMassParams, step_ca
from swarmrt.nmpc.config import NmpcConfig

EPS_DIST = 1e-3  # [m] smoothing of ||.|| so its Jacobian exists at zero distance


@dataclass(frozen=True)
class OcpLayout:
    """Index bookkeeping for ``w`` and ``P``; all arrays are float64."""

    N: int
    n_nb: int

    @property
    def nz(self) -> int:
        return NU + (1 if self.n_nb else 0)

    @property
    def ns(self) -> int:
        return self.nz - NU

    @property
    def nw(self) -> int:
        return self.N * (NX + self.nz) + NX

    @property
    def np_(self) -> int:
        return NX * (self.N + 1) + 2 * NU * self.N + self.n_nb * (3 * (self.N + 1) + 4)

    def x_index(self, k: int) -> slice:
        s = k * (NX + self.nz)
        return slice(s, s + NX)

    def z_index(self, k: int) -> slice:
        s = k * (NX + self.nz) + NX
        return slice(s, s + self.nz)

    @cached_property
    def x_idx(self) -> np.ndarray:
        """(N+1, 6) positions of the states in w."""
        return np.array([np.arange(self.x_index(k).start, self.x_index(k).stop) for k in range(self.N + 1)])

    @cached_property
    def z_idx(self) -> np.ndarray:
        """(N, nz) positions of the stage inputs [u, s] in w."""
        return np.array(
            [np.arange(self.z_index(k).start, self.z_index(k).stop) for k in range(self.N)], dtype=int
        ).reshape(self.N, self.nz)

    def split_w(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """w (nw,) -> states (N+1, 6), forces (N, 3), slacks (N, ns)."""
        zs = w[self.z_idx]
        return w[self.x_idx], zs[:, :NU], zs[:, NU:]

    def join_w(self, xs: np.ndarray, us: np.ndarray, ss: np.ndarray) -> np.ndarray:
        w = np.empty(self.nw)
        w[self.x_idx] = xs
        w[self.z_idx[:, :NU]] = us
        w[self.z_idx[:, NU:]] = ss
        return w

    def pack_p(self, x_ref, u_ff, delta, p_nb, d_ref, d_sep, m_form, m_sep) -> np.ndarray:
        """Shapes: x_ref (N+1,6), u_ff (N,3), delta (N,3), p_nb (n_nb,N+1,3), the rest (n_nb,)."""
        return np.concatenate(
            [np.ravel(x_ref), np.ravel(u_ff), np.ravel(delta), np.ravel(p_nb), d_ref, d_sep, m_form, m_sep]
        ).astype(float)

    def unpack_p(self, P):
        """Symbolic or numeric P -> the same pieces as :meth:`pack_p` (as column blocks)."""
        N, n = self.N, self.n_nb
        o = 0

        def take(m):
            nonlocal o
            out = P[o : o + m]
            o += m
            return out

        x_ref = take(NX * (N + 1))
        u_ff = take(NU * N)
        delta = take(NU * N)
        p_nb = take(3 * (N + 1) * n)
        return x_ref, u_ff, delta, p_nb, take(n), take(n), take(n), take(n)


@dataclass
class OcpExpressions:
    """Symbolic pieces shared by every solver: residual R(w,P), linear cost l'w, constraints G(w,P)."""

    layout: OcpLayout
    w: ca.SX
    P: ca.SX
    residual: ca.SX  # (nr,1)
    lin_cost: np.ndarray  # (nw,)
    g: ca.SX  # (ng,1): [gap_0, sep_0, gap_1, sep_1, ...]
    lbg: np.ndarray
    ubg: np.ndarray
    ng_stage: list[int]

    @property
    def objective(self) -> ca.SX:
        return 0.5 * ca.sumsqr(self.residual) + ca.dot(ca.DM(self.lin_cost), self.w)


def _dist(a, b):
    d = a - b
    return ca.sqrt(ca.sumsqr(d) + EPS_DIST**2)


def build_expressions(cfg: NmpcConfig) -> OcpExpressions:
    """Builds the symbolic problem for ``cfg`` (horizon, neighbour slots, weights, dynamics)."""
    lay = OcpLayout(cfg.horizon, cfg.max_neighbours)
    N, n = lay.N, lay.n_nb
    wt = cfg.weights
    params = PointMassParams(cfg.mass, cfg.g0)
    w = ca.SX.sym("w", lay.nw)
    P = ca.SX.sym("P", lay.np_)
    x_ref, u_ff, delta, p_nb, d_ref, d_sep, m_form, m_sep = lay.unpack_p(P)
    x_ref = ca.reshape(x_ref, NX, N + 1)
    u_ff = ca.reshape(u_ff, NU, N)
    delta = ca.reshape(delta, NU, N)

    # p_nb was raveled from (n, N+1, 3): element (j, k, a) at j*(N+1)*3 + k*3 + a
    def p_j(j, k):
        s = (j * (N + 1) + k) * 3
        return p_nb[s : s + 3]

    sq = np.sqrt
    res, g, lbg, ubg, ng_stage = [], [], [], [], []
    lin = np.zeros(lay.nw)
    for k in range(N + 1):
        xk = w[lay.x_index(k)]
        scale = 1.0 if k < N else wt.terminal_scale
        res.append(sq(scale * wt.pos) * (xk[0:3] - x_ref[0:3, k]))
        res.append(sq(scale * wt.vel) * (xk[3:6] - x_ref[3:6, k]))
        for j in range(n):
            res.append(sq(wt.formation) * m_form[j] * (_dist(xk[0:3], p_j(j, k)) - d_ref[j]))
        if k == N:
            break
        zk = w[lay.z_index(k)]
        uk, sk = zk[0:NU], zk[NU:]
        res.append(sq(wt.force) * (uk - u_ff[:, k]))
        if n:
            res.append(sq(wt.slack_l2) * sk)
            zs = lay.z_index(k)
            lin[zs.start + NU : zs.stop] = wt.slack_l1
        x_next = step_ca(params, xk, uk, delta[:, k], cfg.dt)
        g.append(w[lay.x_index(k + 1)] - x_next)  # gap: x_{k+1} - f_d(x_k, u_k)  (fatrop needs this sign)
        lbg += [0.0] * NX
        ubg += [0.0] * NX
        for j in range(n):
            g.append(m_sep[j] * _dist(x_next[0:3], p_j(j, k + 1)) + sk[0] - m_sep[j] * d_sep[j])
        lbg += [0.0] * n
        ubg += [np.inf] * n
        ng_stage.append(n)
    ng_stage.append(0)
    return OcpExpressions(
        lay, w, P, ca.vertcat(*res), lin, ca.vertcat(*g), np.array(lbg), np.array(ubg), ng_stage
    )


def variable_bounds(lay: OcpLayout, x0: np.ndarray, u_min, u_max) -> tuple[np.ndarray, np.ndarray]:
    """lbw, ubw (nw,): x_0 (6,) pinned to the measured state, box [u_min, u_max] (3,) on u, s >= 0."""
    lbw = np.full(lay.nw, -np.inf)
    ubw = np.full(lay.nw, np.inf)
    for k in range(lay.N):
        zs = lay.z_index(k)
        lbw[zs.start : zs.start + NU] = u_min
        ubw[zs.start : zs.start + NU] = u_max
        lbw[zs.start + NU : zs.stop] = 0.0
    lbw[lay.x_index(0)] = x0
    ubw[lay.x_index(0)] = x0
    return lbw, ubw
