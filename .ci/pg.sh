# Sourced by .ci/run: make a local PostgreSQL server available to the storage tests.
#
# Installs Debian's PostgreSQL when it is missing (apt-get, as root, no prompts), starts a
# private cluster in $GLASSRECON_PG_DIR (default /tmp/glassrecon-pg) listening on
# 127.0.0.1:$GLASSRECON_PG_PORT (default 55432) only, creates the database glassrecon_test
# and exports GLASSRECON_TEST_PG_URL. Idempotent: a cluster that is already running is
# reused. Runs the server as the "postgres" user when invoked as root. When PostgreSQL
# cannot be provided, it says so and leaves the variable unset (those tests then skip).

_gr_pg_main() {
  local dir="${GLASSRECON_PG_DIR:-/tmp/glassrecon-pg}"
  local port="${GLASSRECON_PG_PORT:-55432}"
  local db="glassrecon_test"
  local bindir="" as=()

  _gr_pg_bindir() {
    local d
    d="$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1 || true)"
    if [ -n "$d" ] && [ -x "$d/initdb" ]; then echo "$d"; return 0; fi
    if command -v initdb >/dev/null 2>&1; then dirname "$(command -v initdb)"; return 0; fi
    return 1
  }

  bindir="$(_gr_pg_bindir || true)"
  if [ -z "$bindir" ]; then
    if [ "$(id -u)" -ne 0 ] || ! command -v apt-get >/dev/null 2>&1; then
      echo "[pg.sh] PostgreSQL is not installed and cannot be installed here (needs root + apt-get); PostgreSQL tests will be skipped" >&2
      return 0
    fi
    echo "[pg.sh] installing PostgreSQL (apt-get)" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq </dev/null >&2
    apt-get install -y -qq --no-install-recommends postgresql </dev/null >&2
    bindir="$(_gr_pg_bindir || true)"
    if [ -z "$bindir" ]; then
      echo "[pg.sh] PostgreSQL installed but initdb not found; PostgreSQL tests will be skipped" >&2
      return 0
    fi
  fi

  if [ "$(id -u)" -eq 0 ]; then
    if ! id postgres >/dev/null 2>&1; then
      echo "[pg.sh] running as root but there is no 'postgres' user; PostgreSQL tests will be skipped" >&2
      return 0
    fi
    as=(runuser -u postgres --)
  fi

  mkdir -p "$dir"
  [ "$(id -u)" -eq 0 ] && chown postgres: "$dir"
  chmod 700 "$dir"
  local data="$dir/data" pwfile="$dir/password" sock="$dir/socket"
  if [ ! -s "$pwfile" ]; then
    (umask 077; head -c 18 /dev/urandom | base64 | tr -d '/+=\n' > "$pwfile")
    [ "$(id -u)" -eq 0 ] && chown postgres: "$pwfile"
  fi
  local password
  password="$(cat "$pwfile")"

  if [ ! -s "$data/PG_VERSION" ]; then
    echo "[pg.sh] creating a PostgreSQL cluster in $data" >&2
    "${as[@]}" "$bindir/initdb" -D "$data" -U postgres -E UTF8 --no-sync \
      --auth-local=trust --auth-host=scram-sha-256 --pwfile="$pwfile" </dev/null >"$dir/initdb.log" 2>&1 \
      || { echo "[pg.sh] initdb failed (see $dir/initdb.log); PostgreSQL tests will be skipped" >&2; return 0; }
  fi
  "${as[@]}" mkdir -p "$sock"

  if ! "${as[@]}" "$bindir/pg_ctl" -D "$data" status >/dev/null 2>&1; then
    echo "[pg.sh] starting PostgreSQL on 127.0.0.1:$port" >&2
    "${as[@]}" "$bindir/pg_ctl" -D "$data" -l "$dir/server.log" -w -t 60 start \
      -o "-c listen_addresses=127.0.0.1 -c port=$port -c unix_socket_directories=$sock -c fsync=off -c max_connections=200" \
      </dev/null >&2 \
      || { echo "[pg.sh] PostgreSQL did not start (see $dir/server.log); PostgreSQL tests will be skipped" >&2; return 0; }
  fi

  local psql=("${as[@]}" "$bindir/psql" -h "$sock" -p "$port" -U postgres -d postgres -qtA)
  if [ "$("${psql[@]}" -c "SELECT 1 FROM pg_database WHERE datname = '$db'" </dev/null)" != "1" ]; then
    "${psql[@]}" -c "CREATE DATABASE $db" </dev/null >&2
  fi
  export GLASSRECON_TEST_PG_URL="postgresql+psycopg://postgres:${password}@127.0.0.1:${port}/${db}"
  echo "[pg.sh] PostgreSQL ready: postgresql+psycopg://postgres:***@127.0.0.1:${port}/${db}" >&2
}

_gr_pg_main
unset -f _gr_pg_main _gr_pg_bindir
