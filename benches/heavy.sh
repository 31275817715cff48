# Heavy bodies, sourced by benches/load.sh once its own runs are done (it
# defines $bin, $base, $work, $connections, $duration). Reports:
#   1. body sizes of a Tampa-sounding version and of a version designed from
#      a large profile: the full and light views, the environment and the
#      CSV, each plain, gzip and br, with the time of the first compressed
#      answer (compressed once, then kept);
#   2. GET on the large-profile version at $connections connections with wrk:
#      the light view, and the full view plain, gzip and br (p50, p99,
#      requests/s, timeouts), with the machine load before each run.
# Env: HEAVY_LEVELS (levels of the large profile, default 16000).

heavy_bodies() {
    local levels="${HEAVY_LEVELS:-16000}"
    echo "== heavy bodies: a version designed from a large profile"
    # The designs load.sh left queued would run first: cancel them.
    python3 - "$base" << 'PY'
import json, sys, urllib.request
base = sys.argv[1]
def call(method, path):
    req = urllib.request.Request(base + path, method=method)
    with urllib.request.urlopen(req) as r:
        return json.loads(r.read())
n = 0
for j in call("GET", "/v1/launches/bench/jobs")["jobs"]:
    if j["state"] in ("queued", "running"):
        try:
            call("DELETE", j["url"])
            n += 1
        except Exception:
            pass
print(f"cancelled {n} designs load.sh left queued or running")
PY
    # The Tampa sounding's complete levels, linearly interpolated onto
    # $levels heights (winds by components, pressure in log).
    python3 - "$levels" > "$work/heavy.json" << 'PY'
import json, math, sys
n = int(sys.argv[1])
rows = []
for line in open("data/soundings/iem_raob_KTBW_1999050400Z.txt"):
    if line.lstrip().startswith("#") or not line.strip():
        continue
    v = [float(x) for x in line.split()]
    if len(v) >= 6 and all(math.isfinite(x) for x in v):
        p, h, t, _, d, s = v[:6]
        rad = math.radians(d)
        rows.append((h, math.log(p), t, -s * math.sin(rad), -s * math.cos(rad)))
levels = []
lo, hi = rows[0][0], rows[-1][0]
j = 0
for i in range(n):
    h = lo + (hi - lo) * i / (n - 1)
    while j + 2 < len(rows) and rows[j + 1][0] < h:
        j += 1
    a, b = rows[j], rows[j + 1]
    f = min(max((h - a[0]) / (b[0] - a[0]), 0.0), 1.0)
    x = [a[k] + f * (b[k] - a[k]) for k in range(5)]
    u, v = x[3], x[4]
    levels.append({"altitude_m": round(h, 2), "pressure_hpa": round(math.exp(x[1]), 3),
                   "temperature_c": round(x[2], 3),
                   "wind_speed_kt": round(math.hypot(u, v), 3),
                   "wind_direction_deg": round(math.degrees(math.atan2(-u, -v)) % 360.0, 3)})
print(json.dumps({"mission": "sls-block1-reference", "pmbt_f": 72.0,
                  "balloon": {"id": f"B-large-{n}", "release_time": "1999-05-04T00:00:00Z"},
                  "profile": {"height_kind": "geopotential", "levels": levels}}))
PY
    python3 - "$base" "$work/heavy.json" << 'PY'
import json, sys, time, urllib.request
base, path = sys.argv[1], sys.argv[2]
body = open(path, "rb").read()
req = urllib.request.Request(base + "/v1/launches/heavy/designs", method="POST", data=body,
                             headers={"content-type": "application/json"})
job = json.loads(urllib.request.urlopen(req).read())
t0 = time.monotonic()
while True:
    j = json.loads(urllib.request.urlopen(base + job["url"]).read())
    if j["state"] == "succeeded":
        break
    if j["state"] not in ("queued", "running") or time.monotonic() - t0 > 600:
        sys.exit(f"large-profile design failed: {j}")
    time.sleep(0.05)
print(f"large profile: {len(body)} bytes posted, designed in {time.monotonic() - t0:.1f} s (version {j['version']})")
PY
    echo "-- sizes [bytes] (first compressed answer's time, then kept)"
    printf '%-44s %10s %10s %10s\n' "resource" "plain" "gzip" "br"
    local v r plain gz br
    for v in bench/chi-tables/1 heavy/chi-tables/latest; do
        for r in "" "?view=light" "/environment" "?format=csv"; do
            plain="$(curl -fs -o /dev/null -w '%{size_download}' "$base/v1/launches/$v$r")"
            gz="$(curl -fs -o /dev/null -H 'accept-encoding: gzip' -w '%{size_download} (%{time_total}s)' "$base/v1/launches/$v$r")"
            br="$(curl -fs -o /dev/null -H 'accept-encoding: br' -w '%{size_download} (%{time_total}s)' "$base/v1/launches/$v$r")"
            printf '%-44s %10s %18s %18s\n' "$v$r" "$plain" "$gz" "$br"
        done
    done
    local url="$base/v1/launches/heavy/chi-tables/latest"
    local name ae query
    for run in "light|identity|?view=light" "full|identity|" "full|gzip|" "full|br|"; do
        IFS='|' read -r name ae query <<< "$run"
        echo "-- GET $name view, accept-encoding $ae, $connections connections, $duration s; load before: $(cut -d' ' -f1-3 /proc/loadavg) on $(nproc) cores"
        wrk -t2 -c"$connections" -d"${duration}s" --latency -H "accept-encoding: $ae" "$url$query" > "$work/wrk-heavy.txt" || true
        python3 - "$work/wrk-heavy.txt" << 'PY'
import re, sys
t = open(sys.argv[1]).read()
lat = dict(re.findall(r"^\s+(50|99)%\s+(\S+)", t, re.M))
rps = re.search(r"Requests/sec:\s+(\S+)", t)
n = re.search(r"(\d+) requests in", t)
err = re.search(r"Socket errors: (.*)", t)
xfer = re.search(r"Transfer/sec:\s+(\S+)", t)
print(f"   p50 {lat.get('50', '?')}  p99 {lat.get('99', '?')}  {rps.group(1) if rps else '?'} req/s "
      f"({n.group(1) if n else '?'} requests, {xfer.group(1) if xfer else '?'}/s)"
      f"  socket errors: {err.group(1) if err else 'none'}")
PY
    done
}
