#!/usr/bin/env bash
# Build the service image and check what the image promises (issue 11):
#   - it answers /healthz and every example's /v1/plan on a read-only root
#     (docker run --read-only --tmpfs /tmp --cap-drop ALL), ready within 15 s;
#   - the step kernels load from the cache compiled at build (no compile at start);
#   - a numeric non-root USER (10001), an exec-form HEALTHCHECK that turns healthy;
#   - no CA bundle from the build in any layer of the image;
#   - every log line, uvicorn's included, is JSON.
# Usage: scripts/docker_check.sh   (BASE_IMAGE=... to pick the base; default: a local
# debootstrap base when no registry is reachable, else python:3.11-slim)
set -euo pipefail
cd "$(dirname "$0")/.."
image="${IMAGE:-tandem:check}"
port="${PORT:-18000}"
fail() { echo "FAIL: $*"; exit 1; }
if [ -z "${BASE_IMAGE:-}" ]; then
  if docker pull -q python:3.11-slim >/dev/null 2>&1; then BASE_IMAGE=python:3.11-slim
  else scripts/make_base_image.sh tandem-base:bookworm; BASE_IMAGE=tandem-base:bookworm; fi
fi
# pip inside the build trusts what the host trusts (a TLS-intercepting proxy's CA, say); the
# bundle is used in the build stage only, which the image does not keep.
host_ca="${HOST_CA:-/etc/ssl/certs/ca-certificates.crt}"
[ -f "$host_ca" ] && cp "$host_ca" docker/ca/host.crt
name="tandem-check-$$"
trap 'docker rm -f "$name" >/dev/null 2>&1 || true; rm -f docker/ca/host.crt' EXIT
echo "building $image on $BASE_IMAGE"
docker build --network host --build-arg BASE_IMAGE="$BASE_IMAGE" -t "$image" .

echo "== no build CA in any layer"
layers="$(mktemp -d)"
docker save "$image" | tar -x -C "$layers"
[ -n "$(find "$layers" -name '*.tar' | head -1)" ] || fail "no layers found in docker save's output"
for layer in $(find "$layers" -name '*.tar' -o -name 'layer.tar' | sort -u); do
  if tar -tf "$layer" 2>/dev/null | grep -qE '(^|/)tmp/ca/|host\.crt$'; then rm -rf "$layers"; fail "a layer holds the build CA ($layer)"; fi
done
rm -rf "$layers"

echo "== numeric user, exec-form HEALTHCHECK"
user=$(docker inspect --format '{{.Config.User}}' "$image")
[[ "$user" =~ ^10001(:10001)?$ ]] || fail "USER is '$user', not 10001"
check=$(docker inspect --format '{{index .Config.Healthcheck.Test 0}}' "$image")
[ "$check" = "CMD" ] || fail "HEALTHCHECK is '$check', not exec form (CMD)"

echo "== read-only root, tmpfs /tmp, no capabilities"
started=$(date +%s.%N)
docker run -d --name "$name" --read-only --tmpfs /tmp --cap-drop ALL --security-opt no-new-privileges \
  -p "127.0.0.1:$port:8000" "$image" >/dev/null
ready=""
for _ in $(seq 1 150); do
  if curl -sf "http://127.0.0.1:$port/readyz" >/dev/null; then ready=$(date +%s.%N); break; fi
  [ "$(docker inspect --format '{{.State.Running}}' "$name")" = "true" ] || { docker logs "$name"; fail "the container exited"; }
  sleep 0.1
done
[ -n "$ready" ] || { docker logs "$name"; fail "not ready within 15 s"; }
seconds=$(python3 -c "print(f'{$ready - $started:.1f}')")
echo "ready after $seconds s"
python3 -c "import sys; sys.exit($ready - $started > 15)" || fail "ready after $seconds s (limit 15 s)"
# Every plan example (each task type): a kernel compiled at request time would fail on the
# read-only cache.
for example in examples/square_two_ur5.json examples/screw_nut_bolt.json examples/reversal_then_mate.json examples/fixture_two_ur5.json examples/nut_bolt_parts.json examples/folded_arm_two_ur5.json examples/carry_box_two_ur5.json; do
  status=$(curl -sf -X POST "http://127.0.0.1:$port/v1/plan" -H 'content-type: application/json' \
    -d @"$example" | python3 -c 'import json,sys; t=json.load(sys.stdin); print(t["status"], len(t["points"]), "points")') || status="error"
  echo "plan $(basename "$example"): $status"
  case "$status" in succeeded*) ;; *) docker logs "$name" | tail -5; fail "plan $example did not succeed";; esac
done
# The viewer: its page, its vendored bundle, a catalog mesh, and a scene of the carry (built
# in the kinematics pool, on the image's read-only cache).
for path in /viewer /viewer/assets/tandem-three.js /viewer/assets/viewer.js \
    /viewer/meshes/example-robot-data/robots/ur_description/meshes/ur5/collision/base.stl; do
  curl -sf -o /dev/null "http://127.0.0.1:$port$path" || fail "GET $path"
done
curl -sf -X POST "http://127.0.0.1:$port/v1/plan" -H 'content-type: application/json' \
  -d @examples/carry_box_two_ur5.json > /tmp/tandem-carry.json || fail "plan the carry"
python3 -c 'import json; print(json.dumps({"request": json.load(open("examples/carry_box_two_ur5.json")), "trajectory": json.load(open("/tmp/tandem-carry.json"))}))' \
  | curl -sf -X POST "http://127.0.0.1:$port/v1/scene" -H 'content-type: application/json' -d @- \
  | python3 -c 'import json,sys; s=json.load(sys.stdin); print("scene:", [c["kind"] for c in s["closest"]], len(s["robots"]), "robots")' \
  || fail "POST /v1/scene"
[ "$(docker exec "$name" id -u)" = "10001" ] || fail "the process does not run as 10001"
docker exec "$name" sh -c 'touch /opt/x' 2>/dev/null && fail "the root filesystem is writable"

echo "== HEALTHCHECK"
health=starting
for _ in $(seq 1 60); do
  health=$(docker inspect --format '{{.State.Health.Status}}' "$name")
  [ "$health" = "starting" ] || break
  sleep 1
done
[ "$health" = "healthy" ] || fail "container is $health"

echo "== JSON logs"
docker logs "$name" > /tmp/tandem-check-logs.txt 2>&1
python3 - /tmp/tandem-check-logs.txt <<'PY' || fail "a log line is not JSON"
import json, sys
lines = [line for line in open(sys.argv[1]) if line.strip()]
loggers = {json.loads(line)["logger"] for line in lines}
assert "uvicorn.error" in loggers and "tandem.access" in loggers, loggers
print(f"{len(lines)} lines, all JSON, from {sorted(loggers)}")
PY
echo "docker check passed (ready in $seconds s, user $user, HEALTHCHECK $health)"
