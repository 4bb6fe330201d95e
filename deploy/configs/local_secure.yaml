# One host, secure: every process (sim, 3 agents, supervisor) is a zenoh *client* of one router over mTLS
# (tls/127.0.0.1:7448), and the router enforces the access-control list generated from this config
# (`swarmrt deploy acl deploy/configs/local_secure.yaml` prints it). Identities are certificates from
# security.pki_dir, made (CA + every identity) when the folder is empty or missing:
#   swarmrt run deploy/configs/local_secure.yaml --set security.pki_dir=/tmp/swarm-pki
# metrics.json then has security: {tls, acl, refused_links, denied_messages, src_mismatch_dropped}.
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
  default: {delay_ms: 0.0, jitter_ms: 0.0, loss: 0.0}
bus:
  zenoh_config: null  # the launcher writes one client config per process in <run>/zenoh/
security:
  enabled: true
  pki_dir: null                      # null: <run folder>/pki; --set security.pki_dir=DIR to keep one PKI
  router_listen: tls/127.0.0.1:7448  # the only listener; --set security.router_listen=tls/127.0.0.1:PORT
  count_denied: true                 # count ACL denials from the router's trace log (metrics.json)
