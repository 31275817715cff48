#!/usr/bin/env bash
# The service walk-through (README.md, "Walk-through"): a balloon posted,
# its design waited for, the Chi Table with its SHA-256 checked and its
# plot, an adjusted table, an assessment and its plot, the selection, a
# wind profiler scan, a small Monte Carlo set and an engine-out fit, all
# against a running `chango serve`. Needs only bash, curl and python3.
#
#   [TOKEN=…] deploy/walkthrough.sh [BASE_URL]     (default http://127.0.0.1:8080)
#
# TOKEN: when the service has a tokens file, a designer token from it (the
# walk-through posts, and posts need the designer role: a reader token is
# refused at the first one); unset when the service runs without tokens.
# LAUNCH (artemis-2), MC_CASES (4) and WAIT_S (300 s, per job) may be set
# too. Every file goes into a new temporary folder, printed first and kept;
# the first failure stops the walk-through with a message naming the step.
set -euo pipefail

BASE="${1:-http://127.0.0.1:8080}"
TOKEN="${TOKEN:-}"
LAUNCH="${LAUNCH:-artemis-2}"
MC_CASES="${MC_CASES:-4}"
WAIT_S="${WAIT_S:-300}"
SOUNDING="$(cd "$(dirname "$0")/.." && pwd)/data/soundings/iem_raob_KTBW_1999050400Z.txt"
WORK="$(mktemp -d)"
echo "walkthrough: files in $WORK"

fail() { echo "walkthrough: FAILED: $*" >&2; exit 1; }

# call METHOD PATH FILE STATUSES TYPE [curl options]: one request, its body
# written to $WORK/FILE; stops unless the status is one of STATUSES (200 or
# 200,202) and the Content-Type starts with TYPE.
call() {
  local method=$1 path=$2 file=$3 want=$4 type=$5 meta status ctype hint=""
  shift 5
  meta="$(curl -sS -X "$method" ${TOKEN:+-H "Authorization: Bearer $TOKEN"} "$@" \
        -o "$WORK/$file" -w '%{http_code} %{content_type}' "$BASE$path")" \
    || fail "$method $path: no answer from $BASE (is chango serve running there?)"
  status="${meta%% *}" ctype="${meta#* }"
  case "$status" in
    401) hint=" (the service has tokens: set TOKEN to a designer token of its tokens file)" ;;
    403) hint=" (TOKEN's role may not do this: posts need a designer token)" ;;
    503) hint=" (busy, or past the service's request_timeout_s: try again later)" ;;
  esac
  case ",$want," in *",$status,"*) ;; *)
    fail "$method $path answered $status, expected $want$hint: $(head -c 400 "$WORK/$file" || true)" ;;
  esac
  case "$ctype" in "$type"*) ;; *)
    fail "$method $path answered $status with Content-Type '$ctype', expected $type" ;;
  esac
}

# get FILE EXPR: the Python expression EXPR of the JSON document j in $WORK/FILE.
get() {
  python3 - "$WORK/$1" "$2" <<'PY' || fail "$1: no $2"
import json, sys
j = json.load(open(sys.argv[1]))
v = eval(sys.argv[2])
if v is None:
    sys.exit(1)
print(v if isinstance(v, str) else json.dumps(v))
PY
}

# svg FILE: stops unless $WORK/FILE is an SVG document.
svg() {
  python3 - "$WORK/$1" <<'PY' || fail "$1 is not an SVG document"
import sys, xml.etree.ElementTree as ET
try:
    sys.exit(ET.parse(sys.argv[1]).getroot().tag != '{http://www.w3.org/2000/svg}svg')
except ET.ParseError:
    sys.exit(1)
PY
}

sha256() {
  python3 -c 'import hashlib, sys; print(hashlib.sha256(open(sys.argv[1], "rb").read()).hexdigest())' "$WORK/$1"
}

# wait_for WHAT PATH FILE: polls PATH until its state is succeeded; stops
# when it failed or was cancelled, or after WAIT_S s, naming WHAT and the state.
wait_for() {
  local what=$1 path=$2 file=$3 state="" last="" deadline=$((SECONDS + WAIT_S))
  while :; do
    call GET "$path" "$file" 200 application/json
    state="$(get "$file" 'j["state"]')"
    [ "$state" = "$last" ] || echo "   $what: $state"
    last="$state"
    case "$state" in
      succeeded) return 0 ;;
      failed | cancelled) fail "$what $state: $(get "$file" 'j.get("error")' 2> /dev/null || true)" ;;
    esac
    [ "$SECONDS" -lt "$deadline" ] || fail "$what still $state after $WAIT_S s ($BASE$path)"
    sleep 0.5
  done
}

L="/v1/launches/$LAUNCH"
JSON=(-H 'content-type: application/json')

echo "1. the service is ready"
call GET /readyz readyz.json 200 application/json

echo "2. the DOL console posts the Tampa balloon as sounding text (the layout is detected)"
python3 - "$SOUNDING" > "$WORK/design.json" <<'PY'
import json, sys
print(json.dumps({'mission': 'sls-block1-reference', 'pmbt_f': 74,
                  'balloon': {'id': 'B-0412', 'release_time': '1999-05-04T00:00:00Z'},
                  'sounding': open(sys.argv[1]).read()}))
PY
# 202 with the new job; 200 with the same job when this balloon was posted before.
call POST "$L/designs" design-post.json 200,202 application/json "${JSON[@]}" --data "@$WORK/design.json"
JOB="$(get design-post.json 'j["id"]')"

echo "3. its design job $JOB: queued, running (Powell iteration, cost), succeeded (version)"
wait_for "design job $JOB" "/v1/jobs/$JOB" job.json
VERSION="$(get job.json 'j["version"]')"

echo "4. the versions, newest first, each with its table's SHA-256"
call GET "$L/chi-tables" versions.json 200 application/json
SHA="$(get versions.json "[v['chi_table_sha256'] for v in j['versions'] if v['version'] == $VERSION][0]")"

echo "5. version $VERSION's flight table as CSV, checked against the listing's SHA-256"
call GET "$L/chi-tables/$VERSION" chi_table.csv 200 text/csv -H 'accept: text/csv'
[ "$(sha256 chi_table.csv)" = "$SHA" ] || fail "chi_table.csv's SHA-256 is $(sha256 chi_table.csv), the listing says $SHA"
echo "   sha256 $SHA"

echo "6. its plot: roll, pitch, yaw and throttle against delta altitude"
call GET "$L/chi-tables/$VERSION/plot.svg" chi_table.svg 200 image/svg+xml
svg chi_table.svg

echo "7. the table adjusted for a 30 min launch slip and an engine out at 60 s (computed, not stored)"
call GET "$L/chi-tables/$VERSION/adjusted?launch_slip_min=30&engine_out_s=60" adjusted.json 200 application/json

echo "8. version $VERSION assessed on a newer balloon (the same sounding stands in for one 3 h later)"
python3 - "$SOUNDING" > "$WORK/assess.json" <<'PY'
import json, sys
print(json.dumps({'mission': 'sls-block1-reference',
                  'balloon': {'id': 'B-0413', 'release_time': '1999-05-04T03:00:00Z'},
                  'sounding': open(sys.argv[1]).read()}))
PY
call POST "$L/chi-tables/$VERSION/assessments" assessment.json 200 application/json "${JSON[@]}" --data "@$WORK/assess.json"
echo "   $(get assessment.json 'j["load_verdict"]["verdict"]')"
call GET "$(get assessment.json 'j["plot_url"]')" assessment.svg 200 image/svg+xml
svg assessment.svg

echo "9. select version $VERSION as the table that will fly, and read it as the 6-DOF does"
call POST "$L/selection" selection.json 201 application/json "${JSON[@]}" \
  --data "{\"version\": $VERSION, \"note\": \"walk-through\"}"
call GET "$L/chi-tables/selected?format=csv" selected.csv 200 text/csv
[ "$(sha256 selected.csv)" = "$SHA" ] || fail "the selected table's SHA-256 is $(sha256 selected.csv), not version $VERSION's $SHA"

echo "10. a wind profiler scan on version $VERSION's atmosphere (Tampa's winds below 18.4 km as its gates)"
python3 - "$SOUNDING" "$VERSION" > "$WORK/scan.json" <<'PY'
import json, sys
rows = [l.split() for l in open(sys.argv[1]) if l.strip() and l[0] != '#']
gates = [{'altitude_m': 6356766 * float(r[1]) / (6356766 - float(r[1])),
          'wind_speed_kt': float(r[5]), 'wind_direction_deg': float(r[4])}
         for r in rows if 'NaN' not in r[4:6] and float(r[1]) < 18400]
print(json.dumps({'mission': 'sls-block1-reference', 'atmosphere_from': {'version': int(sys.argv[2])},
                  'balloon': {'id': 'DRWP-19990504T0005', 'release_time': '1999-05-04T00:05:00Z'},
                  'profile': {'height_kind': 'geometric', 'levels': gates}}))
PY
call POST "$L/designs" scan-post.json 200,202 application/json "${JSON[@]}" --data "@$WORK/scan.json"
SCAN="$(get scan-post.json 'j["id"]')"
wait_for "scan job $SCAN" "/v1/jobs/$SCAN" scan-job.json
echo "   version $(get scan-job.json 'j["version"]')"

echo "11. a Monte Carlo set of $MC_CASES Newton cases: its outcomes and iteration histogram"
call POST /v1/montecarlo mc-post.json 200,202 application/json "${JSON[@]}" \
  --data "{\"cases\": $MC_CASES, \"seed\": 7, \"month\": 1, \"solver\": \"newton\", \"key\": \"walkthrough-$MC_CASES\"}"
SET="$(get mc-post.json 'j["id"]')"
wait_for "Monte Carlo set $SET" "/v1/montecarlo/$SET" mc-set.json
call GET "/v1/montecarlo/$SET/cases" mc-cases.jsonl 200 application/x-ndjson
[ "$(wc -l < "$WORK/mc-cases.jsonl")" -eq "$MC_CASES" ] || fail "mc-cases.jsonl has not $MC_CASES lines"
call GET "$(get mc-set.json 'j["plots"]["iterations"]')" iterations.svg 200 image/svg+xml
svg iterations.svg

echo "12. an engine-out fit of (c1, c2) on version $VERSION at two engine-out times, and the table adjusted with it"
call POST "$L/chi-tables/$VERSION/engine-out-fit" fit-post.json 202 application/json "${JSON[@]}" \
  --data '{"engine_out_times_s": [60, 90]}'
FIT="$(get fit-post.json 'j["id"]')"
wait_for "engine-out fit $FIT" "/v1/engine-out-fits/$FIT" fit.json
call GET "$L/chi-tables/$VERSION/adjusted?engine_out_s=60&fit=$FIT" adjusted-fit.json 200 application/json

echo "walkthrough: done; in $WORK: chi_table.csv (sha256 $SHA), chi_table.svg, assessment.svg, iterations.svg and the JSON answers"
