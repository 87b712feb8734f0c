#!/usr/bin/env bash
# One `orchestrator up --actors 2` run of each of two binaries on the same seed, side
# by side, so both see the same load: the before/after learning check of a change to
# the service path (docs/results.md, "Before the wiring redesign"). Every port is
# chosen by `up` (0) but the aggregate /metrics, so the two runs cannot collide.
# Prints bench/first90.py's figures of both runs.
#
#   bench/ab_up.sh BEFORE_BIN AFTER_BIN SEED OUT_DIR   # run dirs OUT_DIR/{before,after}-sSEED
set -euo pipefail
before=$1 after=$2 seed=$3 out=$4
root=$(cd "$(dirname "$0")/.." && pwd)
mkdir -p "$out"
run() { # tag bin metrics_port
    local dir="$out/$1-s$seed"
    rm -rf "$dir"
    "$2" up --actors 2 --run-dir "$dir" --set run.seed="$seed" \
        --set transport.inference_addr=127.0.0.1:0 --set transport.learner_addr=127.0.0.1:0 \
        --set metrics.learner_addr=127.0.0.1:0 --set metrics.inference_addr=127.0.0.1:0 \
        --set metrics.actor_base_port=0 --set metrics.addr=127.0.0.1:"$3" > "$dir.log" 2>&1
}
run before "$before" 19471 &
run after "$after" 19472 &
wait
python3 "$root/bench/first90.py" "$out/before-s$seed" "$out/after-s$seed"
