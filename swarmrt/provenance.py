"""Provenance of results and checkpoints: which source revision made them."""

from __future__ import annotations

import subprocess
from pathlib import Path


def git_revision() -> str | None:
    """``HEAD`` commit of the source tree (``+dirty`` with uncommitted changes), None outside git."""
    root = Path(__file__).resolve().parents[1]

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=root, capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()

    try:
        head, dirty = (
            git("rev-parse", "--short", "HEAD"),
            git("status", "--porcelain", "--untracked-files=no"),
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("+dirty" if dirty else "")
