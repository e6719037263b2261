#!/bin/bash
# `locate`'s speed sampled through the VM's spells: a batch every few minutes
# until a given time (UTC), each batch
#   - docs/scripts/vm-speed.sh BINARY 4 HITS (four rounds of the reference load
#     and `locate` to /dev/null, with the steal of each run),
#   - two runs of `locate` writing the fixes to a file on the root disk (the
#     same path, overwritten), each timed to the millisecond,
#   - one `bench locate` (the same stream made in process, into a counting sink),
# then a pause of PAUSE_S seconds (default 210). Writes to standard output;
# stop early by creating the file STOP (default /tmp/locate-spells.stop).
# Usage: docs/scripts/locate-spells.sh BINARY HITS UNTIL_HH:MM [PAUSE_S] [STOP]
# Make HITS with: BINARY bench locate --write-hits fleet.ndjson (140,056 lines).
# Tables from its output: docs/scripts/locate-spells-summary.py. Figures:
# docs/performance.md, twenty-first session.
set -euo pipefail
bin=$1 hits=$2 until=$3 pause_s=${4:-210} stop=${5:-/tmp/locate-spells.stop}
here=$(dirname "$0")
config=$here/../../config/beamfix.toml
lines=$(wc -l < "$hits")
fixes=$(mktemp -p "${TMPDIR:-/tmp}" locate-spells.XXXXXX.ndjson)
trap 'rm -f "$fixes"' EXIT
while [ ! -e "$stop" ] && [[ "$(date -u +%H:%M)" < "$until" ]]; do
  echo "== batch $(date -u +%H:%M:%S) load $(cut -d' ' -f1-3 /proc/loadavg)"
  bash "$here/vm-speed.sh" "$bin" 4 "$hits"
  for _ in 1 2; do
    s=$(date +%s%N)
    "$bin" locate --config "$config" --input "$hits" --output "$fixes" 2>/dev/null
    e=$(date +%s%N)
    echo "$(date -u +%H:%M:%S) locate to a file: $(( (e - s) / 1000000 )) ms ($(( lines * 1000000000 / (e - s) )) lines/s)"
  done
  "$bin" bench locate 2>&1 | tail -1 | sed "s/^/$(date -u +%H:%M:%S) /"
  sleep "$pause_s"
done
echo "== end $(date -u +%H:%M:%S)"
