#!/bin/bash
# Per thread of the daemon and of the bench process: its name, its policy, its
# CPU time a second and its voluntary and involuntary context switches a second,
# over t = 10-20 s of a 30-s `bench soak --rate 20000`; then the soak's latency
# line. Usage: docs/scripts/soak-threads.sh [PRIO] [BINARY]
# (PRIO: --realtime-priority, 0 = ordinary; root for the real-time runs.)
# Figures: docs/performance.md, sixteenth session ("What it costs").
set -euo pipefail
prio=${1:-0} bin=${2:-target/release/beamfix}
out=$(mktemp)
"$bin" bench soak --rate 20000 --duration-s 30 --interval-s 30 \
  --realtime-priority "$prio" > "$out" 2>&1 &
soak=$!
sleep 10
daemon=$(pgrep -f "beamfix-soak-$soak" | head -1)
# pid tid name policy cpu-ticks voluntary involuntary, one line per thread.
snap() {
  for pid in $soak $daemon; do
    for t in /proc/$pid/task/*; do
      tid=$(basename "$t")
      echo "$pid $tid $(tr ' ' _ < "$t/comm") $(chrt -p "$tid" | awk -F': ' 'NR==1{p=$2} NR==2{print p "/" $2}' | tr ' ' _) \
        $(awk '{print $14+$15}' "$t/stat") \
        $(awk '/^voluntary_ctxt/{v=$2} /^nonvoluntary_ctxt/{n=$2} END{print v, n}' "$t/status")"
    done
  done
}
a=$(mktemp) b=$(mktemp)
snap > "$a"; sleep 10; snap > "$b"
tick_ms=$((1000 / $(getconf CLK_TCK)))
echo "process thread name policy/priority cpu_ms_per_s voluntary_per_s involuntary_per_s"
join -j 2 <(sort -k2 "$a") <(sort -k2 "$b") | awk -v t="$tick_ms" \
  '{printf "%s %s %s %s %d %.0f %.1f\n", $2, $1, $3, $4, ($11-$5)*t/10, ($12-$6)/10, ($13-$7)/10}' | sort -k1,1 -k2,2n
wait $soak
grep -aE '^hit-to-WebSocket' "$out"
rm -f "$out" "$a" "$b"
