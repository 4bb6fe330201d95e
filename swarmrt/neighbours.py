"""Neighbour plans for the local DNMPC: time alignment, staleness and the documented fallback.

Each neighbour j broadcasts a time-stamped plan (:class:`~swarmrt.trajectory.Trajectory4D`, sample k at
absolute time ``t0 + k dt``). UAV i samples it on its own horizon grid ``t + k dt`` (k = 0..N), so a plan that
arrives late is shifted by exactly its age; past the plan's end it is extrapolated at constant velocity.

Staleness rule (documented fallback), with the plan's age ``a = t - plan.t[0]`` and its end ``plan.t[-1]``:

1. **fresh** (``a <= stale_after``): the plan, separation ``d_min + sep_margin``, formation term on (off for a
   straggler, ``NeighbourInput.in_formation`` False).
2. **late** (``a > stale_after`` but the plan still covers the start of the horizon, ``t <= plan.t[-1]``): the
   plan for the part of the horizon it covers and constant-velocity extrapolation from its end beyond (the
   same sampling as a fresh plan), separation widened to ``d_min + sep_margin + stale_margin``, formation
   term off. Before this rule every plan older than ``stale_after`` was dropped for the forecast of its first
   samples, a cliff: formation RMSE 0.004 m at 250 ms delay, 0.25 m at 310 ms, 0.33 m at 500 ms; with it
   0.004 m at 310-400 ms and 0.008 m at 500 ms. A formation term ramped down with the part still covered did
   not do better (within 0.002 m on the circle, mixed on the swap scenarios), so it is off, as for every
   stale source (``docs/BENCHMARKS.md``, "Delay cliff").
3. Otherwise the neighbour is **stale** (silent: its newest plan ended before ``t``); in this order: the
   neighbour predictor's **forecast** (``forecast``, a trajectory from the neighbour's observed history,
   sampled on the horizon grid and held still after ``forecast_until``), else its formation **slot**
   (``slot``: the inbox gives it for a silent neighbour that was in formation, offset by its last deviation,
   for ``agents.inbox.SILENT_STOP_S``), else the neighbour's **last known
   position held constant** over the horizon (``last_pos`` if given, else the plan's first sample, where the
   neighbour was when it made it: a vehicle that stops commanding is held by its flight controller; the agent's
   inbox gives that after ``agents.inbox.SILENT_STOP_S`` of silence), else, for a neighbour never heard
   from, its **assumed** trajectory (``assumed``: the agent gives its formation slot from the scenario
   reference; assuming nothing let two UAVs pass 0.011 m apart under 100 % plan loss). All four switch the
   formation term for that neighbour off (never chase a ghost) and widen the separation distance to
   ``d_min + sep_margin + stale_margin``.

A plan with NaN/inf is rejected (handled as if absent) and counted in ``AlignedNeighbour.rejected``.
:func:`needs_forecast` says when rule 3 applies, so the caller runs the predictor only then.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmrt.trajectory import Trajectory4D


@dataclass
class NeighbourInput:
    """What UAV i knows about neighbour j at tick time t.

    ``plan``: latest received plan or None. ``last_pos`` (3,) [m] and ``last_t`` [s]: last known position
    (e.g. from a state message or the first sample of the last plan), optional. ``d_ref`` [m]: desired
    distance to j (paper's d_ref_ij), or None if j is not a formation partner (separation only).
    ``forecast``: the neighbour predictor's trajectory, given only when :func:`needs_forecast` (the only case
    it is used); ``forecast_until`` [s]: the forecast is held still after this time. ``assumed``: where j is
    assumed to be while nothing at all was heard from it (its formation slot), used only then. ``slot``: where
    a silent neighbour that was in formation is assumed to fly (its slot, offset by its last known deviation
    from it), used instead of a forecast. ``in_formation``: j's newest plan starts near its formation slot;
    False for a straggler, whose plans give no formation term (never pull the formation toward it).
    """

    uav: int
    plan: Trajectory4D | None = None
    d_ref: float | None = None
    last_pos: np.ndarray | None = None
    last_t: float | None = None
    forecast: Trajectory4D | None = None
    forecast_until: float | None = None
    assumed: Trajectory4D | None = None
    slot: Trajectory4D | None = None
    in_formation: bool = True


@dataclass
class AlignedNeighbour:
    """Neighbour j on UAV i's horizon grid: ``pos`` (N+1, 3) [m], separation ``d_sep`` [m], flags.

    ``formation``: the formation term for j is on (a fresh plan of a formation partner); ``stale``: handled
    with the wider margin (every source but a fresh plan); ``source``: ``plan`` (fresh), ``late`` (rule 2),
    ``forecast``, ``last`` or ``assumed`` (rule 3).
    """

    uav: int
    pos: np.ndarray
    d_ref: float
    d_sep: float
    formation: bool
    stale: bool
    rejected: bool = False
    source: str = "plan"


def covers(plan: Trajectory4D, t: float, stale_after: float) -> bool:
    """True when ``plan`` is fresh or late at tick time ``t`` (rules 1-2): used as a plan."""
    return t - float(plan.t[0]) <= stale_after or t <= float(plan.t[-1])


def needs_forecast(plan: Trajectory4D | None, t: float, stale_after: float) -> bool:
    """True when a neighbour with newest plan ``plan`` is handled by rule 3 (the predictor's forecast)."""
    return plan is not None and not covers(plan, t, stale_after)


def _from_plan(nb: NeighbourInput, pos: np.ndarray, t: float, d_min: float, sep_margin: float,
               stale_after: float, stale_margin: float) -> AlignedNeighbour:  # fmt: skip
    """The AlignedNeighbour of a fresh or late plan of ``nb`` sampled on the grid as ``pos`` (N+1, 3)."""
    fresh = t - float(nb.plan.t[0]) <= stale_after
    return AlignedNeighbour(
        nb.uav,
        pos,
        float(nb.d_ref) if nb.d_ref is not None else 0.0,
        d_min + sep_margin + (0.0 if fresh else stale_margin),
        fresh and nb.d_ref is not None and nb.in_formation,
        stale=not fresh,
        source="plan" if fresh else "late",
    )


def align_neighbour(
    nb: NeighbourInput,
    t: float,
    dt: float,
    horizon: int,
    d_min: float,
    sep_margin: float,
    stale_after: float,
    stale_margin: float,
    grid: np.ndarray | None = None,
) -> AlignedNeighbour | None:
    """Samples neighbour ``nb`` on ``grid`` = ``t + k dt``, k = 0..horizon (built here if not given), by the
    rule in the module docstring. None if nothing at all is known about it."""
    if grid is None:
        grid = t + dt * np.arange(horizon + 1)
    plan, rejected = nb.plan, False
    if plan is not None and not plan.is_finite():
        plan, rejected = None, True
    if plan is not None:
        if covers(plan, t, stale_after):
            return _from_plan(nb, plan.sample(grid), t, d_min, sep_margin, stale_after, stale_margin)
    d_ref = float(nb.d_ref) if nb.d_ref is not None else 0.0
    d_stale = d_min + sep_margin + stale_margin
    if nb.forecast is not None and nb.forecast.is_finite():
        pos = nb.forecast.sample(grid, nb.forecast_until)
        return AlignedNeighbour(nb.uav, pos, d_ref, d_stale, False, True, rejected, "forecast")
    if nb.slot is not None and nb.slot.is_finite():
        return AlignedNeighbour(nb.uav, nb.slot.sample(grid), d_ref, d_stale, False, True, rejected, "slot")
    last = None
    if nb.last_pos is not None and np.all(np.isfinite(nb.last_pos)):
        last = np.asarray(nb.last_pos, dtype=float).reshape(3)
    elif plan is not None:
        last = plan.pos[0]
    if last is not None:
        pos = np.tile(last, (grid.size, 1))
        return AlignedNeighbour(nb.uav, pos, d_ref, d_stale, False, True, rejected, "last")
    if nb.assumed is not None and nb.assumed.is_finite():
        pos = nb.assumed.sample(grid)
        return AlignedNeighbour(nb.uav, pos, d_ref, d_stale, False, True, rejected, "assumed")
    return None


def select_slots(aligned: list[AlignedNeighbour], p_i: np.ndarray, slots: int) -> list[AlignedNeighbour]:
    """The ``slots`` neighbours closest to own position ``p_i`` (3,) at k=0; formation partners first on ties."""
    if len(aligned) <= 1:
        return aligned[:slots]
    dist = np.linalg.norm(np.array([a.pos[0] for a in aligned]) - p_i, axis=1)
    order = sorted(range(len(aligned)), key=lambda n: (float(dist[n]), not aligned[n].formation))
    return [aligned[n] for n in order[:slots]]


def align_neighbours(
    nbs: list[NeighbourInput],
    t: float,
    grid: np.ndarray,
    d_min: float,
    sep_margin: float,
    stale_after: float,
    stale_margin: float,
) -> list[AlignedNeighbour]:
    """:func:`align_neighbour` for every input (those with nothing known left out), ``grid`` (N+1,) = t + k dt.

    Fresh and late plans (rules 1-2) on a uniform grid (every plan off the bus, :meth:`Trajectory4D.uniform`)
    of one length and spacing are sampled together in one vectorised pass, the same arithmetic as
    :meth:`Trajectory4D.sample`, and given the same flags as :func:`align_neighbour`: per neighbour, the generic
    path cost ~30 us of numpy call overhead, ~0.2 ms of a 6-neighbour tick. The rest (stale, forecast, generic
    or mixed plans) goes one by one.
    """
    out: list[AlignedNeighbour | None] = [None] * len(nbs)
    batch: list[int] = []
    shape = None
    for n, nb in enumerate(nbs):
        p = nb.plan
        if p is not None and p.dt is not None and covers(p, t, stale_after):
            key = (p.pos.shape[0], p.dt, p.vel is not None)
            if shape is None or key == shape:
                shape = key
                batch.append(n)
                continue
        out[n] = align_neighbour(
            nb, t, 0.0, grid.size - 1, d_min, sep_margin, stale_after, stale_margin, grid
        )
    if batch:
        plans = [nbs[n].plan for n in batch]
        pos = np.stack([p.pos for p in plans])  # (B, T, 3)
        if np.all(np.isfinite(pos)):
            t0 = np.array([float(p.t[0]) for p in plans])
            samples = _sample_batch(pos, plans, t0, grid)
            for b, n in enumerate(batch):
                out[n] = _from_plan(nbs[n], samples[b], t, d_min, sep_margin, stale_after, stale_margin)
        else:  # a bad plan among them: the one-by-one path rejects it and counts it
            for n in batch:
                out[n] = align_neighbour(
                    nbs[n], t, 0.0, grid.size - 1, d_min, sep_margin, stale_after, stale_margin, grid
                )
    return [a for a in out if a is not None]


def _sample_batch(pos: np.ndarray, plans: list[Trajectory4D], t0: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Positions (B, K, 3) of B uniform plans pos (B, T, 3) starting at t0 (B,) on times grid (K,)."""
    B, T, _ = pos.shape
    dt = plans[0].dt
    if T == 1:
        out = np.repeat(pos, grid.size, axis=1)
    else:
        s = np.clip((grid[None, :] - t0[:, None]) / dt, 0.0, T - 1.0)  # (B, K)
        i = np.minimum(s.astype(np.intp), T - 2)
        w = (s - i)[..., None]
        rows = np.arange(B)[:, None]
        out = pos[rows, i] * (1.0 - w) + pos[rows, i + 1] * w
    past = grid[None, :] - np.array([float(p.t[-1]) for p in plans])[:, None]  # (B, K) time past the end
    beyond = past > 0.0
    if beyond.any():  # constant velocity past the end (every tick: a plan is a tick old when used)
        v_end = np.stack([p.end_velocity() for p in plans])  # (B, 3)
        ext = pos[:, -1:, :] + past[..., None] * v_end[:, None, :]
        out = np.where(beyond[..., None], ext, out)
    return out
