#!/usr/bin/env bash
# Check the deploy files: the systemd unit with `systemd-analyze verify`
# (where systemd is installed) and the example configuration with
# `chango serve --check`. Usage: deploy/check.sh [path/to/chango]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
bin="${1:-$here/../target/debug/chango}"
bin="$(cd "$(dirname "$bin")" && pwd)/$(basename "$bin")"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

# The example configuration, with the paths moved into the scratch folder.
sed -e "s|/var/lib/chango/chango.db|$work/chango.db|" \
    -e "s|/etc/chango/tokens|$work/tokens|" \
    "$here/chango.toml" > "$work/chango.toml"
sed -e 's/REPLACE-WITH-A-LONG-RANDOM-TOKEN-1/check-designer-token-0123456789/' \
    -e 's/REPLACE-WITH-A-LONG-RANDOM-TOKEN-2/check-reader-token-0123456789/' \
    "$here/tokens.example" > "$work/tokens"
env -i PATH="$PATH" "$bin" serve --check --config "$work/chango.toml" > "$work/check.out"
grep -q '^listen = "0.0.0.0:8080"' "$work/check.out"
echo "deploy: example configuration accepted"

if command -v systemd-analyze > /dev/null 2>&1; then
    mkdir -p "$work/unit"
    sed -e "s|/usr/local/bin/chango|$bin|" \
        -e "s|/etc/chango/chango.toml|$work/chango.toml|" \
        -e "s|/etc/chango/tokens|$work/tokens|" \
        "$here/chango.service" > "$work/unit/chango.service"
    # verify exits 0 on unknown keys and bad values (it only warns), so any
    # message about a line of the unit counts as a failure too.
    rc=0
    out="$(systemd-analyze verify "$work/unit/chango.service" 2>&1)" || rc=$?
    if [ "$rc" -ne 0 ] || grep -qE 'chango\.service:[0-9]+:' <<< "$out"; then
        echo "$out" >&2
        echo "deploy: systemd-analyze verify found problems in chango.service" >&2
        exit 1
    fi
    echo "deploy: systemd unit verified"
else
    echo "deploy: systemd-analyze not installed; unit not verified"
fi

# The alerting rules: promtool's own check where it is installed (CI
# installs Debian's `prometheus` package for it), else parsed as YAML
# (`cargo test --test alerts` also checks every metric name against a
# live /metrics).
if command -v promtool > /dev/null 2>&1; then
    promtool check rules "$here/alerts.yml"
    echo "deploy: alerts.yml checked by promtool"
elif command -v python3 > /dev/null 2>&1 && python3 -c 'import yaml' 2> /dev/null; then
    python3 -c 'import sys, yaml; d = yaml.safe_load(open(sys.argv[1])); assert d["groups"][0]["rules"], "no rules"' "$here/alerts.yml"
    echo "deploy: promtool not installed; alerts.yml parsed as YAML only"
else
    echo "deploy: neither promtool nor python3-yaml; alerts.yml left to cargo test --test alerts"
fi
