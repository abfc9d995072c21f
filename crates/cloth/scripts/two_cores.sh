#!/usr/bin/env bash
# The 2-core speed-up beside what the machine gives two independent jobs, in alternated
# rounds: per round and workload, one process on 1 thread (t1), one on 2 threads (t2), and two
# 1-thread processes at once (tc, their mean). speed-up = t1/t2; the ceiling 2·t1/tc is the
# throughput of two independent copies against one; the solver's share of it is their ratio.
# On a shared VM both vary from minute to minute: compare them within a round.
# usage: crates/cloth/scripts/two_cores.sh [ROUNDS] [SHEET_FRAMES] [CURTAIN_FRAMES]
set -euo pipefail
rounds=${1:-6}
sheet_frames=${2:-600}
curtain_frames=${3:-150}
cd "$(dirname "$0")/../../.."
cargo build --release -q -p lacelab-cloth --example throughput
bin=target/release/examples/throughput
ms() { sed -n 's/.*ms_per_frame=\([0-9.]*\).*/\1/p'; }
printf '%-8s %5s %9s %9s %9s %8s %8s %6s\n' workload round t1_ms t2_ms tc_ms speedup ceiling share
for round in $(seq 1 "$rounds"); do
  for w in sheet curtain; do
    frames=$sheet_frames
    [ "$w" = curtain ] && frames=$curtain_frames
    # Alternate the order of the three runs from round to round.
    if [ $((round % 2)) -eq 1 ]; then order="one two copies"; else order="copies two one"; fi
    for run in $order; do
      case $run in
        one) t1=$("$bin" "$w" 1 "$frames" | ms) ;;
        two) t2=$("$bin" "$w" 2 "$frames" | ms) ;;
        copies)
          a=$(mktemp); b=$(mktemp)
          "$bin" "$w" 1 "$frames" >"$a" & pa=$!
          "$bin" "$w" 1 "$frames" >"$b" & pb=$!
          wait "$pa" "$pb"
          tc=$(awk -v x="$(ms <"$a")" -v y="$(ms <"$b")" 'BEGIN { print (x + y) / 2 }')
          rm -f "$a" "$b" ;;
      esac
    done
    awk -v w="$w" -v r="$round" -v t1="$t1" -v t2="$t2" -v tc="$tc" 'BEGIN {
      s = t1 / t2; c = 2 * t1 / tc
      printf "%-8s %5d %9.3f %9.3f %9.3f %7.2fx %7.2fx %6.2f\n", w, r, t1, t2, tc, s, c, s / c }'
  done
done
