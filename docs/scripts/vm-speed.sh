#!/bin/bash
# `locate` over the benchmark stream alternated N times with a fixed
# single-threaded reference load (sha256 of 256 MiB of zeros, in memory), each
# timed to the millisecond: when the VM slows down, the reference slows with
# `locate`, so the ratio of the two tells the machine's spells from the code's
# cost. Prints one line per round (ms: reference, locate; locate's lines/s)
# and the medians. Each locate line also gives the share of the machine's CPU
# time the hypervisor took (steal, from /proc/stat) over that locate run.
# Usage: docs/scripts/vm-speed.sh BINARY N [HITS]   (HITS: fleet.ndjson; see
# docs/scripts/locate-pairs.sh for how to make it). Figures: docs/performance.md,
# nineteenth session.
set -euo pipefail
bin=$1 n=$2 hits=${3:-fleet.ndjson}
config=$(dirname "$0")/../../config/beamfix.toml
lines=$(wc -l < "$hits")
out=$(mktemp)
# All CPU time and steal, in ticks, from the first line of /proc/stat.
cpu_ticks() { awk '/^cpu /{t=0; for (i=2;i<=NF;i++) t+=$i; print t, $9}' /proc/stat; }
for _ in $(seq 1 "$n"); do
  s=$(date +%s%N)
  head -c 268435456 /dev/zero | sha256sum > /dev/null
  read -r t0 st0 < <(cpu_ticks)
  m=$(date +%s%N)
  "$bin" locate --config "$config" --input "$hits" --output /dev/null 2>/dev/null
  e=$(date +%s%N)
  read -r t1 st1 < <(cpu_ticks)
  r=$(( (m - s) / 1000000 )) l=$(( (e - m) / 1000000 ))
  steal=$(( t1 > t0 ? (st1 - st0) * 100 / (t1 - t0) : 0 ))
  echo "$(date -u +%H:%M:%S) reference ${r} ms, locate ${l} ms ($(( lines * 1000 / l )) lines/s), steal ${steal} %" | tee -a "$out"
done
python3 - "$out" "$lines" <<'PY'
import statistics as st, sys, re
rows = [tuple(map(int, re.findall(r"(\d+) ms", l))) for l in open(sys.argv[1])]
ref, loc = st.median(r for r, _ in rows), st.median(l for _, l in rows)
print(f"medians: reference {ref:.0f} ms, locate {loc:.0f} ms ({int(sys.argv[2]) / loc * 1000:.0f} lines/s); "
      f"locate / reference {st.median(l / r for r, l in rows):.3f}")
PY
rm -f "$out"
