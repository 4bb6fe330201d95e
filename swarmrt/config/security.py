"""The ``security:`` section of the run config: mTLS and the router's ACL for ``swarmrt run``.

With ``enabled: true`` the launcher starts a zenoh router (``swarmrt.run.router``) listening on
``router_listen`` over TLS with mutual authentication and the ACL generated from the swarm
(:mod:`swarmrt.security.acl`), and every child (sim, agents, supervisor) is a zenoh *client* of it with its
own certificate from ``pki_dir``: nobody listens but the router. ``pki_dir`` is made (CA and every identity)
when empty or missing; ``None`` means ``<run folder>/pki``.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, field_validator


class SecuritySection(BaseModel):
    model_config = ConfigDict(extra="forbid")

    enabled: bool = Field(
        False, description="mTLS + ACL through a router (see deploy/configs/local_secure.yaml)"
    )
    pki_dir: str | None = Field(
        None, description="PKI folder (ca.pem, <name>.pem/.key); made when empty; None: <run folder>/pki"
    )
    router_listen: str = Field("tls/127.0.0.1:7448", description="the router's TLS endpoint")
    count_denied: bool = Field(
        True,
        description="run the router with zenoh's access-control trace log and count denied messages from it "
        "(metrics.json security.denied_messages); costs one log line per routed message at the router",
    )

    @field_validator("router_listen")
    @classmethod
    def _tls(cls, v: str) -> str:
        proto, _, rest = v.partition("/")
        host, _, port = rest.rpartition(":")
        if proto != "tls" or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError(f"{v!r} is not a tls/HOST:PORT endpoint (e.g. tls/127.0.0.1:7448)")
        return v
