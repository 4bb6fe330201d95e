# The tight-d_min stacking scenario in the second-round regime: a column of 3 UAVs 0.6 m apart (0.05 m above
# nmpc.d_min + sep_margin) on a 6 m circle, the middle one leaving and re-entering the column at up to 2 m/s,
# so the wake on the one below switches on and off. Separation violations: min pair distance < nmpc.d_min.
#   swarmrt run deploy/configs/residual-stack-tight.yaml
swarm: stacktight
clock: lockstep
duration_s: 20.0
seed: 0
scenario:
  name: stack-tight
  params: {n_uav: 3, dz: 0.6, amplitude: 0.8, speed: 2.0, duration: 20.0}
nmpc:
  horizon: 16
  d_min: 0.5
sim:
  disturbances: {preset: regime2}
agent:
  residual: hold
links:
  default: {delay_ms: 0.0, jitter_ms: 0.0, loss: 0.0}
