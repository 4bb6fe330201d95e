"""The swarm wire contract: message models, ``pack``/``unpack`` and key expressions.

Depends only on pydantic, msgpack and numpy. Use ``from bus_schemas import DroneState, pack, unpack, keys``.
"""

from bus_schemas import keys
from bus_schemas.base import (
    MAX_ARRAY_SAMPLES,
    MAX_PAYLOAD_BYTES,
    SCHEMA_VERSION,
    DecodeError,
    Header,
    Message,
    Sequencer,
    Vec3,
    pack,
    unpack,
)
from bus_schemas.messages import (
    ALL_MESSAGES,
    AgentMode,
    AgentReport,
    AgentStatus,
    Command,
    DroneState,
    EStop,
    FormationMetrics,
    LinkReport,
    Mode,
    ModeRequest,
    PlanBroadcast,
    RunControl,
    SimClock,
)

__all__ = [
    "ALL_MESSAGES",
    "MAX_ARRAY_SAMPLES",
    "MAX_PAYLOAD_BYTES",
    "SCHEMA_VERSION",
    "AgentMode",
    "AgentReport",
    "AgentStatus",
    "Command",
    "DecodeError",
    "DroneState",
    "EStop",
    "FormationMetrics",
    "Header",
    "LinkReport",
    "Message",
    "Mode",
    "ModeRequest",
    "PlanBroadcast",
    "RunControl",
    "Sequencer",
    "SimClock",
    "Vec3",
    "keys",
    "pack",
    "unpack",
]
