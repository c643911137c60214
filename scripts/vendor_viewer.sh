#!/usr/bin/env bash
# Rebuild service/viewer/vendor/tandem-three.js from the pinned npm packages (package.json and
# package-lock.json beside it): three.js, its loaders and controls, and urdf-loader, bundled by
# esbuild into one minified classic script. Needs node and npm and the registry; the service
# and its tests need neither (the bundle is committed).
set -euo pipefail
vendor="$(cd "$(dirname "$0")/../service/viewer/vendor" && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cp "$vendor/package.json" "$vendor/package-lock.json" "$vendor/entry.js" "$work/"
cd "$work"
npm ci --no-audit --no-fund >/dev/null
./node_modules/.bin/esbuild entry.js --bundle --minify --format=iife --target=es2020 \
  --legal-comments=eof --outfile="$vendor/tandem-three.js"
cp node_modules/three/LICENSE "$vendor/licenses/three.LICENSE"
echo "wrote $vendor/tandem-three.js ($(wc -c < "$vendor/tandem-three.js") bytes)"
