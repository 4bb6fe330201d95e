# The default demo: 3-UAV triangle (d_ref 1.5 m) on a slow circle, 30 s of sim time in lockstep, DM-NMPC,
# 10 % loss and 50 ms delay on every UAV->UAV plan link.
swarm: demo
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
  default: {delay_ms: 50.0, loss: 0.10}
# DM-NMPC: every agent compensates the diffusion model's residual forecast (shipped checkpoint); without
# torch or the checkpoint the demo says so and flies nominal DNMPC.
agent:
  residual: diffusion
  residual_fallback: true
