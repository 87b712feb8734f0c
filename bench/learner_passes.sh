#!/usr/bin/env bash
# Back-to-back learner passes behind docs/benchmarks.md ("Learner"): per pass, roam on
# one thread, PyTorch on one thread, roam on two threads, PyTorch on two threads, and
# two independent one-thread roam learners side by side (one pinned to each core with
# taskset) — the two-core ceiling for an update with no synchronisation at all.
#
#   bench/learner_passes.sh [PASSES] [SECONDS]        (defaults 5 and 4)
#   BEFORE=/path/to/orchestrator bench/learner_passes.sh   adds a column for another build
#
# Needs a release build (cargo build --release -p roam-orchestrator) and the PyTorch
# virtualenv described in docs/benchmarks.md (bench/.venv).
set -euo pipefail
cd "$(dirname "$0")/.."
passes=${1:-5}
secs=${2:-4}
roam=target/release/orchestrator
py=bench/.venv/bin/python
[[ -x $roam ]] || { echo "missing $roam: run cargo build --release -p roam-orchestrator" >&2; exit 2; }
[[ -x $py ]] || { echo "missing $py: see docs/benchmarks.md for the PyTorch virtualenv" >&2; exit 2; }
ups() { python3 -c "import sys, json; print(round(json.loads(sys.stdin.readlines()[-1])['updates_per_sec'], 1))"; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for pass in $(seq "$passes"); do
  r1=$($roam bench learner --threads 1 --seconds "$secs" --json 2>/dev/null | ups)
  t1=$($py bench/td3_update_pytorch.py --threads 1 --seconds "$secs" 2>/dev/null | ups)
  r2=$($roam bench learner --threads 2 --seconds "$secs" --json 2>/dev/null | ups)
  before=""
  if [[ -n ${BEFORE:-} ]]; then before=" | before 2t $("$BEFORE" bench learner --threads 2 --seconds "$secs" --json 2>/dev/null | ups)"; fi
  t2=$($py bench/td3_update_pytorch.py --threads 2 --seconds "$secs" 2>/dev/null | ups)
  for core in 0 1; do
    taskset -c "$core" $roam bench learner --threads 1 --seconds "$secs" --json 2>/dev/null | ups > "$tmp/core$core" &
  done
  wait
  c0=$(cat "$tmp/core0"); c1=$(cat "$tmp/core1")
  sum=$(python3 -c "print(round($c0 + $c1, 1))")
  echo "pass $pass $(date -u +%H:%M:%S) | roam 1t $r1 | torch 1t $t1 | roam 2t $r2$before | torch 2t $t2 | two 1t learners $c0 + $c1 = $sum"
done
