#!/usr/bin/env python3
"""The tables of docs/performance.md's twenty-first session from the output of
docs/scripts/locate-spells.sh (or a raw file that holds it): one row a batch,
then how many runs reached 200,000 lines/s and their median, for `locate` to
/dev/null, `locate` to a file and `bench locate`.

Usage: docs/scripts/locate-spells-summary.py LOG [--skip HH:MM,HH:MM] [--between HH:MM-HH:MM]
(--skip: batches, by their start, to list but not count; --between: only the
batches that start in that span, both ends included.)
"""
import argparse
import re
import statistics as st

TARGET = 200_000

ap = argparse.ArgumentParser()
ap.add_argument("log")
ap.add_argument("--skip", default="", help="batch starts (HH:MM) not counted")
ap.add_argument("--between", default="00:00-23:59", help="HH:MM-HH:MM")
args = ap.parse_args()
first, last = args.between.split("-")
skip = {s for s in args.skip.split(",") if s}

batches, cur = [], None
for line in open(args.log):
    m = re.match(r"== batch (\d\d:\d\d)", line)
    if m and not first <= m.group(1) <= last:
        cur = None
        continue
    if m:
        cur = {"t": m.group(1), "ref": [], "loc": [], "steal": [], "file": [], "bench": None}
        batches.append(cur)
        continue
    if cur is None:
        continue
    m = re.match(r"\d\d:\d\d:\d\d reference (\d+) ms, locate \d+ ms \((\d+) lines/s\)(, steal (\d+) %)?", line)
    if m:
        cur["ref"].append(int(m.group(1)))
        cur["loc"].append(int(m.group(2)))
        if m.group(4):
            cur["steal"].append(int(m.group(4)))
        continue
    m = re.match(r"\d\d:\d\d:\d\d locate to a file: \d+ ms \((\d+) lines/s\)", line)
    if m:
        cur["file"].append(int(m.group(1)))
        continue
    m = re.search(r"^\d\d:\d\d:\d\d locate \(\w+\):.* in [\d.]+ s: (\d+) hits/s", line)
    if m:
        cur["bench"] = int(m.group(1))

k = lambda v: f"{round(v / 1000)}k"
print("| batch (UTC) | reference, ms | `locate` to /dev/null, lines/s | steal | to a file, lines/s | `bench locate`, hits/s |")
print("|---|---|---|---|---|---|")
counted = {"locate --output /dev/null": [], "locate --output FILE": [], "bench locate": []}
for b in batches:
    if not b["loc"]:
        continue
    left_out = b["t"] in skip
    steal = f"{min(b['steal'])}-{max(b['steal'])} %" if b["steal"] else "-"
    print(f"| {b['t']}{' (not counted)' if left_out else ''} | {min(b['ref']):,}-{max(b['ref']):,} | "
          f"{', '.join(map(k, b['loc']))} | {steal} | {', '.join(map(k, b['file']))} | "
          f"{k(b['bench']) if b['bench'] else '-'} |")
    if not left_out:
        counted["locate --output /dev/null"] += b["loc"]
        counted["locate --output FILE"] += b["file"]
        counted["bench locate"] += [b["bench"]] if b["bench"] else []
n_batches = sum(1 for b in batches if b["loc"] and b["t"] not in skip)
batch_ok = sum(1 for b in batches if b["loc"] and b["t"] not in skip and st.median(b["loc"]) >= TARGET)
print(f"\n| over the {n_batches} batches counted | runs | at {TARGET:,} or more | median | range |")
print("|---|---:|---:|---:|---|")
for name, v in counted.items():
    if v:
        ok = sum(x >= TARGET for x in v)
        print(f"| `{name}` | {len(v)} | {ok} ({100 * ok / len(v):.0f} %) | {st.median(v):,.0f} | {min(v):,}-{max(v):,} |")
print(f"\nBatches whose `locate --output /dev/null` median is at {TARGET:,} or more: {batch_ok} of {n_batches}.")
