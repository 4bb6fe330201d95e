"""The launcher's side of a secure run's router, kept free of zenoh (the launcher forks its children, so it
never loads zenoh itself; :mod:`swarmrt.run.router` is the router process).

:func:`start_router` starts ``python -m swarmrt.run.router`` with the config of
:class:`swarmrt.security.tls.SecureRun` as the launcher's first child and waits for its ``router up`` line;
:func:`stop_router` ends it once every other child has exited; :func:`finish_security` adds the refusals
counted in its log to the run's ``metrics.json``.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from swarmrt.fileio import atomic_write_json
from swarmrt.security.tls import SecureRun, count_router_log, router_env

log = logging.getLogger(__name__)

UP_LINE = "swarmrt router up"
ROUTER_UP_TIMEOUT_S = 15.0


def start_router(launcher, secure: SecureRun, count_denied: bool) -> tuple[subprocess.Popen, Path, list[str]]:
    """Start the secure run's router as the launcher's first child and wait until it listens (its
    ``router up`` line); ``(process, log path, command)``. RuntimeError with its log tail if it does not come
    up within :data:`ROUTER_UP_TIMEOUT_S` (e.g. the port is taken: ``exit_on_failure``)."""
    cfg = launcher.cfg
    boot = [sys.executable, "-m", "swarmrt.run._boot", str(os.getpid()), "swarmrt.run.router"]
    cmd = [*boot, "--zenoh-config", str(secure.files["router"]), "--swarm", cfg.swarm]
    cmd += ["--log-level", launcher.log_level]
    log_path = launcher.out / "logs" / "router.log"
    proc = launcher._popen(cmd, log_path, router_env(count_denied))
    deadline = time.monotonic() + ROUTER_UP_TIMEOUT_S
    while UP_LINE not in _read(log_path):
        if proc.poll() is not None or time.monotonic() > deadline:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            tail = "\n".join(_read(log_path).splitlines()[-15:])
            raise RuntimeError(f"the router did not come up on {secure.listen} (log {log_path}):\n{tail}")
        time.sleep(0.02)
    log.info("router up on %s (mTLS, ACL from the swarm config; PKI %s)", secure.listen, secure.pki_dir)
    return proc, log_path, cmd


def stop_router(child, grace_s: float = 5.0) -> None:
    """SIGTERM the router child, SIGKILL after ``grace_s``."""
    child.proc.send_signal(signal.SIGTERM)
    try:
        child.proc.wait(timeout=grace_s)
    except subprocess.TimeoutExpired:
        child.proc.kill()
        child.proc.wait()


def _read(path: Path) -> str:
    try:
        return path.read_text(errors="replace")
    except OSError:
        return ""


def finish_security(out: Path, count_denied: bool = True) -> dict | None:
    """Add the router's counts to ``out/metrics.json``'s ``security`` section (written by the supervisor with
    ``tls``, ``acl`` and ``src_mismatch_dropped``): ``refused_links`` and ``denied_messages`` as
    :func:`swarmrt.security.tls.count_router_log` defines them (``denied_messages`` is None when the router ran
    without the ACL trace log, ``security.count_denied: false``). Returns the section (None: no metrics)."""
    path = Path(out) / "metrics.json"
    try:
        m = json.loads(path.read_text())
    except (OSError, ValueError):
        log.warning("no readable %s: the router's counts are not recorded", path)
        return None
    refused, denied = count_router_log(_read(Path(out) / "logs" / "router.log"))
    sec = dict(m.get("security") or {"tls": True, "acl": True, "src_mismatch_dropped": 0})
    sec.update(refused_links=refused, denied_messages=denied if count_denied else None)
    m["security"] = sec
    atomic_write_json(path, m)
    if refused or denied or sec.get("src_mismatch_dropped"):
        log.warning("security: %d refused TLS links, %d messages denied by the ACL, %d dropped for a src that did "
                    "not match the key", refused, denied, sec.get("src_mismatch_dropped", 0))  # fmt: skip
    return sec
