"""Forward-pass timing of a predictor: the protocol of ``swarmrt bench predict`` and Table I's latency column.

One random-walk scene of ``agents`` x 8 past frames x 3 axes (seed 0), one untimed call, then ``repeats``
calls timed with ``perf_counter``; median and p90 [ms].
"""

from __future__ import annotations

import time

import numpy as np


def measure(method, agents: int, repeats: int, rate_hz: float = 10.0, samples: int = 0) -> dict:
    """Median / p90 [ms] of ``predict`` (or ``predict_samples`` with ``samples`` > 0) on one random-walk scene."""
    rng = np.random.default_rng(0)
    past = np.cumsum(rng.normal(size=(1, agents, 8, 3)) * 0.1, axis=2)
    mask = np.ones((1, agents), dtype=bool)
    rate = getattr(method, "rate", None) or rate_hz

    def call():
        if samples:
            return method.predict_samples(past, mask, rate, samples)
        return method.predict(past, mask, rate)

    call()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        call()
        ts.append(1e3 * (time.perf_counter() - t0))
    return {"median": float(np.median(ts)), "p90": float(np.percentile(ts, 90)), "n": repeats}
