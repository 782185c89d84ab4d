#!/usr/bin/env bash
# Start a throw-away PostgreSQL server on 127.0.0.1 for the Optuna study test (tests/test_zoo.py, marker
# "postgres"), installing PostgreSQL with apt-get only when it is missing.
#
#   eval "$(.ci/start_postgres.sh)"     # exports SB3_MADDPG_POSTGRES_URL in the calling shell
#   source .ci/start_postgres.sh        # the same
#
# stdout carries only the `export SB3_MADDPG_POSTGRES_URL=...` line; progress goes to stderr.
# Settings (environment variables): SB3_MADDPG_PG_PORT (default 5432), SB3_MADDPG_PG_DATA (data folder,
# default /tmp/sb3_maddpg_pg), SB3_MADDPG_PG_DB (database, default sb3_maddpg). Running it again reuses a
# server already listening on the port. Stop it with: pg_ctl -D "$SB3_MADDPG_PG_DATA" stop (as its owner).

_sb3_maddpg_start_postgres() {
    local port="${SB3_MADDPG_PG_PORT:-5432}"
    local data="${SB3_MADDPG_PG_DATA:-/tmp/sb3_maddpg_pg}"
    local db="${SB3_MADDPG_PG_DB:-sb3_maddpg}"
    local user=postgres

    say() { echo "start_postgres: $*" >&2; }
    as_owner() {
        # initdb and the server refuse to run as root: run them as the postgres system user then.
        if [ "$(id -u)" -eq 0 ]; then runuser -u "$user" -- "$@"; else "$@"; fi
    }

    local bindir
    bindir="$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1)"
    if [ -z "$bindir" ] && ! command -v initdb >/dev/null 2>&1; then
        say "PostgreSQL is missing: installing it with apt-get"
        local sudo=""
        if [ "$(id -u)" -ne 0 ]; then
            command -v sudo >/dev/null 2>&1 || { say "need root or sudo to install postgresql"; return 1; }
            sudo="sudo"
        fi
        $sudo apt-get update -qq >&2 && DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq postgresql >&2 \
            || { say "apt-get install postgresql failed"; return 1; }
        bindir="$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1)"
    fi
    [ -n "$bindir" ] && export PATH="$bindir:$PATH"
    if [ "$(id -u)" -ne 0 ]; then user="$(id -un)"; fi

    if pg_isready -q -h 127.0.0.1 -p "$port"; then
        say "a server already listens on 127.0.0.1:$port: reusing it"
    else
        if [ ! -s "$data/PG_VERSION" ]; then
            say "initialising $data"
            mkdir -p "$data" && chown "$user" "$data" && chmod 700 "$data" || return 1
            as_owner initdb -D "$data" -U postgres -A trust -E UTF8 >&2 || { say "initdb failed"; return 1; }
        fi
        say "starting the server on 127.0.0.1:$port"
        as_owner pg_ctl -D "$data" -l "$data/server.log" -w -t 60 \
            -o "-c listen_addresses=127.0.0.1 -p $port -k $data" start >&2 \
            || { say "the server did not start; its log:"; cat "$data/server.log" >&2; return 1; }
    fi

    if ! psql -h 127.0.0.1 -p "$port" -U postgres -tAc "SELECT 1 FROM pg_database WHERE datname='$db'" \
        | grep -q 1; then
        createdb -h 127.0.0.1 -p "$port" -U postgres "$db" || { say "createdb $db failed"; return 1; }
    fi
    export SB3_MADDPG_POSTGRES_URL="postgresql+psycopg2://postgres@127.0.0.1:$port/$db"
    say "ready: $SB3_MADDPG_POSTGRES_URL"
    echo "export SB3_MADDPG_POSTGRES_URL=$SB3_MADDPG_POSTGRES_URL"
}

if [ "${BASH_SOURCE[0]}" = "$0" ]; then
    set -uo pipefail
    _sb3_maddpg_start_postgres || exit 1
else
    _sb3_maddpg_start_postgres
fi
