"""``swarmrt doctor --config RUN.yaml [--drone-file F --id N] [--pki-dir DIR] [--zenoh-config F | --connect E]``.

Checks this machine before a run, one line per check, ``ok`` / ``warn`` / ``FAIL`` (exit 1 on any FAIL):

* **time**: the kernel's clock discipline (``timedatectl``: NTP synchronised) and, with ``chronyc``, its
  offset ("System time"); with a bus (``--zenoh-config`` / ``--connect``), the offset to the supervisor's
  clock over the bus (:mod:`swarmrt.timesync`, 5 exchanges). Above :data:`swarmrt.timesync.WARN_MS`: warn.
* **ports**: a drone (``--drone-file``, ``--id``): a TCP connection to its router endpoint; a ground
  station: whether the secure router's port (``security.router_listen``) is free to bind here or already
  served (a router is up).
* **certificates** (``--pki-dir``, or the drone's ``ca``/``cert``/``key``): the CA and each certificate
  parse, are within their validity (warn under 30 days), are signed by the CA, the key matches the
  certificate and is not readable by others.
* **torch** and **checkpoints**: torch is installed where a learned model is configured, and every UAV's
  residual and the learned predictor's checkpoints exist (``swarmrt run``'s own pre-flight rule).
"""

from __future__ import annotations

import argparse
import datetime as dt
import importlib.util
import json
import re
import shutil
import socket
import subprocess
import sys
from pathlib import Path

from swarmrt.config import ConfigError, load_config
from swarmrt.config.drones import load_drones
from swarmrt.predictor.methods import CKPT_DIR
from swarmrt.residual import NO_CHECKPOINT
from swarmrt.timesync import WARN_MS

Check = tuple[str, str, str]  # (name, "ok" | "warn" | "FAIL", detail)


def _run(cmd: list[str]) -> str | None:
    if shutil.which(cmd[0]) is None:
        return None
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=5).stdout
    except (OSError, subprocess.TimeoutExpired):
        return None


def check_time() -> list[Check]:
    out: list[Check] = []
    sync = _run(["timedatectl", "show", "-p", "NTPSynchronized", "--value"])
    if sync is None or not sync.strip():
        out.append(
            ("time sync", "warn", "timedatectl not available: cannot tell whether the clock is disciplined")
        )
    else:
        ok = sync.strip() == "yes"
        out.append(("time sync", "ok" if ok else "warn", f"NTPSynchronized={sync.strip()} (timedatectl)"))
    tracking = _run(["chronyc", "tracking"])
    m = re.search(r"System time\s*:\s*([0-9.]+) seconds (fast|slow)", tracking or "")
    if m:
        ms = float(m.group(1)) * 1e3
        out.append(
            ("chrony offset", "ok" if ms <= WARN_MS else "warn", f"{ms:.3f} ms {m.group(2)} of NTP time")
        )
    return out


def check_bus_clock(bus_cfg, swarm: str) -> Check:
    from swarmrt.bus import Bus
    from swarmrt.timesync import TimeProbe

    with Bus(bus_cfg) as bus:
        probe = TimeProbe(bus, swarm, "operator", period_s=3600)
        samples = [s for s in (probe.ping_once(1.0) for _ in range(5)) if s is not None]
        est = probe.estimate()
        probe.close()
    if est is None:
        return ("clock vs supervisor", "FAIL", "no answer from the supervisor over the bus (is it up?)")
    state = "ok" if abs(est[0]) <= WARN_MS else "warn"
    return (
        "clock vs supervisor",
        state,
        f"{est[0]:+.2f} ms (round trip {est[1]:.2f} ms, {len(samples)}/5 answers)",
    )


def _hostport(endpoint: str) -> tuple[str, int]:
    rest = endpoint.partition("/")[2]
    host, _, port = rest.rpartition(":")
    return host.strip("[]"), int(port)


def check_connect(endpoint: str) -> Check:
    host, port = _hostport(endpoint)
    try:
        with socket.create_connection((host, port), timeout=3):
            return ("router reachable", "ok", f"TCP connect to {host}:{port}")
    except OSError as exc:
        return ("router reachable", "FAIL", f"{endpoint}: {exc}")


def check_listen(endpoint: str) -> Check:
    host, port = _hostport(endpoint)
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        try:
            s.bind((host, port))
        except OSError as exc:
            try:
                with socket.create_connection(("127.0.0.1" if host in ("0.0.0.0", "") else host, port), 2):
                    return ("router port", "ok", f"{endpoint}: in use, something answers (a router is up?)")
            except OSError:
                return ("router port", "FAIL", f"{endpoint}: cannot bind ({exc.strerror})")
    return ("router port", "ok", f"{endpoint}: free to bind")


def check_certs(ca_path: Path, pairs: list[tuple[Path, Path]]) -> list[Check]:
    from cryptography import x509
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.hazmat.primitives.serialization import load_pem_private_key

    try:
        ca = x509.load_pem_x509_certificate(ca_path.read_bytes())
    except (OSError, ValueError) as exc:
        return [("CA certificate", "FAIL", f"{ca_path}: {exc}")]
    now = dt.datetime.now(dt.UTC)
    out: list[Check] = []
    for cert_path, key_path in [(ca_path, None), *pairs]:
        label = cert_path.name
        try:
            cert = ca if key_path is None else x509.load_pem_x509_certificate(cert_path.read_bytes())
            left = (cert.not_valid_after_utc - now).days
            problems = []
            if now < cert.not_valid_before_utc or left < 0:
                problems.append("not valid now")
            if key_path is not None:
                ca.public_key().verify(
                    cert.signature, cert.tbs_certificate_bytes, ec.ECDSA(cert.signature_hash_algorithm)
                )
                key = load_pem_private_key(key_path.read_bytes(), password=None)
                if key.public_key().public_numbers() != cert.public_key().public_numbers():
                    problems.append(f"{key_path.name} is not this certificate's key")
                if key_path.stat().st_mode & 0o077:
                    problems.append(f"{key_path.name} is readable by others (chmod 600)")
        except Exception as exc:  # noqa: BLE001 - any parse/verify failure is the finding
            out.append(
                (f"cert {label}", "FAIL", f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__)
            )
            continue
        cn = cert.subject.rfc4514_string()
        state = "FAIL" if problems else ("warn" if left < 30 else "ok")
        out.append((f"cert {label}", state, "; ".join(problems) or f"{cn}, {left} days left"))
    return out


def check_models(cfg) -> list[Check]:
    has_torch = importlib.util.find_spec("torch") is not None
    learned = cfg.agent.predictor == "learned" or any(
        cfg.residual_for(i).model not in NO_CHECKPOINT for i in range(cfg.n_uav)
    )
    out: list[Check] = []
    if learned:
        out.append(("torch", "ok" if has_torch else "FAIL", "installed" if has_torch else "a learned model is "
                    "configured and torch is not installed (pip install -e '.[ml]')"))  # fmt: skip
    else:
        out.append(("torch", "ok", "not needed (no learned model configured)"))
    ckpts = {
        cfg.residual_for(i).ckpt for i in range(cfg.n_uav) if cfg.residual_for(i).model not in NO_CHECKPOINT
    }
    if cfg.agent.predictor == "learned":
        ckpts.add(cfg.agent.predictor_ckpt or str(CKPT_DIR / "ours.pt"))  # what agents.drone loads
    for c in sorted(p for p in ckpts if p):
        ok = Path(c).is_file()
        out.append((f"checkpoint {Path(c).name}", "ok" if ok else "FAIL", c if ok else f"{c}: not found"))
    return out


def add_doctor_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("doctor", help="check this machine before a run: time sync, ports, certificates, "
                       "torch, checkpoints", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--config", required=True, help="the run config YAML")
    p.add_argument("--drone-file", default=None, help="per-drone overlay (with --id: check as that drone)")
    p.add_argument("--id", type=int, default=None, help="this drone's UAV id (with --drone-file)")
    p.add_argument("--pki-dir", default=None, help="PKI folder to check (default: security.pki_dir)")
    p.add_argument("--zenoh-config", default=None, help="also measure the clock offset to the supervisor")
    p.add_argument("--connect", action="append", default=[], help="(or) endpoints of a peer session for it")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_doctor)


def run_checks(args: argparse.Namespace) -> list[Check]:
    cfg = load_config(args.config)
    checks = check_time()
    pki = args.pki_dir or cfg.security.pki_dir
    pairs: list[tuple[Path, Path]] = []
    ca = Path(pki) / "ca.pem" if pki else None
    if args.drone_file:
        if args.id is None:
            raise ConfigError("--drone-file needs --id N")
        df = load_drones(args.drone_file)
        df.check_swarm(cfg.swarm, cfg.n_uav)
        d = df.entry(args.id)
        if d.connect:
            checks.append(check_connect(d.connect))
        if d.connect and d.connect.startswith("tls/"):
            c, cert, key = df.tls_paths(d)
            ca, pairs = Path(c), [(Path(cert), Path(key))]
    else:
        checks.append(check_listen(cfg.security.router_listen))
        if ca is not None:
            pairs = [
                (c, c.with_suffix(".key")) for c in sorted(Path(pki).glob("*.pem")) if c.name != "ca.pem"
            ]
    if ca is not None:
        checks += check_certs(ca, pairs)
    checks += check_models(cfg)
    if args.zenoh_config or args.connect:
        from swarmrt.bus import BusConfig

        bus = (BusConfig(config_file=args.zenoh_config) if args.zenoh_config
               else BusConfig(mode="peer", connect=list(args.connect), multicast_scouting=False))  # fmt: skip
        checks.append(check_bus_clock(bus, cfg.swarm))
    return checks


def cmd_doctor(args: argparse.Namespace) -> int:
    try:
        checks = run_checks(args)
    except ConfigError as exc:
        print(f"swarmrt doctor: config error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps([{"check": n, "state": s, "detail": d} for n, s, d in checks], indent=2))
    else:
        for n, s, d in checks:
            print(f"{s:<5} {n:<28} {d}")
    bad = [n for n, s, _ in checks if s == "FAIL"]
    if bad:
        print(f"swarmrt doctor: {len(bad)} check(s) failed: {', '.join(bad)}", file=sys.stderr)
    return 1 if bad else 0
