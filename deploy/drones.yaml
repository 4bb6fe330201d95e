# Per-drone overlay of the lab swarm (deploy/configs/lab_wifi.yaml: 3 UAVs, ids 0..2), read by the runtime:
#   swarmrt agent --id 1 --config /etc/swarmrt/lab_wifi.yaml --drone-file /etc/swarmrt/drones.yaml
# (swarmrt/config/drones.py; unknown keys are errors that name the key). Only what differs per drone is here:
# the run config is one file, the same everywhere, and its fingerprint is checked before take-off.
# connect: the ground-station router (mTLS with ca/cert/key, defaults in pki_dir: ca.pem, uav-NN.pem/.key).
# mavlink / origin: the autopilot link and its LOCAL_NED origin in world ENU [m], used with
# vehicle.backend: mavlink (the bus sim ignores them). Replace 192.168.1.10 by the ground station's IP.
swarm: lab
pki_dir: /etc/swarmrt/pki
ground_station: {hostname: gs-01, ip: 192.168.1.10, runs: [router, sim, supervisor], router_listen: tls/0.0.0.0:7448}
drones:
  - id: 0
    hostname: uav-00
    connect: tls/192.168.1.10:7448
    mavlink: /dev/ttyACM0,921600
    origin: [2.50, 0.69, 0.0]
    notes: "triangle slot 0; starts at (2.50, 0.69, 1.5) m ENU"
  - id: 1
    hostname: uav-01
    connect: tls/192.168.1.10:7448
    mavlink: /dev/ttyACM0,921600
    origin: [1.90, -0.35, 0.0]
    notes: "triangle slot 1; starts at (1.90, -0.35, 1.5) m ENU"
  - id: 2
    hostname: uav-02
    connect: tls/192.168.1.10:7448
    mavlink: /dev/ttyACM0,921600
    origin: [3.10, -0.35, 0.0]
    notes: "triangle slot 2; starts at (3.10, -0.35, 1.5) m ENU"
