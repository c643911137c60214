#!/usr/bin/env bash
# The PostgreSQL server the job store's tests start (tests/postgres.py): prints the directory
# holding its `postgres` and `initdb`: TANDEM_POSTGRES_BIN, else `pg_config --bindir`, else the
# newest /usr/lib/postgresql/*/bin (Debian's layout, where pg_config may be the client's only);
# as root on Debian/Ubuntu, Debian's package is installed when there is none. Fails saying how
# to get one (the tests never skip for want of a server).
set -euo pipefail
is_server() { [ -n "$1" ] && [ -x "$1/postgres" ] && [ -x "$1/initdb" ]; }
find_one() {
  if [ -n "${TANDEM_POSTGRES_BIN:-}" ]; then
    if is_server "$TANDEM_POSTGRES_BIN"; then echo "$TANDEM_POSTGRES_BIN"; return 0; fi
    echo "TANDEM_POSTGRES_BIN=$TANDEM_POSTGRES_BIN has no postgres and initdb" >&2
    return 1
  fi
  if command -v pg_config >/dev/null; then
    dir="$(pg_config --bindir 2>/dev/null || true)"
    if is_server "$dir"; then echo "$dir"; return 0; fi
  fi
  newest="$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1 || true)"
  if is_server "$newest"; then echo "$newest"; return 0; fi
  return 1
}
if find_one; then exit 0; fi
if [ -z "${TANDEM_POSTGRES_BIN:-}" ] && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  echo "installing Debian's postgresql for the job store's tests (apt-get)" >&2
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y --no-install-recommends postgresql >&2 \
    || { apt-get update >&2 && apt-get install -y --no-install-recommends postgresql >&2; }
  if find_one; then exit 0; fi
fi
echo "no PostgreSQL server for the job store's tests: install it (Debian/Ubuntu: apt-get install" \
  "postgresql; macOS: brew install postgresql@15) or set TANDEM_POSTGRES_BIN to the directory" \
  "holding its postgres and initdb" >&2
exit 1
