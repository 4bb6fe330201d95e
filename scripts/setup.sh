#!/usr/bin/env bash
# Creates .venv (if absent) and installs swarmrt with the given extras. The CPU torch build is installed
# first when the ml extra is requested, so pip never pulls a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
# tests/integration/test_netns_drop.py needs nft (it skips without): as root, install nftables if it is missing
if [ "$(id -u)" = 0 ] && ! command -v nft >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1; then
  { DEBIAN_FRONTEND=noninteractive apt-get install -y -q nftables >/dev/null 2>&1 \
    || { apt-get update -qq >/dev/null 2>&1 && DEBIAN_FRONTEND=noninteractive apt-get install -y -q nftables >/dev/null 2>&1; }; } \
    || echo "setup: could not install nftables (apt-get failed); the network-namespace fault test will skip" || true
fi
# tests/integration/test_report_html.py loads the HTML report in headless Chromium (it skips without)
if [ "$(id -u)" = 0 ] && ! command -v chromium >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1; then
  { DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium >/dev/null 2>&1 \
    || { apt-get update -qq >/dev/null 2>&1 && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium >/dev/null 2>&1; }; } \
    || echo "setup: could not install chromium (apt-get failed); the HTML report browser test will skip" || true
fi
extras="${1:-}"
if [ ! -x .venv/bin/python ]; then python3 -m venv .venv; fi
. .venv/bin/activate
python -m pip install -q --disable-pip-version-check --upgrade pip >/dev/null 2>&1 || true
if [[ ",$extras," == *",ml,"* ]]; then python -m pip install -q "torch==2.13.0"; fi
if [ -n "$extras" ]; then python -m pip install -q -e ".[$extras]"; else python -m pip install -q -e .; fi
# MAVProxy as a MAVLink router (tests/integration/test_mavlink_peers.py): --no-deps, beside pymavlink and the
# dev/mavlink extras' defusedxml + pyserial; its declared set (wx, opencv, vtk, matplotlib...) is ~900 MB.
# (pip check then lists MAVProxy's GUI dependencies as missing: expected.)
if [[ ",$extras," == *",dev,"* || ",$extras," == *",mavlink,"* ]]; then
  python -m pip install -q --no-deps "MAVProxy==1.8.75"
fi
