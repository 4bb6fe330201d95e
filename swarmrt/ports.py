"""Free loopback ports for the processes a run or a test starts, drawn below the kernel's ephemeral range.

A port from ``bind(("127.0.0.1", 0))`` is an ephemeral one (Linux: ``ip_local_port_range``, 32768-60999
here), the range every outgoing TCP connection and unbound UDP socket takes its source port from: between
the draw and the child's own bind, another process's connection can take it. Measured in ``swarmrt eval
faults --quick --only mavlink``: a restarted agent found its listen port held that way, four times in a row,
and the whole group failed. Ports drawn below that range are never taken by a connection's source port.
"""

from __future__ import annotations

import random
import socket
from pathlib import Path

RANGE_FILE = Path("/proc/sys/net/ipv4/ip_local_port_range")
SPAN = 12000  # ports below the ephemeral range to draw from


def draw_range() -> tuple[int, int] | None:
    """``(lo, hi)`` (hi exclusive) just below the ephemeral range, or None where the range is unknown."""
    try:
        low = int(RANGE_FILE.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None
    return (max(1024, low - SPAN), low) if low > 2048 else None


def free_ports(n: int, udp: bool = False) -> list[int]:
    """``n`` distinct ports free on 127.0.0.1 now (TCP, or UDP with ``udp``), held together while drawn."""
    kind = socket.SOCK_DGRAM if udp else socket.SOCK_STREAM
    span, rng = draw_range(), random.SystemRandom()
    socks: list[socket.socket] = []
    ports: list[int] = []
    try:
        for _ in range(50 * n + 200):
            if len(ports) == n:
                break
            s = socket.socket(socket.AF_INET, kind)
            try:
                s.bind(("127.0.0.1", 0 if span is None else rng.randrange(*span)))
            except OSError:
                s.close()
                continue
            socks.append(s)
            ports.append(s.getsockname()[1])
        if len(ports) < n:
            raise RuntimeError(f"no {n} free {'UDP' if udp else 'TCP'} ports on 127.0.0.1")
        return ports
    finally:
        for s in socks:
            s.close()
