#!/usr/bin/env bash
# Interleaved A/B of roam's three `bench` commands for two orchestrator binaries:
# each round runs every benchmark with BEFORE, then with AFTER, so a drift of the
# machine's load falls on both. JSON lines (tag, round, bench, load, result) to OUT;
# bench/ab_table.py OUT prints the median (min–max) table of docs/benchmarks.md.
#
#   bench/ab_bench.sh BEFORE_BIN AFTER_BIN OUT [ROUNDS=8] [TRANSPORT_SECONDS=2]
set -euo pipefail
before=$1 after=$2 out=$3 rounds=${4:-8} tsecs=${5:-2}
: > "$out"
run() { # tag bin bench args...
    local tag=$1 bin=$2 bench=$3; shift 3
    local load; load=$(cut -d' ' -f1 /proc/loadavg)
    local result; result=$("$bin" bench "$bench" "$@" --json 2>/dev/null | tail -1)
    echo "{\"tag\":\"$tag\",\"round\":$r,\"bench\":\"$bench\",\"load\":$load,\"result\":$result}" >> "$out"
}
for r in $(seq "$rounds"); do
    for tag in before after; do
        bin=$before; [ "$tag" = after ] && bin=$after
        run "$tag" "$bin" sim --scene 2 --beams 60 --seconds 2
        run "$tag" "$bin" learner --seconds 3
        run "$tag" "$bin" transport --seconds "$tsecs"
    done
    echo "round $r of $rounds done" >&2
done
