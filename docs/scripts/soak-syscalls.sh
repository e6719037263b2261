#!/bin/bash
# System calls a second of the daemon (perf's syscall tracepoints, over 5 s
# from t = 14 s of a 25-s `bench soak --rate 20000`). Needs perf (Debian's
# linux-perf) and tracefs.
# Usage: docs/scripts/soak-syscalls.sh [BINARY]   (default target/release/beamfix)
# Figures: docs/performance.md, fourteenth session.
set -euo pipefail
bin=${1:-target/release/beamfix}
"$bin" bench soak --rate 20000 --duration-s 25 --interval-s 25 > /dev/null 2>&1 &
soak=$!
sleep 14
daemon=$(pgrep -f "beamfix-soak-$soak" | head -1)
events=$(printf 'syscalls:sys_enter_%s,' sendto recvfrom epoll_wait futex write)
perf stat -e "${events%,}" -p "$daemon" -- sleep 5 2>&1 |
  awk '/syscalls:/ {gsub(",", "", $1); printf "%s %.0f/s\n", $2, $1 / 5}'
wait $soak
