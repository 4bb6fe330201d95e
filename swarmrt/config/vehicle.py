"""``vehicle:``: what the agents fly -- the simulator over the bus, or a flight controller over MAVLink.

``backend: sim`` (default): the agents command the simulator's force over the bus
(:class:`agents.sim_vehicle.SimBusVehicle`). ``backend: mavlink``: each UAV is a MAVLink autopilot of
``flavour`` (``px4`` offboard / ``ardupilot`` GUIDED); in simulation the sim serves one endpoint per UAV
(:mod:`sim.mavlink`), in the field it is the real flight controller.

Addressing as PX4 SITL's offboard link: UAV i's autopilot sends to UDP ``127.0.0.1:(remote_base + i)`` from
its local port ``bind_base + i`` (0: any free port), so the agent connects with ``url`` formatted with
``port = remote_base + i`` (default ``udpin:127.0.0.1:{port}``; a serial device in the field, e.g.
``/dev/ttyACM0,921600``). System id ``sysid_base + i``.

Frames: every autopilot's LOCAL_NED has its own origin. ``origins`` gives UAV i's origin in the swarm's
common world ENU frame [m] (one ``[x, y, z]`` per UAV); None: each UAV's start position on the ground
(scenario start xy, z = 0), which is where the simulated autopilots boot. Or ``geo_origin`` (lat, lon, alt): a
geodetic origin shared by the swarm; each agent then computes its autopilot's LOCAL_NED origin from the
autopilot's HOME_POSITION (flat earth, :mod:`swarmrt.mavlink_codec`) and ``origins`` only places the simulated
homes.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class VehicleSection(BaseModel):
    model_config = ConfigDict(extra="forbid")

    backend: Literal["sim", "mavlink"] = "sim"
    flavour: Literal["px4", "ardupilot"] = "px4"
    remote_base: int = Field(14540, ge=1, le=65000, description="UAV i's autopilot sends to 127.0.0.1:this+i")
    bind_base: int = Field(14580, ge=0, le=65000, description="UAV i's autopilot binds this+i (0: any free)")
    sysid_base: int = Field(1, ge=1, le=250)
    url: str = Field("udpin:127.0.0.1:{port}", description="the agent's connection, {port} = remote_base + i")
    rate_hz: float = Field(50.0, ge=20.0, le=200.0, description="LOCAL_POSITION_NED rate asked for [Hz]")
    prestream_s: float = Field(1.0, ge=0.0, le=5.0, description="setpoints streamed before OFFBOARD [s]")
    heartbeat_timeout_s: float = Field(2.0, gt=0.0, le=10.0)
    params: dict[str, float] = Field(
        {},
        description="REAL32 autopilot parameters every agent writes before take-off, re-sent until echoed "
        "(e.g. {MPC_XY_VEL_I_ACC: 0.0}); a name the autopilot does not have stops the take-off with a timeout",
    )
    guid_timeout_s: float | None = Field(
        None,
        ge=0.1,
        le=5.0,
        description="ArduPilot: the GUID_TIMEOUT [s] the agent writes before take-off (how long the autopilot "
        "flies a dead companion's last velocity / acceleration target; ArduCopter's default 3 s let UAV 2 run "
        "1.94 m on, docs/MAVLINK.md); None: leave the autopilot's",
    )
    tick_s: float = Field(0.01, gt=0.0, le=0.05, description="the simulated autopilots' tick [s]")
    max_speed_mps: float = Field(
        8.0,
        gt=0.0,
        le=20.0,
        description="the fastest setpoint an agent sends its autopilot [m/s] (velocity capped, acceleration "
        "feed-forward cut beyond it; agents.mavlink_run.limit_setpoint): a lossy agent catching up flew 9 m/s "
        "past a neighbour without it; lower suits slower missions, docs/MAVLINK.md",
    )
    origins: list[tuple[float, float, float]] | None = None
    signing_key_file: str | None = Field(
        None,
        description="MAVLink 2 signing required, UAV i's key in this file ({uav} = i; 64 hex digits, "
        "mode 0600, provisioned out of band); None: unsigned",
    )
    geo_origin: tuple[float, float, float] | None = Field(
        None,
        description="shared geodetic origin of world ENU (lat, lon [deg], alt [m AMSL]): the agents take "
        "each LOCAL_NED origin from HOME_POSITION instead of origins; the simulated autopilots use it too",
    )
    companion_hosts: list[str] | None = Field(
        None,
        description="simulation only: UAV i's simulated autopilot sends to companion_hosts[i] (its agent's "
        "address, e.g. in another network namespace) and binds all interfaces; None: 127.0.0.1, loopback only",
    )

    def port(self, uav: int) -> int:
        return self.remote_base + uav

    def key_file(self, uav: int) -> str:
        """UAV ``uav``'s signing key file (``signing_key_file`` formatted with ``uav``)."""
        return str(self.signing_key_file).format(uav=uav)

    def url_for(self, uav: int) -> str:
        return self.url.format(port=self.port(uav))

    def homes(self, starts: np.ndarray) -> np.ndarray:
        """Each UAV's LOCAL_NED origin in world ENU (M, 3) [m], from ``origins`` or the start positions
        ``starts`` (M, >=2) put on the ground (z = 0). Raises ValueError if ``origins`` has another length."""
        starts = np.asarray(starts, dtype=float)
        if self.origins is None:
            return np.column_stack([starts[:, 0], starts[:, 1], np.zeros(len(starts))])
        if len(self.origins) != len(starts):
            raise ValueError(f"vehicle.origins: {len(self.origins)} origins for {len(starts)} UAVs")
        return np.array(self.origins, dtype=float)
