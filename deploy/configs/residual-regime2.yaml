# The second-round residual regime (docs/RESIDUAL.md, "Second-round simulator regime") on the crossing-layers
# downwash scenario: two layers 0.5 m apart, the lower shuttling under the upper at up to 3 m/s (a pass every
# 1.57 s), with sensor noise (5 mm, 0.02 m/s) and a 1-tick estimator delay, a 25-35 ms actuator lag,
# quadratic and rotor drag, a sheared wind field with a building wake, and a wake that rises and fades.
#   swarmrt run deploy/configs/residual-regime2.yaml
#   swarmrt run deploy/configs/residual-regime2.yaml --set sim.disturbances.sensor.delay_ticks=0
# Today's environment instead (the negative control): --set sim.disturbances.preset=moderate
swarm: regime2
clock: lockstep
duration_s: 20.0
seed: 0
scenario:
  name: downwash-cross
  params: {dz: 0.5, speed: 3.0, amplitude: 1.5, duration: 20.0}
nmpc:
  horizon: 16
  d_min: 0.3          # below dz - sep_margin: the layers may pass over each other
sim:
  disturbances: {preset: regime2}
agent:
  residual: hold
links:
  default: {delay_ms: 0.0, jitter_ms: 0.0, loss: 0.0}
