"""Neighbour plans for the local DNMPC: time alignment, staleness and the documented fallback.

Each neighbour j broadcasts a time-stamped plan (:class:`~swarmrt.trajectory.Trajectory4D`, sample k at
absolute time ``t0 + k dt``). UAV i samples it on its own horizon grid ``t + k dt`` (k = 0..N), so a plan that
arrives late is shifted by exactly its age; past the plan's end it is extrapolated at constant velocity.

Staleness rule (documented fallback): a plan is *fresh* while ``t - plan.t[0] <= stale_after``. Without a
fresh plan the controller uses the neighbour's **last known position held constant** over the horizon
(from ``last_pos`` if given, else the plan's position at ``t``), switches the formation term for that
neighbour off (never chase a ghost) and widens the separation distance to ``d_min + sep_margin +
stale_margin``. A plan with NaN/inf is rejected the same way and counted in ``NeighbourInput.rejected``.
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
    """

    uav: int
    plan: Trajectory4D | None = None
    d_ref: float | None = None
    last_pos: np.ndarray | None = None
    last_t: float | None = None


@dataclass
class AlignedNeighbour:
    """Neighbour j on UAV i's horizon grid: ``pos`` (N+1, 3) [m], separation ``d_sep`` [m], flags."""

    uav: int
    pos: np.ndarray
    d_ref: float
    d_sep: float
    formation: bool
    stale: bool
    rejected: bool = False


def align_neighbour(
    nb: NeighbourInput,
    t: float,
    dt: float,
    horizon: int,
    d_min: float,
    sep_margin: float,
    stale_after: float,
    stale_margin: float,
) -> AlignedNeighbour | None:
    """Samples neighbour ``nb`` on ``t + k dt``, k = 0..horizon. None if nothing at all is known about it."""
    grid = t + dt * np.arange(horizon + 1)
    plan, rejected = nb.plan, False
    if plan is not None and not plan.is_finite():
        plan, rejected = None, True
    d_ref = float(nb.d_ref) if nb.d_ref is not None else 0.0
    if plan is not None and t - float(plan.t[0]) <= stale_after:
        return AlignedNeighbour(
            nb.uav,
            plan.sample(grid),
            d_ref,
            d_min + sep_margin,
            nb.d_ref is not None,
            stale=False,
            rejected=rejected,
        )
    last = None
    if nb.last_pos is not None and np.all(np.isfinite(nb.last_pos)):
        last = np.asarray(nb.last_pos, dtype=float).reshape(3)
    elif plan is not None:
        last = plan.sample(np.array([t]))[0]
    if last is None:
        return None
    return AlignedNeighbour(
        nb.uav,
        np.tile(last, (horizon + 1, 1)),
        d_ref,
        d_min + sep_margin + stale_margin,
        formation=False,
        stale=True,
        rejected=rejected,
    )


def select_slots(aligned: list[AlignedNeighbour], p_i: np.ndarray, slots: int) -> list[AlignedNeighbour]:
    """The ``slots`` neighbours closest to own position ``p_i`` (3,) at k=0; formation partners first on ties."""
    order = sorted(aligned, key=lambda a: (float(np.linalg.norm(a.pos[0] - p_i)), not a.formation))
    return order[:slots]
