#!/usr/bin/env bash
# Refresh service/apidocs/ (what /docs serves, so it works offline) from the pinned npm
# package swagger-ui-dist. Needs npm and the registry; the service and its tests need neither
# (the files are committed).
set -euo pipefail
version=5.35.0
target="$(cd "$(dirname "$0")/../service/apidocs" && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"
npm pack "swagger-ui-dist@$version" >/dev/null
tar xzf "swagger-ui-dist-$version.tgz"
cp package/swagger-ui-bundle.js package/swagger-ui.css package/favicon-32x32.png "$target/"
cp package/LICENSE "$target/licenses/swagger-ui-dist.LICENSE"
cp package/NOTICE "$target/licenses/swagger-ui-dist.NOTICE"
cp package/swagger-ui-bundle.js.LICENSE.txt "$target/licenses/"
echo "swagger-ui-dist $version in $target"
