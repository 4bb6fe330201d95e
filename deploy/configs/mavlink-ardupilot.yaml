# The demo's scenario (3 UAVs, triangle d_ref 1.5 m on a slow circle, 10 % loss and 50 ms delay on the
# plan links) with MAVLink vehicles, ArduPilot GUIDED (vehicle.flavour: ardupilot). Realtime: autopilots run on the wall clock.
#
# The simulator alone as 3 MAVLink autopilots on the ground, disarmed (UAV i sends to 127.0.0.1:14540+i from
# 127.0.0.1:14580+i, system id i+1), until SIGINT / SIGTERM:
#   swarmrt sim --config deploy/configs/mavlink-ardupilot.yaml --standalone
#   MAVProxy (ground station):    mavproxy.py --master udpin:127.0.0.1:14540 -- mode GUIDED, arm throttle, takeoff 3
# Flying the run: agents take off to the start over MAVLink, then fly the formation (plans over zenoh):
#   swarmrt run deploy/configs/mavlink-ardupilot.yaml
# See docs/MAVLINK.md.
swarm: mavlink_ardupilot
clock: realtime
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
vehicle:
  backend: mavlink
  flavour: ardupilot
  remote_base: 14540      # UAV i's autopilot sends to 127.0.0.1:(14540 + i), as PX4 SITL's offboard port
  bind_base: 14580        # ... from 127.0.0.1:(14580 + i)
  sysid_base: 1
  url: "udpin:127.0.0.1:{port}"   # the agent's side; {port} = remote_base + i
  rate_hz: 50.0           # LOCAL_POSITION_NED asked for by the agent
  prestream_s: 1.0        # setpoints streamed before OFFBOARD (PX4 rejects it without a recent one)
  origins: null           # LOCAL_NED origins in world ENU; null: each UAV's start xy on the ground
  guid_timeout_s: 0.5     # GUID_TIMEOUT written before take-off: a dead agent's last velocity target is flown 0.5 s, not 3 s
