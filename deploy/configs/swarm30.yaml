# 30 UAVs in a grid on a circle, each agent coupled to its 6 nearest formation neighbours,
# NMPC at its defaults (GN-RTI, N = 16, dt = 50 ms). One host, lockstep, ideal links.
#   swarmrt run deploy/configs/swarm30.yaml
# 32 processes on one host (each zenoh session ~30 MB); lockstep keeps the results independent of
# how fast the machine is, only the wall time grows.
swarm: swarm30
clock: lockstep
duration_s: 30.0
seed: 0
scenario:
  name: grid-circle
  params: {n_uav: 30}
agent:
  max_neighbours: 6
