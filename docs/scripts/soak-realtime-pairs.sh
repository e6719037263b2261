#!/bin/bash
# Alternated soaks of one binary with the ordinary policy and with
# --realtime-priority PRIO (the daemon's server.realtime_priority; the bench's
# own threads at the same priority), N pairs of DURATION_S each; prints each
# run's latency lines. Needs root (or CAP_SYS_NICE) for the real-time runs.
# Usage: docs/scripts/soak-realtime-pairs.sh N DURATION_S [PRIO] [BINARY]
# Figures: docs/performance.md, sixteenth session.
set -euo pipefail
n=$1 dur=$2 prio=${3:-10} bin=${4:-target/release/beamfix}
out=$(mktemp -d)
for i in $(seq "$n"); do
  for p in 0 "$prio"; do
    # One soak at a time: a daemon still draining would share the cores.
    while pgrep -f "beamfix-soak-" > /dev/null; do sleep 1; done
    "$bin" bench soak --rate 20000 --duration-s "$dur" --interval-s "$dur" \
      --realtime-priority "$p" > "$out/$i-$p.txt" 2>&1
    echo "== $(date -u +%H:%M:%S) pair $i, --realtime-priority $p"
    grep -aE '^hit-to-WebSocket|^the same from|^host:' "$out/$i-$p.txt"
  done
done
rm -rf "$out"
