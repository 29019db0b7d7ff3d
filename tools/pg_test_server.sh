#!/usr/bin/env bash
# A throwaway PostgreSQL server for the tests (the console's PostgreSQL
# backend): a fresh cluster in a temporary folder, listening on 127.0.0.1 on
# a free port, with one database and one password-protected user that may
# create databases (tests/console_services.py makes one per test).
#
#   eval "$(tools/pg_test_server.sh start)"   # prints the export lines on stdout
#   make test                                # or: .venv/bin/python -m pytest tests/test_console_postgres.py
#   tools/pg_test_server.sh stop             # stops it and removes its folder
#
# start makes its folder (or takes an empty one named exorehab-pg.*, given as
# its argument) and prints (stdout, nothing else goes there):
#   export EXOREHAB_TEST_POSTGRES_URL=postgresql+psycopg://USER:PASS@127.0.0.1:PORT/DB
#   export EXOREHAB_PG_TEST_DIR=/tmp/exorehab-pg.XXXXXX
# stop takes that folder as its argument, else $EXOREHAB_PG_TEST_DIR.
#
# It never touches a cluster of the system (/var/lib/postgresql, pg_ctlcluster):
# its own server has its own folder, port and socket folder. As root (CI) the
# server runs as the `postgres` user, since PostgreSQL refuses to run as root.
# PG_BINDIR picks the server's programs; by default the newest
# /usr/lib/postgresql/*/bin that has initdb and pg_ctl.
set -euo pipefail

say() { echo "pg_test_server: $*" >&2; }
die() {
    say "error: $*"
    exit 1
}

bindir() {
    if [[ -n "${PG_BINDIR:-}" ]]; then
        [[ -x "$PG_BINDIR/initdb" && -x "$PG_BINDIR/pg_ctl" ]] || die "PG_BINDIR=$PG_BINDIR has no initdb and pg_ctl"
        echo "$PG_BINDIR"
        return
    fi
    local d found=""
    for d in $(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V); do
        [[ -x "$d/initdb" && -x "$d/pg_ctl" && -x "$d/postgres" ]] && found="$d"
    done
    [[ -n "$found" ]] || die "no PostgreSQL server found (/usr/lib/postgresql/*/bin/initdb); install it: apt-get install postgresql"
    echo "$found"
}

# Run a command as the server's owner: `postgres` when we are root, else ourselves.
as_owner() {
    if [[ $(id -u) -eq 0 ]]; then
        runuser -u postgres -- "$@"
    else
        "$@"
    fi
}

free_port() {
    python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1]); s.close()'
}

random_hex() {
    od -An -N"$1" -tx1 /dev/urandom | tr -d ' \n'
}

start() {
    local bin dir port user="exorehab_test" db="exorehab_test" password t0
    t0=$(date +%s.%N)
    bin=$(bindir)
    if [[ $(id -u) -eq 0 ]]; then
        getent passwd postgres >/dev/null || die "running as root, and there is no 'postgres' user to run the server as (the postgresql package makes it)"
    fi
    dir="${1:-}"
    if [[ -n "$dir" ]]; then  # a folder the caller made, so that its own cleanup knows it before we return
        [[ -d "$dir" && "$(basename "$dir")" == exorehab-pg.* ]] || die "start: $dir is no folder named exorehab-pg.*"
        [[ -z "$(ls -A "$dir")" ]] || die "start: $dir is not empty"
    else
        dir=$(mktemp -d "${TMPDIR:-/tmp}/exorehab-pg.XXXXXX")
    fi
    chmod 755 "$dir"
    # From here on, a failure removes what was made (and stops a server that did start).
    START_DIR=$dir
    trap 'say "start failed, removing $START_DIR"; stop "$START_DIR" || true' EXIT
    mkdir "$dir/socket"
    [[ $(id -u) -eq 0 ]] && chown postgres: "$dir" "$dir/socket"
    chmod 700 "$dir/socket"
    password=$(random_hex 16)

    as_owner "$bin/initdb" -D "$dir/data" -U postgres -A trust -E UTF8 --no-locale --no-sync >"$dir/initdb.log" 2>&1 ||
        die "initdb failed: $(cat "$dir/initdb.log")"
    # Only the socket folder (mode 700, the owner's) trusts; TCP wants the password.
    cat >"$dir/pg_hba.conf" <<EOF
local all all trust
host all all 127.0.0.1/32 scram-sha-256
EOF
    [[ $(id -u) -eq 0 ]] && chown postgres: "$dir/pg_hba.conf"
    # A test server: durability is not wanted, speed is.
    cat >>"$dir/data/postgresql.conf" <<EOF

# tools/pg_test_server.sh
listen_addresses = '127.0.0.1'
unix_socket_directories = '$dir/socket'
hba_file = '$dir/pg_hba.conf'
fsync = off
synchronous_commit = off
full_page_writes = off
max_connections = 100
password_encryption = 'scram-sha-256'
EOF

    local tries ok=""
    for tries in 1 2 3 4 5; do  # a free port may be taken between the check and the start
        port=$(free_port)
        if as_owner "$bin/pg_ctl" -D "$dir/data" -l "$dir/server.log" -o "-p $port" -w -t 60 start >/dev/null 2>&1; then
            ok=1
            break
        fi
        say "the server did not start on port $port (try $tries): $(tail -n 3 "$dir/server.log" 2>/dev/null)"
    done
    [[ -n "$ok" ]] || die "the server did not start; log: $dir/server.log"

    as_owner "$bin/psql" -X -q -v ON_ERROR_STOP=1 -h "$dir/socket" -p "$port" -U postgres -d postgres >/dev/null <<EOF
CREATE ROLE $user LOGIN CREATEDB PASSWORD '$password';
CREATE DATABASE $db OWNER $user;
GRANT pg_signal_backend TO $user;
EOF
    # pg_signal_backend: the tests drop each database WITH (FORCE), which must end every backend on it,
    # an autovacuum worker included (it has no role, so only that membership may end it; a clean-clone
    # CI run failed on "must be a member of the role whose process is being terminated").
    trap - EXIT
    echo "$port" >"$dir/port"
    say "$("$bin/postgres" --version) on 127.0.0.1:$port, folder $dir ($(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN{printf "%.1f", b-a}') s)"
    echo "export EXOREHAB_TEST_POSTGRES_URL=postgresql+psycopg://$user:$password@127.0.0.1:$port/$db"
    echo "export EXOREHAB_PG_TEST_DIR=$dir"
}

stop() {
    local dir="${1:-${EXOREHAB_PG_TEST_DIR:-}}" bin pid t0
    t0=$(date +%s.%N)
    [[ -n "$dir" ]] || die "stop: which server? give its folder (the EXOREHAB_PG_TEST_DIR that start printed)"
    [[ -d "$dir" ]] || {
        say "stop: $dir is gone already"
        return 0
    }
    # Only a folder this script made: never remove anything else.
    [[ "$(basename "$dir")" == exorehab-pg.* ]] || die "stop: $dir is not a folder of this script (exorehab-pg.*)"
    bin=$(bindir)
    if [[ -f "$dir/data/postmaster.pid" ]]; then
        pid=$(head -n 1 "$dir/data/postmaster.pid")
        if ! as_owner "$bin/pg_ctl" -D "$dir/data" -m fast -w -t 30 stop >/dev/null 2>&1; then
            say "stop: a fast shutdown failed; stopping the server immediately"
            as_owner "$bin/pg_ctl" -D "$dir/data" -m immediate -w -t 30 stop >/dev/null 2>&1 ||
                { [[ -n "$pid" ]] && kill -KILL "$pid" 2>/dev/null; } || true
        fi
    fi
    rm -rf "$dir"
    say "stopped and removed $dir ($(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN{printf "%.1f", b-a}') s)"
}

case "${1:-}" in
start) start "${2:-}" ;;
stop) stop "${2:-}" ;;
*)
    echo "usage: $0 start [FOLDER] | stop [FOLDER]" >&2
    exit 2
    ;;
esac
