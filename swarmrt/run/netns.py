"""A two-namespace network lab for fault tests: real packet drop on one link, nothing outside touched.

Topology (both namespaces are new and private to the lab; the host's own namespace gets no interface,
address or route, so the lab cannot clash with, or send anything to, the host's networks)::

    +---------- netns swrt-<pid>-<n>-a ----------+        +---------- netns swrt-<pid>-<n>-b ----------+
    |  lo       127.0.0.1 (up)                   |        |  lo       127.0.0.1 (up)                   |
    |  veth-a   10.213.0.1/30  <=== veth pair ===========>  veth-b   10.213.0.2/30                     |
    |                                            |        |  nft table swrt_drop (drop_percent > 0):   |
    |                                            |        |    ingress of veth-b: numgen random        |
    |                                            |        |                       mod 100 < P drop     |
    |                                            |        |    egress  of veth-b: the same             |
    +--------------------------------------------+        +--------------------------------------------+

``P`` = ``drop_percent`` [%, integer 0..100]: each IP packet crossing ``veth-b`` is dropped
independently with probability ``P / 100`` in each direction, so a request a -> b and its answer b -> a
both get through with probability ``(1 - P/100)^2``. The rules sit in the ``netdev`` family (ingress and
egress hooks of the device), so a dropped packet is lost as on a bad radio link: the sender's socket sees
no error. ARP is left alone (losing it would add whole-second address-resolution stalls on top of the
loss, and lose the packets beyond the queue of an unresolved neighbour). Where the kernel lacks the netdev
egress hook (before Linux 5.16) the lab falls back to the ``inet`` family's input and output hooks
(``iifname``/``oifname veth-b``), logged; there a packet dropped on output gives the sender EPERM (UDP
``sendto`` raises, TCP retries at once), a weaker emulation of loss.
:attr:`NetnsLab.hooks` says which one a lab uses.

Why nftables ``numgen random``: ``tc netem`` (the usual loss emulator) is not built into every kernel (it
is missing on our CI hosts), while ``numgen`` only needs nf_tables; nft 1.0.6 spells it
``numgen random mod 100 < P`` (``meta random`` does not parse there). Addresses are fixed
(10.213.0.0/30) because each lab's pair lives only inside its own two namespaces: two labs at once (other
pids, or ``n`` within one process) never share a routing table.

Use :func:`netns_unavailable` first (root, ``ip``, ``nft``, namespace creation), then::

    with netns_lab(drop_percent=40) as lab:
        subprocess.run([*lab.prefix("b"), "python", "..."])   # runs inside namespace b

Everything the lab made is removed on exit, also when the body raises: deleting a namespace removes its
end of the veth pair (and with it the other end) and its nft table. Teardown is idempotent. Processes still
running inside a namespace keep it alive until they exit, so stop them before leaving the ``with`` block.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import os
import shutil
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

log = logging.getLogger(__name__)
ADDR_A, ADDR_B, PREFIX_LEN = "10.213.0.1", "10.213.0.2", 30
VETH_A, VETH_B = "veth-a", "veth-b"
NFT_TABLE = "swrt_drop"
_count = itertools.count()


class NetnsError(RuntimeError):
    """A lab command failed: the message names the command and its stderr."""


def _run(*cmd: str, stdin: str | None = None) -> str:
    """Run ``cmd`` (check=True); a failure raises :class:`NetnsError` naming the command."""
    try:
        r = subprocess.run(cmd, input=stdin, capture_output=True, text=True, check=True, timeout=30)
    except FileNotFoundError as exc:
        raise NetnsError(f"`{' '.join(cmd)}` failed: {exc}") from None
    except subprocess.CalledProcessError as exc:
        err = (exc.stderr or exc.stdout or "").strip()
        raise NetnsError(f"`{' '.join(cmd)}` exited {exc.returncode}: {err}") from None
    except subprocess.TimeoutExpired:
        raise NetnsError(f"`{' '.join(cmd)}` did not finish in 30 s") from None
    return r.stdout


def nft_ruleset(drop_percent: int, ifname: str = VETH_B, family: str = "netdev") -> str:
    """The nft script (for ``nft -f -``) dropping ``drop_percent`` % of the packets in and out of
    ``ifname``: ``family`` "netdev" (ingress/egress hooks of the device) or "inet" (input/output hooks)."""
    rule = f"numgen random mod 100 < {int(drop_percent)} drop"
    if family == "netdev":
        hooks = [(n, f'type filter hook {n} device "{ifname}" priority 0', "meta protocol { ip, ip6 } ")
                 for n in ("ingress", "egress")]  # fmt: skip
    elif family == "inet":
        hooks = [(n, f"type filter hook {n} priority 0", f'{m} "{ifname}" ')
                 for n, m in (("input", "iifname"), ("output", "oifname"))]  # fmt: skip
    else:
        raise ValueError(f"family must be 'netdev' or 'inet', got {family!r}")
    chains = "".join(f"  chain {n} {{ {h}; policy accept; {match}{rule}; }}\n" for n, h, match in hooks)
    return f"table {family} {NFT_TABLE} {{\n{chains}}}\n"


@dataclass(frozen=True)
class NetnsLab:
    """A running lab: namespace names, the veth addresses [IPv4 dotted] and the drop probability [%]."""

    ns_a: str
    ns_b: str
    addr_a: str = ADDR_A
    addr_b: str = ADDR_B
    drop_percent: int = 0
    hooks: str = "none"  # where the drop rules sit: "netdev ingress/egress", "inet input/output" or "none"

    def ns(self, side: str) -> str:
        """The namespace name of ``side`` ("a" or "b")."""
        if side not in ("a", "b"):
            raise ValueError(f"side must be 'a' or 'b', got {side!r}")
        return self.ns_a if side == "a" else self.ns_b

    def addr(self, side: str) -> str:
        """The veth address of ``side`` ("a" or "b")."""
        self.ns(side)  # validates side
        return self.addr_a if side == "a" else self.addr_b

    def prefix(self, side: str) -> tuple[str, ...]:
        """Command prefix running a program inside ``side``'s namespace; ``ip netns exec`` execs it in the
        same process (no fork), so a child's parent pid stays its launcher."""
        return ("ip", "netns", "exec", self.ns(side))


def _namespaces() -> set[str]:
    out = _run("ip", "netns", "list")
    return {line.split()[0] for line in out.splitlines() if line.strip()}


def delete_namespaces(*names: str) -> None:
    """Delete the namespaces ``names`` that exist (idempotent; failures are logged, never raised)."""
    try:
        have = _namespaces()
    except NetnsError as exc:
        log.warning("cannot list network namespaces for cleanup: %s", exc)
        have = set(names)
    for name in names:
        if name not in have:
            continue
        try:
            _run("ip", "netns", "del", name)
            log.debug("deleted network namespace %s", name)
        except NetnsError as exc:
            log.warning("cleanup: %s", exc)


def _build(lab: NetnsLab) -> str:
    """Make the namespaces, the veth pair and the drop table of ``lab``; returns where the rules sit."""
    a, b = lab.ns_a, lab.ns_b
    delete_namespaces(a, b)  # left by a killed process that had our pid: the names are ours
    _run("ip", "netns", "add", a)
    _run("ip", "netns", "add", b)
    for ns in (a, b):
        _run("ip", "-n", ns, "link", "set", "lo", "up")
    # both ends are created inside the namespaces: no interface ever appears in the host's namespace
    _run("ip", "-n", a, "link", "add", VETH_A, "type", "veth", "peer", "name", VETH_B, "netns", b)
    _run("ip", "-n", a, "addr", "add", f"{lab.addr_a}/{PREFIX_LEN}", "dev", VETH_A)
    _run("ip", "-n", b, "addr", "add", f"{lab.addr_b}/{PREFIX_LEN}", "dev", VETH_B)
    _run("ip", "-n", a, "link", "set", VETH_A, "up")
    _run("ip", "-n", b, "link", "set", VETH_B, "up")
    if lab.drop_percent <= 0:
        return "none"
    nft = ("ip", "netns", "exec", b, "nft", "-f", "-")
    try:
        _run(*nft, stdin=nft_ruleset(lab.drop_percent, family="netdev"))
        return "netdev ingress/egress"
    except NetnsError as exc:
        log.warning("no netdev egress hook here (%s): dropping in the inet input/output hooks instead", exc)
    _run(*nft, stdin=nft_ruleset(lab.drop_percent, family="inet"))
    return "inet input/output"


@contextmanager
def netns_lab(drop_percent: int = 0) -> Iterator[NetnsLab]:
    """Create the lab of the module docstring (``drop_percent`` [%] 0..100 on namespace b's veth; 0: no
    nft table), yield its :class:`NetnsLab`, and delete both namespaces on exit, even on an exception."""
    if not 0 <= int(drop_percent) <= 100:
        raise ValueError(f"drop_percent must be in 0..100, got {drop_percent}")
    tag = f"swrt-{os.getpid()}-{next(_count)}"
    lab = NetnsLab(ns_a=f"{tag}-a", ns_b=f"{tag}-b", drop_percent=int(drop_percent))
    try:
        lab = dataclasses.replace(lab, hooks=_build(lab))
        log.info(
            "network lab %s (%s) <-> %s (%s), %d %% drop on %s (%s)",
            lab.ns_a, lab.addr_a, lab.ns_b, lab.addr_b, lab.drop_percent, VETH_B, lab.hooks,
        )  # fmt: skip
        yield lab
    finally:
        delete_namespaces(lab.ns_a, lab.ns_b)


def netns_unavailable() -> str | None:
    """Why the lab cannot run here (not root, no ``ip``, no ``nft``, a namespace cannot be made or
    filtered), or None when it can. Makes (and deletes) one probe namespace; sends no traffic."""
    if os.geteuid() != 0:
        return "network namespaces need root (run as root, e.g. in the CI container)"
    for tool, pkg in (("ip", "iproute2"), ("nft", "nftables")):
        if shutil.which(tool) is None:
            return f"`{tool}` not found (install the Debian package {pkg})"
    probe = f"swrt-{os.getpid()}-probe"
    try:
        _run("ip", "netns", "add", probe)
        _run("ip", "netns", "exec", probe, "nft", "-c", "-f", "-", stdin=nft_ruleset(1, "lo", family="inet"))
    except NetnsError as exc:
        return f"cannot set up a filtered network namespace: {exc}"
    finally:
        delete_namespaces(probe)
    return None
