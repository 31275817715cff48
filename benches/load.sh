#!/usr/bin/env bash
# Load benchmark of `chango serve` (a script, not a timed test).
#
# Starts the service on a free loopback port with a scratch database and one
# design worker, then reports:
#   1. POST-to-version: wall time from posting the reference design (the
#      Tampa sounding on sls-block1-reference) to its stored version, against
#      the worker's own design time (chango_design_duration_seconds) and a
#      bare `chango design` of the month's mean case; and the same for a wind
#      profiler scan (Tampa's own winds below 18.5 km as a profiler gives
#      them: geometric heights, no p or T) on version 1's atmosphere,
#      balloon and scan posts alternating, with the median of each;
#   1b. POST-to-version of the same balloon design while $CONNECTIONS
#      connections read GET .../chi-tables/latest (wrk), in the same run as
#      part 1: the idle median, the median under read load, and their ratio
#      (goal: within 2x; issue 25);
#   2. GET .../chi-tables/latest at 200 concurrent connections with wrk,
#      while designs keep running: p50, p99, requests/s;
#   3. heavy bodies (benches/heavy.sh): the sizes of each version resource,
#      plain, gzip and br, and GET of a large-profile version's light and
#      full views (plain, gzip, br) at the same connections.
# Goals (the service's brief): p99 < 10 ms for reads while designs run; POST-to-version
# within 1.5x the bare design time.
#
# Usage: benches/load.sh [path/to/chango]   (default: builds target/release/chango)
# Needs: wrk, curl, python3 (apt-get install -y wrk curl).
# Env: DURATION_S (each wrk run, default 15), CONNECTIONS (default 200), DESIGNS (default 5:
#      balloon posts, and as many profiler scans), POST_TO_VERSION_ONLY=1 (stop after part 1),
#      TURNAROUND_ONLY=1 (stop after part 1b), CHANGO_WORKER_PRIORITY (passed to the service),
#      HEAVY_LEVELS (levels of the large profile, default 16000),
#      BENCH_DATABASE_URL (default: a scratch SQLite file; give an empty PostgreSQL
#      database, e.g. postgres://postgres@127.0.0.1:5432/chango_bench, for the PG figures).
set -euo pipefail
cd "$(dirname "$0")/.."
target="${CARGO_TARGET_DIR:-target}"
bin="${1:-$target/release/chango}"
if [ -z "${1:-}" ]; then
    cargo build --release --bin chango
fi
tools="curl python3"
[ "${POST_TO_VERSION_ONLY:-0}" = 1 ] || tools="wrk $tools"
for tool in $tools; do
    command -v "$tool" > /dev/null || { echo "load.sh needs $tool (apt-get install -y wrk curl)" >&2; exit 2; }
done
duration="${DURATION_S:-15}"
connections="${CONNECTIONS:-200}"
designs="${DESIGNS:-5}"

work="$(mktemp -d)"
port="$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')"
base="http://127.0.0.1:$port"
CHANGO_LISTEN="127.0.0.1:$port" CHANGO_DATABASE_URL="${BENCH_DATABASE_URL:-sqlite://$work/chango.db}" CHANGO_WORKERS=1 \
    CHANGO_QUEUE_BOUND=1000 RUST_LOG=warn "$bin" serve 2> "$work/serve.log" &
pid=$!
feeder=""
reader=""
cleanup() {
    [ -n "$feeder" ] && kill "$feeder" 2> /dev/null || true
    [ -n "$reader" ] && kill "$reader" 2> /dev/null || true
    kill "$pid" 2> /dev/null || true
    wait "$pid" 2> /dev/null || true
    rm -rf "$work"
}
trap cleanup EXIT
for _ in $(seq 1 200); do
    curl -fs "$base/readyz" > /dev/null 2>&1 && break
    sleep 0.05
done
curl -fs "$base/readyz" > /dev/null || { cat "$work/serve.log" >&2; exit 1; }

body() { # body BALLOON_ID
    python3 - "$1" << 'PY'
import json, sys
text = open("data/soundings/iem_raob_KTBW_1999050400Z.txt").read()
print(json.dumps({"mission": "sls-block1-reference",
                  "balloon": {"id": sys.argv[1], "release_time": "1999-05-04T00:00:00Z"},
                  "sounding": text}))
PY
}
post() { # post BALLOON_ID -> job id
    body "$1" > "$work/body.json"
    curl -fs -X POST -H 'content-type: application/json' --data-binary @"$work/body.json" \
        "$base/v1/launches/bench/designs" | python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])'
}
now() { python3 -c 'import time; print(time.monotonic())'; }

echo "== POST-to-version (reference design, Tampa sounding; profiler scans on version 1; 1 worker)"
python3 - "$base" "$designs" "$work/idle_median" << 'PY'
import json, statistics, sys, time, urllib.request
base, n = sys.argv[1], int(sys.argv[2])
text = open("data/soundings/iem_raob_KTBW_1999050400Z.txt").read()
# The scan: Tampa's levels with wind below the profiler's reach (18.5 km),
# geopotential H to geometric z = R_p H / (R_p - H), speed and direction.
R_P = 6356766.0
levels = []
for line in text.splitlines():
    if line.lstrip().startswith("#") or not line.strip():
        continue
    pres, hght, temp, dwpt, drct, sknt = (float(x) for x in line.split())
    if any(v != v for v in (hght, drct, sknt)):
        continue
    z = R_P * hght / (R_P - hght)
    if z < 18500.0:
        levels.append({"altitude_m": z, "wind_speed_kt": sknt, "wind_direction_deg": drct})
def call(method, path, body=None):
    req = urllib.request.Request(base + path, method=method, data=body,
                                 headers={"content-type": "application/json"})
    with urllib.request.urlopen(req) as r:
        return r.read()
def post_to_version(body):
    data = json.dumps(body).encode()
    t0 = time.monotonic()
    job = json.loads(call("POST", "/v1/launches/bench/designs", data))
    accepted = time.monotonic() - t0
    while True:
        j = json.loads(call("GET", job["url"]))
        if j["state"] == "succeeded":
            break
        if j["state"] not in ("queued", "running"):
            sys.exit(f"design failed: {j}")
        time.sleep(0.002)
    return time.monotonic() - t0, accepted, j["version"], (j.get("progress") or {}).get("iteration")
balloon, scan, balloon_202, scan_202 = [], [], [], []
for i in range(1, n + 1):
    s, a, v, it = post_to_version({"mission": "sls-block1-reference",
                            "balloon": {"id": f"B-ptv-{i}", "release_time": "1999-05-04T00:00:00Z"},
                            "sounding": text})
    balloon.append(s)
    balloon_202.append(a)
    print(f"balloon {i}: POST to stored version {s:.3f} s (202 after {1000 * a:.1f} ms; version {v}, {it} Powell iterations)")
    s, a, v, it = post_to_version({"mission": "sls-block1-reference",
                            "balloon": {"id": f"DRWP-ptv-{i}", "release_time": "1999-05-04T00:05:00Z"},
                            "atmosphere_from": {"version": 1},
                            "profile": {"height_kind": "geometric", "levels": levels}})
    scan.append(s)
    scan_202.append(a)
    print(f"profiler scan {i} ({len(levels)} gates on version 1): POST to stored version {s:.3f} s (202 after {1000 * a:.1f} ms; version {v}, {it} Powell iterations)")
open(sys.argv[3], "w").write(f"{statistics.median(balloon)}\n")
print(f"median of {n}: POST to stored version: balloon {statistics.median(balloon):.3f} s, profiler scan {statistics.median(scan):.3f} s; "
      f"POST to 202: balloon {1000 * statistics.median(balloon_202):.1f} ms, profiler scan {1000 * statistics.median(scan_202):.1f} ms")
m = {}
for line in call("GET", "/metrics").decode().splitlines():
    parts = line.split()
    name = parts[0].split("{")[0] if parts else ""
    if len(parts) == 2 and name in ("chango_design_duration_seconds_sum", "chango_design_duration_seconds_count"):
        m[name] = float(parts[1])
count = m["chango_design_duration_seconds_count"]
mean = m["chango_design_duration_seconds_sum"] / count
print(f"worker design time (claim to stored, mean of {int(count)}): {mean:.3f} s")
PY
if [ "${POST_TO_VERSION_ONLY:-0}" = 1 ]; then
    exit 0
fi

echo "== POST-to-version under read load (the same balloon design while $connections connections GET latest)"
# wrk is bounded by -d and killed by pid as soon as the designs are measured;
# each design's wait is bounded too. Only these designs are queued, so the
# figure is the design's turnaround, not a queue's.
wrk -t2 -c"$connections" -d300s "$base/v1/launches/bench/chi-tables/latest" > "$work/wrk-turnaround.txt" 2>&1 &
reader=$!
sleep 2
python3 - "$base" "$designs" "$work/idle_median" "$connections" << 'PY'
import json, statistics, sys, time, urllib.request
base, n, idle, conns = sys.argv[1], int(sys.argv[2]), float(open(sys.argv[3]).read()), sys.argv[4]
text = open("data/soundings/iem_raob_KTBW_1999050400Z.txt").read()
def call(method, path, body=None):
    req = urllib.request.Request(base + path, method=method, data=body,
                                 headers={"content-type": "application/json"})
    with urllib.request.urlopen(req, timeout=60) as r:
        return r.read()
loaded = []
for i in range(1, n + 1):
    data = json.dumps({"mission": "sls-block1-reference",
                       "balloon": {"id": f"B-read-{i}", "release_time": "1999-05-04T00:00:00Z"},
                       "sounding": text}).encode()
    t0 = time.monotonic()
    job = json.loads(call("POST", "/v1/launches/bench/designs", data))
    while True:
        j = json.loads(call("GET", job["url"]))
        if j["state"] == "succeeded":
            break
        if j["state"] not in ("queued", "running"):
            sys.exit(f"design failed: {j}")
        if time.monotonic() - t0 > 120:
            sys.exit(f"design {job['id']} not stored after 120 s under read load")
        time.sleep(0.01)
    loaded.append(time.monotonic() - t0)
    print(f"balloon {i} under {conns} reading connections: POST to stored version {loaded[-1]:.3f} s")
m = statistics.median(loaded)
print(f"POST to stored version, median of {n}: idle {idle:.3f} s, under {conns} reading connections {m:.3f} s, "
      f"ratio {m / idle:.2f} (goal: within 2x)")
PY
kill "$reader" 2> /dev/null || true
wait "$reader" 2> /dev/null || true
reader=""
if [ "${TURNAROUND_ONLY:-0}" = 1 ]; then
    exit 0
fi
# The bare design: the same case by the CLI (`chango case` on the same
# sounding and month; the service holds its SQLite file exclusively, so
# the job's stored case cannot be read from the file while it runs). The
# table SHA-256s printed below show it is the same design.
"$bin" case --month 5 --sounding data/soundings/iem_raob_KTBW_1999050400Z.txt > "$work/case.json"
echo "service version 1 table sha256: $(curl -fs "$base/v1/launches/bench/chi-tables/1?view=light" \
    | python3 -c 'import json,sys; print(json.load(sys.stdin)["chi_table_sha256"])')"
for i in 1 2 3; do
    start="$(now)"
    "$bin" design "$work/case.json" --out "$work/bare" --force > "$work/bare.txt"
    end="$(now)"
    python3 -c "print(f'bare chango design of the same case, run $i: {($end - $start):.3f} s wall, process start included')"
done
echo "bare design table $(grep -o 'sha256 [0-9a-f]*' "$work/bare.txt")"

echo "== GET latest at $connections connections for $duration s, designs running"
# The bodies are written before the run and the feeder only runs curl, so
# that the load generator's own processes (a python3 start per body is
# tens of ms of CPU) do not take the cores the reads are measured on.
python3 - "$work" << 'PY'
import json, sys
text = open("data/soundings/iem_raob_KTBW_1999050400Z.txt").read()
for i in range(1, 201):
    with open(f"{sys.argv[1]}/load-{i}.json", "w") as f:
        json.dump({"mission": "sls-block1-reference",
                   "balloon": {"id": f"B-load-{i}", "release_time": "1999-05-04T00:00:00Z"},
                   "sounding": text}, f)
PY
( for i in $(seq 1 200); do
    curl -fs -o /dev/null -X POST -H 'content-type: application/json' \
        --data-binary @"$work/load-$i.json" "$base/v1/launches/bench/designs" || exit 0
    sleep 0.2
done ) &
feeder=$!
sleep 1
wrk -t2 -c"$connections" -d"${duration}s" --latency "$base/v1/launches/bench/chi-tables/latest" | tee "$work/wrk.txt"
kill "$feeder" 2> /dev/null || true
feeder=""
busy="$(curl -fs "$base/metrics" | awk '/^chango_jobs_finished_total/ {s+=$2} END {print s+0}')"
echo "designs finished during the run (incl. POST-to-version ones): $busy"

. benches/heavy.sh
heavy_bodies
