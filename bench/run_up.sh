#!/usr/bin/env bash
# One `orchestrator up --actors 2` run on the embedded default (plus any --set),
# stopped by SIGINT after SECONDS; prints the first episodes at sliding-50 success
# >= 80 % and >= 90 % (bench/first90.py). The measurement behind docs/results.md,
# "Speed of the default run". Needs a release build: cargo build --release -p roam-orchestrator.
#
#   bench/run_up.sh TAG SECONDS SEED [--set key=value ...]   # run dir: runs/speed/TAG-sSEED
set -euo pipefail
tag=$1 secs=$2 seed=$3
shift 3
root=$(cd "$(dirname "$0")/.." && pwd)
dir="$root/runs/speed/$tag-s$seed"
rm -rf "$dir" && mkdir -p "$root/runs/speed"
timeout -s INT "$secs" "$root/target/release/orchestrator" up --actors 2 --run-dir "$dir" \
    --set run.seed="$seed" "$@" > "$dir.log" 2>&1 || true
sleep 3
python3 "$root/bench/first90.py" "$dir"
