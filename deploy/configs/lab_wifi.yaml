# Lab over Wi-Fi: ground station (router + sim + supervisor) and one companion computer per agent,
# realtime clock (the sim steps on the wall clock at 1/nmpc.dt = 20 Hz). See deploy/README.md.
#
# links: seeded delay/jitter/loss emulated by each receiving agent on top of the real network (the
# emulated delay is counted from the plan's send stamp, so total latency = max(real, emulated)).
# These values are a typical lab Wi-Fi; with real radios in the loop you may set them to 0
# (--set links.default.delay_ms=0 --set links.default.jitter_ms=0 --set links.default.loss=0).
#
# bus.zenoh_config is handed as-is to zenoh.Config.from_file by every process that loads this file
# (agents, sim, supervisor) unless it is given --zenoh-config, which wins. A relative path would be
# resolved against each process's *working directory* (not against this YAML's folder), so use an
# absolute path; the systemd units install the files under /etc/swarmrt/.
# On one host without the router:  swarmrt run deploy/configs/lab_wifi.yaml --set bus.zenoh_config=
swarm: lab
clock: realtime
duration_s: 60.0
seed: 0
scenario:
  name: triangle-circle            # slow indoor circle: 1 m/s on a 2.5 m radius, 1.5 m up
  params: {d_ref: 1.2, speed: 1.0, radius: 2.5, altitude: 1.5}
nmpc:
  horizon: 16
  d_min: 0.5
sim:
  startup_timeout_s: 120.0         # companion computers boot and connect at their own pace
agent:
  plan_wait_s: 0.5
links:
  default: {delay_ms: 5.0, jitter_ms: 3.0, jitter_dist: uniform, loss: 0.01}
bus:
  zenoh_config: /etc/swarmrt/drone.json5
