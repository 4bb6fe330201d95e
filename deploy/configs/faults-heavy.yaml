# Heavy link faults: 20 % Bernoulli loss and 100 ms delay on every UAV->UAV plan link.
# swarmrt run deploy/configs/faults-heavy.yaml
swarm: faults-heavy
clock: lockstep
duration_s: 30.0
seed: 1
scenario:
  name: triangle-circle
  params: {d_ref: 1.5, speed: 2.0, radius: 6.0, altitude: 2.0}
nmpc:
  horizon: 16
  d_min: 0.5
links:
  default: {delay_ms: 100.0, loss: 0.20}
