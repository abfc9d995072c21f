#!/usr/bin/env bash
# Build every fuzz target on the stable toolchain, without cargo-fuzz, and run each for SECONDS
# (default 2) from its committed seeds. Coverage instrumentation (sancov) and `--cfg fuzzing`
# are stable codegen options and libfuzzer-sys builds libFuzzer with the system C++ compiler;
# only AddressSanitizer needs nightly, so this build finds panics, hangs, overflows (debug
# assertions are on) and excess memory (-rss_limit_mb), not out-of-bounds reads in unsafe
# code. Without a sanitizer, libFuzzer cannot hook malloc: -malloc_limit_mb is not enforced
# here, only the RSS limit. The full runs are `cargo +nightly fuzz build` and run-all.sh.
# Target folder: $CARGO_TARGET_DIR, default fuzz/target/ci-smoke (apart from cargo-fuzz's
# nightly build, whose flags differ).
#
# FUZZ_PROFILE (default `smoke`, see Cargo.toml: unoptimised, so it builds from clean in a tenth of
# the release build's time) picks the build; `FUZZ_PROFILE=release ./ci-smoke.sh 300` builds the
# optimised binaries the long runs use (several times as many executions per second). A target
# that does not build, crashes, leaks past the RSS limit or hangs on an input fails the script.
set -euo pipefail
cd "$(dirname "$0")"
seconds=${1:-2}
profile=${FUZZ_PROFILE:-smoke}
# An unoptimised build runs each input several times slower, so its hang limit is looser than
# the 1 s the optimised runs hold every 64 KiB input to.
if [ "$profile" = smoke ]; then timeout=5; else timeout=1; fi
triple=x86_64-unknown-linux-gnu
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-target/ci-smoke}
# --target keeps these flags off build scripts and proc macros (as cargo-fuzz does).
export RUSTFLAGS="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 \
-Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table \
-Cllvm-args=-sanitizer-coverage-trace-compares --cfg fuzzing -Cdebug-assertions \
-Coverflow-checks -Cforce-frame-pointers"
cargo +stable build --profile "$profile" --target "$triple" --bins
bin=$CARGO_TARGET_DIR/$triple/$profile
if [ "$profile" = dev ]; then bin=$CARGO_TARGET_DIR/$triple/debug; fi
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
failed=0
for t in $(sed -n 's/^name = "\([a-z_]*\)"$/\1/p' Cargo.toml | grep -v lacelab-fuzz); do
    mkdir -p "$scratch/corpus/$t" "$scratch/artifacts/$t"
    if "$bin/$t" "$scratch/corpus/$t" "seeds/$t" -max_total_time="$seconds" -max_len=65536 \
        -timeout="$timeout" -rss_limit_mb=2048 -print_final_stats=1 \
        -artifact_prefix="$scratch/artifacts/$t/" >"$scratch/$t.log" 2>&1; then
        runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$scratch/$t.log")
        echo "$t: ok, $runs executions"
    else
        echo "$t: FAILED"
        tail -n 40 "$scratch/$t.log"
        failed=1
    fi
done
exit "$failed"
