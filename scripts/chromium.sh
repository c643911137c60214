#!/usr/bin/env bash
# The Chromium the viewer's browser test drives: TANDEM_CHROMIUM, or one on PATH; as root on
# Debian/Ubuntu, Debian's package is installed when there is none. Prints its path, or fails
# saying how to get one (the test never skips for want of a browser).
set -euo pipefail
find_one() {
  for candidate in "${TANDEM_CHROMIUM:-}" chromium chromium-browser google-chrome; do
    [ -n "$candidate" ] || continue
    path="$(command -v "$candidate" 2>/dev/null || true)"
    if [ -n "$path" ] && [ -x "$path" ]; then echo "$path"; return 0; fi
  done
  return 1
}
if find_one; then exit 0; fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  echo "installing Debian's chromium for the browser test (apt-get)" >&2
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y --no-install-recommends chromium >&2 \
    || { apt-get update >&2 && apt-get install -y --no-install-recommends chromium >&2; }
  if find_one; then exit 0; fi
fi
echo "no Chromium for the viewer's browser test: install it (Debian/Ubuntu: apt-get install" \
  "chromium; macOS: brew install --cask chromium) or set TANDEM_CHROMIUM=/path/to/chromium" >&2
exit 1
