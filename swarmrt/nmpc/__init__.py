"""Local DNMPC of one UAV: config, problem construction, solvers and the per-tick controller."""

from swarmrt.nmpc.config import NmpcConfig, NmpcWeights
from swarmrt.nmpc.controller import NmpcController, NmpcResult

__all__ = ["NmpcConfig", "NmpcWeights", "NmpcController", "NmpcResult"]
