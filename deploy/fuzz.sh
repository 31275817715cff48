#!/usr/bin/env bash
# A bounded property-based run of schemathesis from openapi.yaml against a
# live `chango serve`: loopback only, a fresh SQLite file in a temporary
# folder (nothing real is written: no real selection log), without tokens
# (auth off; schemathesis sends `Host: 127.0.0.1:PORT`, the listen
# address). Auth off because the run posts random tokens to `/login`, and
# failed tokens block the address (429, tests/hardening.rs), after which
# every request would be a 429; tests/openapi.rs walks the routes with auth
# on, its 401, 403 and 429 included. FUZZ_AUTH=1 runs with a tokens file
# instead, a designer token sent as a header and the /login routes left
# out. One design is made first, so the
# examples in openapi.yaml (launch `artemis-2`, version 1) reach real
# versions. Fails on any 5xx and on any answer whose status, content type
# or body the document does not describe.
#
#   deploy/fuzz.sh [path/to/chango]      (default target/debug/chango)
#
# SCHEMATHESIS (default: `schemathesis` on PATH), FUZZ_EXAMPLES (examples
# per operation, 15), FUZZ_MAX_TIME (the run's time budget in s, 80) and
# FUZZ_SEED (1) and FUZZ_AUTH (0) may be set. The server is started here, its pid recorded,
# and killed on exit whatever happens.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/.." && pwd)"
bin="${1:-$root/target/debug/chango}"
st="${SCHEMATHESIS:-schemathesis}"
examples="${FUZZ_EXAMPLES:-15}"
max_time="${FUZZ_MAX_TIME:-80}"
seed="${FUZZ_SEED:-1}"
auth=()
serve_auth=()
st_auth=()
work="$(mktemp -d)"
pid=""
cleanup() {
  if [ -n "$pid" ]; then
    kill "$pid" 2>/dev/null || true
    wait "$pid" 2>/dev/null || true
  fi
  rm -rf "$work"
}
trap cleanup EXIT

fail() {
  echo "fuzz: FAILED: $*" >&2
  if [ -s "$work/serve.log" ]; then
    echo "fuzz: the server's last log lines:" >&2
    tail -n 20 "$work/serve.log" >&2
  fi
  exit 1
}

if [ "${FUZZ_AUTH:-0}" = 1 ]; then
  token="fuzz-designer-token-0123456789"
  printf 'designer %s fuzz\n' "$token" > "$work/tokens"
  auth=(-H "Authorization: Bearer $token")
  serve_auth=(--tokens-file "$work/tokens")
  st_auth=(--exclude-path /login)
fi
port="$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
base="http://127.0.0.1:$port"

# Small statistical checks and Monte Carlo chunks: the run is about the
# contract, not the numbers.
CHANGO_PROTECTION_DRAWS=16 CHANGO_MC_CHUNK_CASES=4 \
  "$bin" serve --listen "127.0.0.1:$port" \
    --database-url "sqlite://$work/chango.db" \
    --workers 1 "${serve_auth[@]}" \
    > "$work/serve.log" 2>&1 &
pid=$!
echo "fuzz: chango serve pid $pid on $base, files in $work"

for _ in $(seq 1 100); do
  curl -fsS -o /dev/null "$base/readyz" 2>/dev/null && break
  kill -0 "$pid" 2>/dev/null || fail "chango serve exited"
  sleep 0.1
done
curl -fsS -o /dev/null "$base/readyz" || fail "chango serve is not ready after 10 s"

# The design the examples point at (launch artemis-2, version 1).
python3 - "$root/data/soundings/iem_raob_KTBW_1999050400Z.txt" > "$work/design.json" <<'EOF'
import json, sys
print(json.dumps({
    "mission": "sls-block1-reference",
    "balloon": {"id": "B-fuzz", "release_time": "1999-05-04T00:00:00Z"},
    "sounding": open(sys.argv[1]).read(),
}))
EOF
status="$(curl -sS "${auth[@]}" -H 'Content-Type: application/json' --data-binary "@$work/design.json" \
  -o "$work/job.json" -w '%{http_code}' "$base/v1/launches/artemis-2/designs")"
[ "$status" = 202 ] || fail "the seed design answered $status: $(cat "$work/job.json")"
job_url="$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["url"])' "$work/job.json")"
for _ in $(seq 1 600); do
  state="$(curl -fsS "${auth[@]}" "$base$job_url" | python3 -c 'import json,sys; print(json.load(sys.stdin)["state"])')"
  [ "$state" = succeeded ] && break
  case "$state" in queued|running) sleep 0.5 ;; *) fail "the seed design ended $state" ;; esac
done
[ "$state" = succeeded ] || fail "the seed design is still $state after 300 s"
echo "fuzz: seed design done; schemathesis: $examples examples per operation, at most $max_time s"

started=$(date +%s)
rc=0
# `timeout` bounds the run even if schemathesis overran its own budget.
# From the scratch folder: schemathesis keeps its own state (.schemathesis/)
# in the working directory.
cd "$work"
timeout --kill-after=10 $((max_time + 60)) "$st" run "$root/openapi.yaml" \
  --url "$base" \
  "${auth[@]}" "${st_auth[@]}" \
  --checks not_a_server_error,status_code_conformance,content_type_conformance,response_schema_conformance \
  --phases examples,coverage,fuzzing \
  --max-examples "$examples" \
  --max-time "$max_time" \
  --seed "$seed" \
  --workers 2 \
  --request-timeout 30 \
  --max-redirects 0 \
  --generation-database none \
  --suppress-health-check all \
  --report junit --report-dir "$work/report" \
  --no-color || rc=$?
echo "fuzz: schemathesis took $(( $(date +%s) - started )) s, exit $rc"
kill -0 "$pid" 2>/dev/null || fail "chango serve died during the run"
if grep -q 'panicked' "$work/serve.log"; then
  grep -m 5 'panicked' "$work/serve.log" >&2
  fail "the server logged a panic"
fi
[ "$rc" -eq 0 ] || fail "schemathesis found failures (exit $rc)"
echo "fuzz: passed"
