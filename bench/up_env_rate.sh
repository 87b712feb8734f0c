#!/usr/bin/env bash
# Env steps per second of `orchestrator up` on loopback over three 10 s windows (the
# sum of the actors' roam_env_steps_total on up's /metrics): the loopback baseline of
# roam-netns-bench (docs/benchmarks.md, "Pipelined inference"), with its settings:
#
#   bench/up_env_rate.sh ACTORS ENVS GROUPS
set -euo pipefail
actors=$1 envs=$2 groups=$3
root=$(cd "$(dirname "$0")/.." && pwd)
dir="$root/runs/up-env-rate"
rm -rf "$dir" && mkdir -p "$root/runs"
"$root/target/release/orchestrator" up --actors "$actors" --run-dir "$dir" \
    --set env.scene=1 --set run.steps=100000000 --set run.random_steps=0 \
    --set replay.capacity=40000000 --set replay.min_size=40000000 \
    --set learner.save_replay=false --set learner.checkpoint_every=0 \
    --set transport.push_window_kib=1024 --set actor.envs="$envs" \
    --set actor.inflight_groups="$groups" \
    --set tls.enabled=true --set tls.generate=true --set tls.require_client_cert=true \
    > "$dir.log" 2>&1 &
up=$!
trap 'kill -INT $up 2>/dev/null; wait $up' EXIT
metric() { curl -s http://127.0.0.1:9464/metrics | awk -v m="$1" '$1 ~ "^"m {s+=$2} END {print s+0}'; }
for _ in $(seq 60); do [ "$(metric roam_env_steps_total)" != "0" ] && break; sleep 1; done
sleep 3
for w in 1 2 3; do
    t0=$(date +%s.%N) s0=$(metric roam_env_steps_total)
    sleep 10
    t1=$(date +%s.%N) s1=$(metric roam_env_steps_total)
    python3 -c "print('window $w: $actors x $envs envs, $groups groups:', round(($s1 - $s0) / ($t1 - $t0)), 'env steps/s')"
done
echo "learner updates (must be 0): $(metric roam_learner_updates_total)"
