#!/bin/bash
# Whole `locate` runs of two binaries alternated N times over the benchmark
# stream, each timed to the millisecond; then each one's median and the median
# of the per-pair ratios (NEW / BASE). The VM's speed moves between batches, so
# only figures of one batch are compared.
# Usage: docs/scripts/locate-pairs.sh BASE NEW N [HITS]   (HITS: fleet.ndjson)
# Make the stream with: target/release/beamfix bench locate --write-hits fleet.ndjson
#   (140,056 lines, 140,051 hits; docs/performance.md, tenth session).
# Figures: docs/performance.md, fifteenth session.
set -euo pipefail
base=$1 new=$2 n=$3 hits=${4:-fleet.ndjson}
config=$(dirname "$0")/../../config/beamfix.toml
out=$(mktemp)
for _ in $(seq 1 "$n"); do
  for b in "$base" "$new"; do
    s=$(date +%s%N)
    "$b" locate --config "$config" --input "$hits" --output /dev/null 2>/dev/null
    e=$(date +%s%N)
    echo -n "$(( (e - s) / 1000000 )) " >> "$out"
  done
  echo >> "$out"
done
lines=$(wc -l < "$hits")
python3 - "$out" "$lines" <<'PY'
import statistics as st, sys
rows = [list(map(int, l.split())) for l in open(sys.argv[1]) if l.strip()]
hits = int(sys.argv[2])
for name, col in (("base", 0), ("new", 1)):
    v = [r[col] for r in rows]
    m = st.median(v)
    print(f"{name}: {len(v)} runs, min {min(v)} ms, median {m:.0f} ms ({hits / m * 1000:.0f} lines/s), max {max(v)} ms")
ratios = [r[1] / r[0] for r in rows]
print(f"new / base: median of pairs {st.median(ratios):.3f}, new faster in {sum(r < 1 for r in ratios)} of {len(ratios)}")
PY
rm -f "$out"
