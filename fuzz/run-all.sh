#!/usr/bin/env bash
# Run every fuzz target for SECONDS each (default 60), one after another on one core, each from
# its grown corpus (fuzz/corpus/<target>, not committed) and the committed seeds
# (fuzz/seeds/<target>). Stats go to fuzz/logs/<target>.log, crashing inputs to
# fuzz/artifacts/<target>/. Needs `cargo +nightly fuzz build`.
set -euo pipefail
cd "$(dirname "$0")"
seconds=${1:-60}
bin=target/x86_64-unknown-linux-gnu/release
mkdir -p logs
for t in $(sed -n 's/^name = "\([a-z_]*\)"$/\1/p' Cargo.toml | grep -v lacelab-fuzz); do
    mkdir -p "corpus/$t" "artifacts/$t"
    "$bin/$t" "corpus/$t" "seeds/$t" -max_total_time="$seconds" -max_len=65536 -timeout=1 \
        -rss_limit_mb=2048 -malloc_limit_mb=512 -print_final_stats=1 \
        -artifact_prefix="artifacts/$t/" >"logs/$t.log" 2>&1 \
        || echo "$t: FAILED (see logs/$t.log)"
    runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "logs/$t.log")
    cov=$(grep -o 'cov: [0-9]*' "logs/$t.log" | tail -1)
    echo "$t: $runs executions, $cov"
done
