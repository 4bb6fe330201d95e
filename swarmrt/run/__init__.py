"""Orchestration: the launcher, the in-process runner, the supervisor, the router, the run report and the
run folder. The only part of the runtime (besides the offline tools) that imports ``agents/`` and ``sim/``."""
