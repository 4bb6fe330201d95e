# One host, no faults: sim + 3 agents + supervisor as OS processes over zenoh on loopback, lockstep.
# The reference run to compare every faulty or realtime config against.
#   swarmrt run deploy/configs/local_sim.yaml
swarm: local
clock: lockstep
duration_s: 30.0
seed: 0
scenario:
  name: triangle-circle
  params: {d_ref: 1.5, speed: 2.0, radius: 6.0, altitude: 2.0}
nmpc:
  horizon: 16
  d_min: 0.5
links:
  default: {delay_ms: 0.0, jitter_ms: 0.0, loss: 0.0}   # ideal links (identity: nothing emulated)
bus:
  base_port: 0        # 0: the launcher picks free loopback ports
  zenoh_config: null  # no JSON5: peers on tcp/127.0.0.1, multicast scouting off
