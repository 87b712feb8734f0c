#!/usr/bin/env bash
# Runs every fuzz target for N minutes (default 10) on stable Rust, one after the
# other, and prints the executions each made. Not CI: a long search by hand.
#
#   fuzz/run.sh [MINUTES] [TARGET...]
#
# cargo-fuzz may pass nightly flags: RUSTC_BOOTSTRAP=1 lets stable accept them.
# Install it once with `cargo install cargo-fuzz --locked`. The targets build
# optimised with debug assertions and overflow checks on (cargo-fuzz's default), no
# sanitizer (`-s none`: the decoders are safe Rust, what is looked for is a panic, an
# overflow or a hang) and 16 codegen units (faster builds on a small machine). Corpora grow in
# fuzz/corpus/<target>/ (ignored by git); a crash lands in fuzz/artifacts/<target>/:
# minimise it (`cargo fuzz tmin <target> <file>`), fix the decoder, and copy the
# minimal input to fuzz/regressions/<target>/, which tests/tests/decoders.rs replays
# in the normal suite. The machine may be shared: the runs are niced.
set -euo pipefail
cd "$(dirname "$0")"
minutes="${1:-10}"
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    mapfile -t targets < <(sed -n 's/^name = "\(.*\)"$/\1/p' Cargo.toml | grep -v '^roam-fuzz$')
fi
export RUSTC_BOOTSTRAP=1
command -v cargo-fuzz >/dev/null || { echo "cargo-fuzz missing: cargo install cargo-fuzz --locked" >&2; exit 1; }
for t in "${targets[@]}"; do
    mkdir -p "corpus/$t" "artifacts/$t"
    seeds=()
    [ -d "regressions/$t" ] && seeds+=("regressions/$t")
    log="artifacts/$t/run.log"
    status=0
    nice -n 19 cargo fuzz run -s none --codegen-units 16 "$t" "corpus/$t" "${seeds[@]}" -- \
        -max_total_time=$((minutes * 60)) -rss_limit_mb=2048 -max_len=4096 -print_final_stats=1 \
        >"$log" 2>&1 || status=$?
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
    echo "$t: ${execs:-?} executions in ${minutes} min, exit $status (log: fuzz/$log)"
done
