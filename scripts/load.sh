#!/usr/bin/env bash
# Load test: 20 concurrent clients posting the square plan for DURATION seconds against a
# local service (started here with TANDEM_* settings). Prints wrk's requests/s, latency
# percentiles and non-2xx count. Needs wrk (Debian: apt-get install wrk).
# Usage: scripts/load.sh   (CLIENTS=20 DURATION=30 TANDEM_WORKERS=2 ... to change)
set -euo pipefail
cd "$(dirname "$0")/.."
clients="${CLIENTS:-20}"
duration="${DURATION:-30}"
export TANDEM_PORT="${TANDEM_PORT:-18080}" TANDEM_WORKERS="${TANDEM_WORKERS:-2}"
export TANDEM_QUEUE_SIZE="${TANDEM_QUEUE_SIZE:-32}" TANDEM_LOG_LEVEL="${TANDEM_LOG_LEVEL:-warning}"
command -v wrk >/dev/null || { echo "wrk is not installed (apt-get install wrk)"; exit 1; }
python="${PYTHON:-.venv/bin/python}"
"$python" -m service > /tmp/tandem-load-server.log 2>&1 &
server=$!
trap 'kill $server 2>/dev/null || true; wait $server 2>/dev/null || true' EXIT
for _ in $(seq 1 120); do
  curl -sf "http://127.0.0.1:$TANDEM_PORT/readyz" >/dev/null && break
  sleep 0.5
done
echo "service: $TANDEM_WORKERS workers, queue $TANDEM_QUEUE_SIZE; $clients clients for ${duration}s"
wrk -t2 -c"$clients" -d"${duration}s" --timeout 60s --latency -s scripts/plan.lua \
  "http://127.0.0.1:$TANDEM_PORT/v1/plan" -- examples/square_two_ur5.json
curl -s "http://127.0.0.1:$TANDEM_PORT/metrics" | grep -E '^tandem_(requests_total|rejections_total)' || true
