"""Ports for a run's processes are drawn below the kernel's ephemeral range (swarmrt/ports.py), so no
outgoing connection's source port can take one between the draw and the child's bind."""

import socket

from swarmrt.ports import draw_range, free_ports


def test_ports_are_distinct_free_and_below_the_ephemeral_range():
    span = draw_range()
    for udp in (False, True):
        ports = free_ports(20, udp=udp)
        assert len(set(ports)) == 20
        if span is not None:
            assert all(span[0] <= p < span[1] for p in ports), (span, ports)
        for p in ports[:3]:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM if udp else socket.SOCK_STREAM) as s:
                s.bind(("127.0.0.1", p))  # free indeed


def test_a_held_port_is_never_drawn(monkeypatch):
    held = socket.socket()
    held.bind(("127.0.0.1", 0))
    p = held.getsockname()[1]
    monkeypatch.setattr("swarmrt.ports.draw_range", lambda: (p, p + 2))  # two candidates, one held
    try:
        assert free_ports(1) == [p + 1]
    finally:
        held.close()
