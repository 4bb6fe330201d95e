"""The config field every learned residual shares (kept apart from :mod:`.observer`, which needs no config
layer: the observer baselines are built by ``make_residual`` without importing ``swarmrt.config``)."""

from __future__ import annotations

from pydantic import Field

from swarmrt.config.learned import ModelConfig


class ObserverFields(ModelConfig):
    """Config field every learned residual shares: ``observer_hz`` None (plain model) or the DOB cutoff [Hz]
    of the residual-on-observer variant (the model learns Delta - y_DOB)."""

    observer_hz: float | None = Field(None, gt=0)
