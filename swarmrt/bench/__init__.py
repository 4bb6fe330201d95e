"""Benchmarks: commands that print a table and write JSON (``swarmrt bench ...``), never timed tests."""

from __future__ import annotations

import os
import platform
import sys
from importlib import metadata

from swarmrt.provenance import git_revision

__all__ = ["git_revision", "machine_info"]


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def machine_info(threads: str) -> dict:
    """What every benchmark JSON records about where it ran; ``threads`` states the thread settings."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = None
    return {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "cpus_usable": usable,
        "git": git_revision(),
        "casadi": _version("casadi"),
        "zenoh": _version("eclipse-zenoh"),
        "threads": threads,
    }
