"""The per-drone overlay (``deploy/drones.yaml``): what differs from one companion computer to the next.

The run config (one file, the same everywhere, fingerprinted by :mod:`swarmrt.fingerprint`) says what the
swarm flies; this file says where each drone is: its id, hostname, certificate, zenoh endpoint, autopilot
link and the LOCAL_NED origin of its autopilot. None of it enters the fingerprint. ``swarmrt agent --id N
--drone-file F`` reads entry N:

* ``connect`` (a zenoh endpoint, e.g. ``tls/192.168.1.10:7448``): the agent is a zenoh *client* of the
  router there, with mTLS (``ca``, ``cert``, ``key``, default ``<pki_dir>/ca.pem``, ``<pki_dir>/uav-NN.pem``,
  ``.key``) on a ``tls/`` endpoint; or ``zenoh_config``, a zenoh JSON5 file used as it is;
* ``mavlink`` (e.g. ``/dev/ttyACM0,921600`` or ``udpin:0.0.0.0:14540``) replaces ``vehicle.url`` and
  ``origin`` (``[x, y, z]`` world ENU [m]) replaces the drone's entry of ``vehicle.origins`` for its
  MAVLink vehicle (``vehicle.backend: mavlink``).

Errors name the key: ``drones.1.mavlnk: Extra inputs are not permitted``.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from swarmrt.config.run import ConfigError, format_validation_error, read_yaml_mapping

ENDPOINT = r"^(tcp|tls|udp|quic)/[^/\s]+:[0-9]{1,5}$"


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class GroundStation(_Strict):
    hostname: str = Field(min_length=1)
    ip: str = Field(min_length=1)
    runs: list[str] = ["router", "sim", "supervisor"]
    router_listen: str | None = Field(None, pattern=ENDPOINT, description="the router's endpoint")


class DroneEntry(_Strict):
    id: int = Field(ge=0, description="UAV index in the scenario (the agent's --id)")
    hostname: str = Field(min_length=1)
    connect: str | None = Field(None, pattern=ENDPOINT, description="zenoh endpoint of the router")
    zenoh_config: str | None = Field(None, description="zenoh JSON5 file (instead of connect)")
    ca: str | None = Field(None, description="CA certificate (default <pki_dir>/ca.pem)")
    cert: str | None = Field(None, description="this drone's certificate (default <pki_dir>/uav-NN.pem)")
    key: str | None = Field(None, description="its private key (default <pki_dir>/uav-NN.key)")
    mavlink: str | None = Field(None, min_length=1, description="the autopilot link (vehicle.url)")
    origin: tuple[float, float, float] | None = Field(
        None, description="the autopilot's LOCAL_NED origin in world ENU [m]"
    )
    notes: str = ""

    @model_validator(mode="after")
    def _one_bus(self) -> DroneEntry:
        if self.connect and self.zenoh_config:
            raise ValueError("give connect or zenoh_config, not both")
        return self


class DroneFile(_Strict):
    swarm: str | None = Field(None, description="the run config's swarm (checked when given)")
    pki_dir: str | None = Field(None, description="default folder of ca.pem, uav-NN.pem, uav-NN.key")
    ground_station: GroundStation | None = None
    drones: list[DroneEntry] = Field(min_length=1)

    @model_validator(mode="after")
    def _unique(self) -> DroneFile:
        for what in ("id", "hostname"):
            vals = [getattr(d, what) for d in self.drones]
            dup = sorted({v for v in vals if vals.count(v) > 1}, key=str)
            if dup:
                raise ValueError(f"drones: {what} {', '.join(map(str, dup))} listed more than once")
        return self

    def entry(self, uav: int) -> DroneEntry:
        for d in self.drones:
            if d.id == uav:
                return d
        raise ConfigError(
            f"drones: no entry with id {uav} (ids: {', '.join(str(d.id) for d in self.drones)})"
        )

    def tls_paths(self, d: DroneEntry) -> tuple[str, str, str]:
        """``(ca, cert, key)`` of drone ``d`` (its own, or the defaults in ``pki_dir``); ConfigError if unknown."""
        name = f"uav-{d.id:02d}"
        base = Path(self.pki_dir) if self.pki_dir else None
        out = []
        for field, default in (("ca", "ca.pem"), ("cert", f"{name}.pem"), ("key", f"{name}.key")):
            val = getattr(d, field) or (str(base / default) if base else None)
            if val is None:
                raise ConfigError(f"drones.{d.id}.{field}: needed for a tls/ endpoint (or set pki_dir)")
            out.append(val)
        return out[0], out[1], out[2]

    def check_swarm(self, swarm: str, n_uav: int) -> None:
        if self.swarm is not None and self.swarm != swarm:
            raise ConfigError(f"drones: swarm {self.swarm!r} is not the run config's swarm {swarm!r}")
        bad = [d.id for d in self.drones if d.id >= n_uav]
        if bad:
            raise ConfigError(f"drones: id {', '.join(map(str, bad))} not in this swarm of {n_uav} UAVs")


def load_drones(path: str | Path) -> DroneFile:
    path = Path(path)
    tree = read_yaml_mapping(path, "drone file")
    try:
        return DroneFile.model_validate(tree)
    except ValidationError as exc:
        raise ConfigError(f"{path}: {format_validation_error(exc)}") from None
