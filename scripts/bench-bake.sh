#!/usr/bin/env bash
# Bake benchmark: bakes a copy of the bundled experiment (eight stimuli) at the standard
# settings (standard cloth, 640×480, the experiment's 6 s loop, realtime path) or as given, on
# whatever adapter wgpu finds (lavapipe on a machine without a GPU), and prints the bake's own
# speed record (DIR/speed.json): frames/s per path and adapter, drawn and with the cloth
# simulation, and the wall time of the whole run. A benchmark, not a test: figures go into
# ARCHITECTURE.md with the command that gave them.
#
#   scripts/bench-bake.sh [LACELAB_BINARY] [LOOP_S] [SIZE] [PATH]
#
# e.g. `scripts/bench-bake.sh target/release/lacelab 1` for a one-second loop of each stimulus.
set -euo pipefail
bin=${1:-target/release/lacelab}
loop_s=${2:-6}
size=${3:-640x480}
path=${4:-realtime}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/exp"
cp -r "$(dirname "$0")/../experiments/lace-curtain/." "$work/exp/"
rm -rf "$work/exp/baked"
start=$(date +%s.%N)
"$bin" bake "$work/exp" -o "$work/baked" --loop-s "$loop_s" --size "$size" --path "$path" >/dev/null
end=$(date +%s.%N)
/usr/bin/python3 - "$work/baked/speed.json" "$start" "$end" "$(nproc)" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
wall = float(sys.argv[3]) - float(sys.argv[2])
for p in s["paths"]:
    print(f"{p['path']} on {p['adapter']}: {p['frames']} frames of {p['stimuli']} stimuli, "
          f"{p['render_frames_per_s']:.2f} frames/s drawn, {p['frames_per_s']:.2f} frames/s "
          f"with the simulation (simulate {p['simulate_s']:.1f} s, render {p['render_s']:.1f} s)")
print(f"wall time {wall:.1f} s on {sys.argv[4]} cores")
PY
