"""``swarmrt pki init|issue`` and ``swarmrt deploy acl``: the PKI and the router's ACL from the command line.

``swarmrt pki init DIR`` makes the CA (``DIR/ca.pem``, ``DIR/ca.key`` mode 0600); ``swarmrt pki issue DIR NAME
--role ROLE [--san HOST ...]`` signs ``DIR/NAME.pem`` / ``DIR/NAME.key`` (the CN is ``NAME``; agents are
``uav-00``, ``uav-01``, ...). ``swarmrt deploy acl CONFIG [--set k=v] [--out F]`` prints (or writes) the
router's ``access_control`` block for that swarm; ``--router`` prints the whole router config instead
(``--pki-dir``, ``--listen``). Exit codes: 0 done, 2 bad arguments, config or PKI folder.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from swarmrt.config import ConfigError, load_config
from swarmrt.fileio import atomic_write_text
from swarmrt.security import pki
from swarmrt.security.acl import access_control
from swarmrt.security.tls import client_config_files, router_config


def _pki_init(args: argparse.Namespace) -> int:
    try:
        ca = pki.init_ca(args.dir, force=args.force)
    except pki.PkiError as exc:
        print(f"swarmrt: {exc}", file=sys.stderr)
        return 2
    print(f"swarmrt: CA written: {ca.cert} (key {ca.key}, mode 0600)")
    return 0


def _pki_issue(args: argparse.Namespace) -> int:
    try:
        ident = pki.issue(args.dir, args.name, args.role, sans=tuple(args.san), days=args.days)
    except pki.PkiError as exc:
        print(f"swarmrt: {exc}", file=sys.stderr)
        return 2
    print(f"swarmrt: issued {args.role} {ident.name}: {ident.cert} (key {ident.key}, mode 0600)")
    return 0


def _deploy_acl(args: argparse.Namespace) -> int:
    try:
        cfg = load_config(args.config, args.set)
    except ConfigError as exc:
        print(f"swarmrt: config error: {exc}", file=sys.stderr)
        return 2
    if args.router:
        pki_dir = Path(args.pki_dir or cfg.security.pki_dir or "pki")
        tree = router_config(cfg.swarm, cfg.n_uav, pki_dir, args.listen or cfg.security.router_listen)
    else:
        tree = access_control(cfg.swarm, cfg.n_uav)
    text = json.dumps(tree, indent=2) + "\n"
    if args.out is None:
        sys.stdout.write(text)
    else:
        atomic_write_text(args.out, text)
        print(f"swarmrt: wrote {args.out}", file=sys.stderr)
    return 0


def _deploy_client(args: argparse.Namespace) -> int:
    """A zenoh client config for identity NAME over mTLS (the ground station's sim, supervisor, operator)."""
    d = Path(args.pki_dir)
    for f in ("ca.pem", f"{args.name}.pem", f"{args.name}.key"):
        if not (d / f).is_file():
            print(
                f"swarmrt: {d / f}: no such file (swarmrt pki issue {d} {args.name} --role ...)",
                file=sys.stderr,
            )
            return 2
    if not args.connect.startswith("tls/"):
        print(f"swarmrt: --connect {args.connect!r}: a tls/HOST:PORT endpoint", file=sys.stderr)
        return 2
    tree = client_config_files(str(d / "ca.pem"), str(d / f"{args.name}.pem"), str(d / f"{args.name}.key"),
                               args.connect)  # fmt: skip
    atomic_write_text(args.out, json.dumps(tree, indent=2) + "\n")
    print(f"swarmrt: wrote {args.out} ({args.name}, client of {args.connect})", file=sys.stderr)
    return 0


def add_pki_parser(sub) -> None:
    p = sub.add_parser("pki", help="a private CA and per-identity certificates for mTLS on the bus")
    psub = p.add_subparsers(dest="pki", required=True)
    i = psub.add_parser("init", help="make the CA in DIR (ca.pem, ca.key)", description=__doc__)
    i.add_argument("dir", type=Path)
    i.add_argument("--force", action="store_true", help="replace an existing CA (invalidates every cert)")
    i.set_defaults(func=_pki_init)
    s = psub.add_parser("issue", help="issue DIR/NAME.pem and .key signed by the CA in DIR")
    s.add_argument("dir", type=Path)
    s.add_argument("name", help="the identity and certificate CN, e.g. uav-03, sim, supervisor, router")
    s.add_argument("--role", required=True, choices=pki.ROLES)
    s.add_argument("--san", action="append", default=[], help="extra DNS name or IP (repeatable)")
    s.add_argument("--days", type=int, default=pki.LEAF_DAYS, help="validity [days]")
    s.set_defaults(func=_pki_issue)


def add_deploy_parser(sub) -> None:
    p = sub.add_parser("deploy", help="deployment files generated from a swarm config")
    dsub = p.add_subparsers(dest="deploy", required=True)
    a = dsub.add_parser(
        "acl", help="the router's access-control list for a swarm config", description=__doc__
    )
    a.add_argument("config", help="run config YAML")
    a.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override")
    a.add_argument("--out", type=Path, default=None, help="write here (atomically) instead of stdout")
    a.add_argument("--router", action="store_true", help="the whole router config (TLS + ACL), not the ACL")
    a.add_argument("--pki-dir", default=None, help="with --router: the PKI folder (default security.pki_dir)")
    a.add_argument("--listen", default=None, help="with --router: endpoint (default security.router_listen)")
    a.set_defaults(func=_deploy_acl)
    c = dsub.add_parser(
        "client",
        help="a zenoh client config over mTLS for one identity (sim, supervisor, operator on the ground station)",
    )
    c.add_argument(
        "name", help="the identity, e.g. sim, supervisor, operator (its NAME.pem/.key in --pki-dir)"
    )
    c.add_argument("--pki-dir", required=True, help="the PKI folder (ca.pem, NAME.pem, NAME.key)")
    c.add_argument("--connect", required=True, help="the router's endpoint, e.g. tls/127.0.0.1:7448")
    c.add_argument("--out", type=Path, required=True, help="the JSON5 file to write")
    c.set_defaults(func=_deploy_client)
