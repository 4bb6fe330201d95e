# Per-drone table of the lab swarm (deploy/configs/lab_wifi.yaml: 3 UAVs, ids 0..2).
# Read by humans (and, if you like, an ansible inventory) -- NOT by the runtime: no swarmrt process
# opens this file. What the runtime uses is the agent's --id (the systemd instance name) and the run
# config; initial poses come from the scenario (the sim places UAV i at its formation slot at t = 0).
# mavlink: placeholder for the MAVLink vehicle backend, which does not exist yet (the autopilot as
# seen from the companion computer; the same local address on every drone).
ground_station: {hostname: gs-01, ip: 192.168.1.10, runs: [router, sim, supervisor]}
drones:
  - id: 0
    hostname: uav-00
    pose: "triangle slot 0; the sim starts it at (2.50, 0.69, 1.5) m ENU"
    mavlink: udp:127.0.0.1:14540
  - id: 1
    hostname: uav-01
    pose: "triangle slot 1; sim start (1.90, -0.35, 1.5) m ENU"
    mavlink: udp:127.0.0.1:14540
  - id: 2
    hostname: uav-02
    pose: "triangle slot 2; sim start (3.10, -0.35, 1.5) m ENU"
    mavlink: udp:127.0.0.1:14540
