#!/usr/bin/env bash
# Build a local Debian bookworm base image (Python 3.11) with debootstrap and `docker import`,
# for machines where no image registry is reachable. Usage: scripts/make_base_image.sh [TAG]
set -euo pipefail
tag="${1:-tandem-base:bookworm}"
mirror="${DEBIAN_MIRROR:-http://deb.debian.org/debian}"
if docker image inspect "$tag" >/dev/null 2>&1; then
  echo "base image $tag exists"; exit 0
fi
root="$(mktemp -d /tmp/tandem-rootfs.XXXXXX)"
trap 'rm -rf "$root"' EXIT
debootstrap --variant=minbase --include=python3,python3-venv,ca-certificates,libgomp1 bookworm "$root" "$mirror"
rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
tar -C "$root" -c . | docker import --change 'CMD ["/bin/bash"]' - "$tag"
echo "built base image $tag"
