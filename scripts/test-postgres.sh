# Sourced by scripts/test: start a throw-away PostgreSQL cluster on loopback for the
# database tests, in the background (initdb takes seconds: the floors run meanwhile);
# wait_for_test_postgres waits for it and exports TEACHLAB_TEST_POSTGRES_URL. The cluster
# lives in a temporary folder and is stopped when the test run ends.

wait_for_test_postgres() { :; }

pg_bin=""
for dir in /usr/lib/postgresql/*/bin; do
    [ -x "$dir/initdb" ] && pg_bin="$dir"
done
if [ -z "$pg_bin" ] && [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql >/dev/null
    for dir in /usr/lib/postgresql/*/bin; do
        [ -x "$dir/initdb" ] && pg_bin="$dir"
    done
fi
if [ -z "$pg_bin" ]; then
    echo "scripts/test: PostgreSQL is not installed; the database tests run on SQLite only" >&2
    echo "              (install it with: sudo apt-get install -y postgresql)" >&2
    return 0
fi

pg_dir=$(mktemp -d /tmp/teachlab-pg.XXXXXX)
pg_port=${TEACHLAB_TEST_PG_PORT:-55432}
# initdb refuses to run as root: the cluster belongs to the postgres user then.
if [ "$(id -u)" = 0 ]; then
    chown postgres "$pg_dir"
    as_owner() { su postgres -s /bin/sh -c "$*"; }
else
    as_owner() { sh -c "$*"; }
fi
(
    as_owner "'$pg_bin/initdb' -D '$pg_dir/data' -U teachlab --auth=trust -E UTF8 >/dev/null"
    as_owner "'$pg_bin/pg_ctl' -D '$pg_dir/data' -l '$pg_dir/log' -w \
        -o \"-c listen_addresses=127.0.0.1 -p $pg_port -k '$pg_dir' -c fsync=off -c max_connections=200\" start >/dev/null"
) &
pg_starting=$!
stop_test_postgres() {
    wait "$pg_starting" 2>/dev/null || true
    as_owner "'$pg_bin/pg_ctl' -D '$pg_dir/data' -m immediate stop >/dev/null 2>&1" || true
    rm -rf "$pg_dir"
}
trap stop_test_postgres EXIT
wait_for_test_postgres() {
    if ! wait "$pg_starting"; then
        echo "scripts/test: PostgreSQL did not start:" >&2
        cat "$pg_dir/log" >&2 2>/dev/null || true
        exit 1
    fi
    export TEACHLAB_TEST_POSTGRES_URL="postgresql+psycopg://teachlab@127.0.0.1:$pg_port/postgres"
}
