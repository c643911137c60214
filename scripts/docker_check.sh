#!/usr/bin/env bash
# Build the service image and check that it answers /healthz and a real /v1/plan.
# Usage: scripts/docker_check.sh   (BASE_IMAGE=... to pick the base; default: a local
# debootstrap base when no registry is reachable, else python:3.11-slim)
set -euo pipefail
cd "$(dirname "$0")/.."
image="${IMAGE:-tandem:check}"
port="${PORT:-18000}"
if [ -z "${BASE_IMAGE:-}" ]; then
  if docker pull -q python:3.11-slim >/dev/null 2>&1; then BASE_IMAGE=python:3.11-slim
  else scripts/make_base_image.sh tandem-base:bookworm; BASE_IMAGE=tandem-base:bookworm; fi
fi
# pip inside the build trusts what the host trusts (a TLS-intercepting proxy's CA, say).
host_ca="${HOST_CA:-/etc/ssl/certs/ca-certificates.crt}"
[ -f "$host_ca" ] && cp "$host_ca" docker/ca/host.crt
trap 'rm -f docker/ca/host.crt' EXIT
echo "building $image on $BASE_IMAGE"
docker build --network host --build-arg BASE_IMAGE="$BASE_IMAGE" -t "$image" .
name="tandem-check-$$"
docker run -d --rm --name "$name" -p "$port:8000" "$image" >/dev/null
trap 'docker stop "$name" >/dev/null 2>&1 || true; rm -f docker/ca/host.crt' EXIT
for _ in $(seq 1 60); do
  curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && break
  sleep 1
done
curl -sf "http://127.0.0.1:$port/healthz"; echo
status=$(curl -sf -X POST "http://127.0.0.1:$port/v1/plan" -H 'content-type: application/json' \
  -d @examples/square_two_ur5.json | python3 -c 'import json,sys; t=json.load(sys.stdin); print(t["status"], len(t["points"]), "points")')
echo "plan: $status"
case "$status" in succeeded*) ;; *) echo "plan did not succeed"; exit 1;; esac
user=$(docker exec "$name" id -u)
[ "$user" != "0" ] || { echo "container runs as root"; exit 1; }
health=starting
for _ in $(seq 1 60); do
  health=$(docker inspect --format '{{.State.Health.Status}}' "$name")
  [ "$health" = "starting" ] || break
  sleep 1
done
echo "container user id $user, HEALTHCHECK: $health"
[ "$health" = "healthy" ] || { echo "container is not healthy"; exit 1; }
echo "docker check passed"
