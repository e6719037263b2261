#!/bin/bash
# CPU time a second of the daemon and of the bench process (sender and
# WebSocket client), and their context switches a second, over t = 15-35 s of
# a 40-s `bench soak --rate 20000`; then the soak's latency line.
# Usage: docs/scripts/soak-cpu.sh [BINARY]   (default target/release/beamfix)
# Figures: docs/performance.md, fourteenth session.
set -euo pipefail
bin=${1:-target/release/beamfix}
out=$(mktemp)
"$bin" bench soak --rate 20000 --duration-s 40 --interval-s 20 > "$out" 2>&1 &
soak=$!
sleep 15
daemon=$(pgrep -f "beamfix-soak-$soak" | head -1)
# utime + stime (clock ticks) and the context switches of every thread, per process.
snap() {
  for pid in $soak $daemon; do
    awk '{print $14+$15}' /proc/$pid/stat
    cat /proc/$pid/task/*/status | awk '/ctxt_switches/{s+=$2} END{print s}'
  done
}
a=($(snap)); sleep 20; b=($(snap))
wait $soak
tick_ms=$((1000 / $(getconf CLK_TCK)))
echo "bench $(( (b[0]-a[0])*tick_ms/20 )) ms/s CPU, $(( (b[1]-a[1])/20 )) cs/s; daemon $(( (b[2]-a[2])*tick_ms/20 )) ms/s CPU, $(( (b[3]-a[3])/20 )) cs/s"
grep -E '^hit-to-WebSocket|^engine snapshot steps' "$out"
rm -f "$out"
