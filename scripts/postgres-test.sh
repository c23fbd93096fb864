#!/usr/bin/env bash
# The test suite against a real PostgreSQL server: a throwaway cluster on 127.0.0.1.
#
#   scripts/postgres-test.sh [pytest arguments]      (make test-postgres runs it with none)
#
# Installs Debian's postgresql when its server binaries are missing, starts a cluster on a free
# loopback port in a temporary folder, creates a role that may create databases (each test
# server gets a fresh database of its own, see tests/database.py), runs the suite with
# COACHABLE_TEST_DATABASE_URL set, and stops and removes the cluster on exit.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-.venv/bin/python}
SUDO=$([ "$(id -u)" = 0 ] || echo sudo)

server_bin() {
	# Debian keeps the server's programs (initdb, pg_ctl) out of PATH, one folder per version.
	ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1
}

BIN=$(server_bin)
if [ -z "$BIN" ] || [ ! -x "$BIN/initdb" ]; then
	echo "postgres-test: installing Debian's postgresql" >&2
	$SUDO apt-get update -qq
	$SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql >/dev/null
	BIN=$(server_bin)
fi

# PostgreSQL refuses to run as root: root runs the cluster as the package's postgres user.
if [ "$(id -u)" = 0 ]; then
	as_owner() { runuser -u postgres -- "$@"; }
else
	as_owner() { "$@"; }
fi

# As root, under /tmp: the postgres user must be able to reach the folder.
BASE=$([ "$(id -u)" = 0 ] && echo /tmp || echo "${TMPDIR:-/tmp}")
WORK=$(mktemp -d "$BASE/coachable-pg.XXXXXX")
DATA="$WORK/data"
stop_cluster() {
	status=$?
	if [ -f "$DATA/postmaster.pid" ]; then
		as_owner "$BIN/pg_ctl" -D "$DATA" -m fast -w stop >/dev/null 2>&1 || true
	fi
	rm -rf "$WORK"
	exit "$status"
}
trap stop_cluster EXIT
trap 'exit 130' INT TERM
[ "$(id -u)" = 0 ] && chown postgres "$WORK"

PORT=$("$PYTHON" -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
PASSWORD=$("$PYTHON" -c 'import secrets; print(secrets.token_hex(16))')

# The superuser connects over the cluster's own socket only; everything else over TCP with
# a password. fsync is off: the cluster is thrown away, a crash loses nothing of value.
as_owner "$BIN/initdb" -D "$DATA" -U postgres -E UTF8 --locale=C \
	--auth-local=trust --auth-host=scram-sha-256 >"$WORK/initdb.log"
as_owner "$BIN/pg_ctl" -D "$DATA" -l "$WORK/server.log" -w -t 60 start -o \
	"-c listen_addresses=127.0.0.1 -p $PORT -k $WORK -c max_connections=300 -c fsync=off" \
	>/dev/null || { cat "$WORK/server.log" >&2; exit 1; }

as_owner "$BIN/psql" -h "$WORK" -p "$PORT" -U postgres -d postgres -qX -v ON_ERROR_STOP=1 \
	-c "CREATE ROLE coachable LOGIN CREATEDB PASSWORD '$PASSWORD'" \
	-c "CREATE DATABASE coachable OWNER coachable" >/dev/null

export COACHABLE_TEST_DATABASE_URL="postgresql+psycopg://coachable:$PASSWORD@127.0.0.1:$PORT/coachable"
echo "postgres-test: PostgreSQL $("$BIN/postgres" --version | awk '{print $3}') on 127.0.0.1:$PORT"
"$PYTHON" -m pytest -q "$@"
