#!/usr/bin/env bash
# Presentation benchmark of the rating window: bakes the bundled experiment at SIZE (default
# 640x480) with LOOP seconds per stimulus (default 2), opens the window (1400×940, as a
# participant's) on an Xvfb server and prints the frame statistics: passes, pass times (median,
# p95, max ms), stimulus frames shown and skipped (both views alike), the shown fraction, the
# frames the views found decoded ahead, the frame bytes held at the end, the peak RSS and the
# window process's CPU time (user + system, all its threads; per pass, a figure that depends
# less than the pass times on what else the machine runs; Xvfb's own time is not in it).
#
# MODE `preview` (default): `lacelab session --preview` for SECONDS (default 20), the practice
# pair looping. MODE `session`: a whole four-trial session (the original method, four pairs,
# no practice, no break) typed through X11 by xdotool as a participant would, each trial watched
# SECONDS/4 before its ratings are typed; Enter on the done screen closes the window, so the
# statistics and the peak RSS cover the session, with four stimuli in the cache at its peak.
# BAKED=DIR uses the stimuli already baked in DIR/baked (same SIZE and LOOP) instead of baking.
# A benchmark, not a test: figures go into ARCHITECTURE.md with the command that gave them.
#
#   [BAKED=DIR] scripts/bench-window.sh [LACELAB_BINARY] [SIZE] [LOOP] [SECONDS] [MODE]
set -euo pipefail
bin=$(realpath "${1:-target/release/lacelab}")
size=${2:-640x480}
loop_s=${3:-2}
seconds=${4:-20}
mode=${5:-preview}
work=$(mktemp -d)
xvfb_pid=
app_pid=
cleanup() {
    [ -n "$app_pid" ] && kill "$app_pid" 2>/dev/null || true
    [ -n "$xvfb_pid" ] && kill "$xvfb_pid" 2>/dev/null || true
    rm -rf "$work"
}
trap cleanup EXIT
mkdir -p "$work/exp"
cp -r "$(dirname "$0")/../experiments/lace-curtain/." "$work/exp/"
if [ "$mode" = session ]; then
    sed -i -e 's/^method = "ura"/method = "original"\npairs_per_judge = 4/' \
        -e 's/^practice = .*/practice = []/' "$work/exp/experiment.toml"
fi
if [ -n "${BAKED:-}" ]; then
    ln -s "$(realpath "$BAKED/baked")" "$work/exp/baked"
fi
"$bin" bake "$work/exp" --quick --path accurate --size "$size" --loop-s "$loop_s" >/dev/null
export XDG_RUNTIME_DIR="$work"
Xvfb -displayfd 3 -screen 0 1400x1000x24 -nolisten tcp 3>"$work/display" 2>/dev/null &
xvfb_pid=$!
for _ in $(seq 100); do [ -s "$work/display" ] && break; sleep 0.1; done
export DISPLAY=":$(head -1 "$work/display")"

if [ "$mode" = preview ]; then
    /usr/bin/time -f "%U %S" -o "$work/cpu" \
        "$bin" session "$work/exp" --data "$work/data" --preview \
        --close-after "$seconds" --frame-stats "$work/stats.json" >/dev/null 2>&1
else
    /usr/bin/time -f "%U %S" -o "$work/cpu" \
        "$bin" session "$work/exp" --data "$work/data" --participant B1 \
        --frame-stats "$work/stats.json" >/dev/null 2>&1 &
    app_pid=$!
    win=
    for _ in $(seq 300); do
        win=$(xdotool search --name "rating session" 2>/dev/null | head -1 || true)
        [ -n "$win" ] && break
        sleep 0.2
    done
    [ -n "$win" ] || { echo "no rating window appeared" >&2; exit 1; }
    until xdotool windowfocus "$win" 2>/dev/null; do sleep 0.25; done
    # The stimulus check is over when the screen stops changing.
    last= still=0
    for _ in $(seq 240); do
        now=$(import -window root rgb:- 2>/dev/null | md5sum)
        if [ "$now" = "$last" ]; then still=$((still + 1)); else still=0; last=$now; fi
        [ "$still" -ge 4 ] && break
        sleep 0.25
    done
    xdotool key --delay 300 Tab Tab Tab Tab space Return
    for _ in $(seq 200); do [ -e "$work/data/B1.csv" ] && break; sleep 0.1; done
    xdotool key --delay 100 Return
    per=$(/usr/bin/python3 -c "print($seconds / 4)")
    keys=(3)
    for _ in $(seq 9); do keys+=(Down 3); done
    for _ in 1 2 3 4; do
        sleep "$per"
        xdotool key --delay 100 "${keys[@]}" Return
    done
    sleep 1
    xdotool key --delay 100 Return
    for _ in $(seq 300); do kill -0 "$app_pid" 2>/dev/null || break; sleep 0.1; done
    wait "$app_pid" || true
    app_pid=
    lines=$(($(wc -l <"$work/data/B1.csv") - 1))
    echo "session: $((lines / 10)) trials answered"
fi
/usr/bin/python3 - "$work/stats.json" "$size" "$loop_s" "$seconds" "$mode" "$work/cpu" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
cpu = sum(float(x) for x in open(sys.argv[6]).read().split()[-2:])
shown, skipped = s["stimulus_frames_shown"], s["stimulus_frames_skipped"]
frac = shown / (shown + skipped) if shown + skipped else float("nan")
print(f"{sys.argv[5]}: stimuli {sys.argv[2]}, {sys.argv[3]} s loop, {sys.argv[4]} s")
print(f"passes {s['frames']}: median {s['median_ms']} ms, p95 {s['p95_ms']} ms, max {s['max_ms']} ms")
print(f"CPU time of the window process {cpu:.1f} s (user + system), {1e3 * cpu / max(s['frames'], 1):.0f} ms per pass")
print(f"stimulus frames shown {shown}, skipped {skipped}: shown fraction {frac:.3f}")
if "ring_asked" in s:
    print(f"frames asked of the views' rings {s['ring_asked']}, not decoded ahead {s['ring_misses']}")
print(f"frames held at the end {s['frame_bytes'] / 1e6:.0f} MB, peak RSS {s['max_rss_kb'] / 1e3:.0f} MB")
PY
