"""Shared pytest fixtures: free loopback ports and zenoh loopback endpoints (no zenoh import here)."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from swarmrt.ports import free_ports


def _free_tcp_port() -> int:
    return free_ports(1)[0]  # below the ephemeral range (swarmrt/ports.py)


@pytest.fixture
def free_port() -> Callable[[], int]:
    """Factory of free TCP ports on 127.0.0.1, distinct within one test: ``p1, p2 = free_port(), free_port()``."""
    seen: set[int] = set()

    def make() -> int:
        while (port := _free_tcp_port()) in seen:
            pass
        seen.add(port)
        return port

    return make


@pytest.fixture
def loopback_endpoint(free_port: Callable[[], int]) -> Callable[[], tuple[int, str]]:
    """Factory of ``(port, "tcp/127.0.0.1:PORT")`` pairs on fresh free ports."""

    def make() -> tuple[int, str]:
        port = free_port()
        return port, f"tcp/127.0.0.1:{port}"

    return make
