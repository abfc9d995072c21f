#!/usr/bin/env bash
# Presentation benchmark of the rating window: bakes the bundled experiment at SIZE (default
# 640x480) with LOOP seconds per stimulus (default 2), opens `lacelab session --preview` in a
# WIDTHxHEIGHT window (default 1400x940, as a participant's) under Xvfb for SECONDS (default
# 20), and prints the frame statistics: passes, pass times (median, p95, max ms), stimulus
# frames shown and skipped (both views alike), the shown fraction, decoded frame bytes and peak
# RSS. A benchmark, not a test: figures go into ARCHITECTURE.md with the command that gave them.
#
#   scripts/bench-window.sh [LACELAB_BINARY] [SIZE] [LOOP] [SECONDS]
set -euo pipefail
bin=${1:-target/release/lacelab}
size=${2:-640x480}
loop_s=${3:-2}
seconds=${4:-20}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/exp"
cp -r "$(dirname "$0")/../experiments/lace-curtain/." "$work/exp/"
"$bin" bake "$work/exp" --quick --path accurate --size "$size" --loop-s "$loop_s" >/dev/null
export XDG_RUNTIME_DIR="$work"
xvfb-run -a -s "-screen 0 1400x1000x24" \
    "$bin" session "$work/exp" --data "$work/data" --preview \
    --close-after "$seconds" --frame-stats "$work/stats.json" >/dev/null 2>&1
/usr/bin/python3 - "$work/stats.json" "$size" "$loop_s" "$seconds" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
shown, skipped = s["stimulus_frames_shown"], s["stimulus_frames_skipped"]
frac = shown / (shown + skipped) if shown + skipped else float("nan")
print(f"stimuli {sys.argv[2]}, {sys.argv[3]} s loop, {sys.argv[4]} s window")
print(f"passes {s['frames']}: median {s['median_ms']} ms, p95 {s['p95_ms']} ms, max {s['max_ms']} ms")
print(f"stimulus frames shown {shown}, skipped {skipped}: shown fraction {frac:.3f}")
print(f"decoded frames held {s['frame_bytes'] / 1e6:.0f} MB, peak RSS {s['max_rss_kb'] / 1e3:.0f} MB")
PY
