#!/bin/bash
# Two cleave binaries side by side on a list of sweethome3d-furniture models, one model after the
# other (each model with the first binary, then the second), 20 pieces, seed 1: the same fragments
# or not, and where the time went, stage by stage.
#
# usage: bench/assets_ab.sh OLD_CLEAVE NEW_CLEAVE [LIST=bench/furniture_sample.txt] [OUT_DIR]
# LIST holds model paths relative to the unpacked corpus (bench/furniture_corpus.sh), one per line;
# the shipped one is 60 models: 40 that lost exact fragments at an earlier stop and 20 that did not.
# Prints per model the report's total seconds, the level set's seconds and the exact fragments for
# each binary, then the medians by stage, the median ratio of the totals, the exact fragments
# summed, and how many volume sums differ by more than 1e-6.
set -uo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
old=${1:?usage: bench/assets_ab.sh OLD_CLEAVE NEW_CLEAVE [LIST] [OUT_DIR]}
new=${2:?usage: bench/assets_ab.sh OLD_CLEAVE NEW_CLEAVE [LIST] [OUT_DIR]}
list=${3:-$root/bench/furniture_sample.txt}
out=${4:-$(mktemp -d)}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
. "$root/bench/furniture_corpus.sh"
extract_furniture "$work"
mkdir -p "$out"
i=0
while read -r rel; do
  [ -n "$rel" ] || continue
  i=$((i + 1))
  echo "$rel" >"$out/$i.name"
  j=0
  for bin in "$old" "$new"; do
    j=$((j + 1))
    timeout 120 "$bin" shatter "$work/$rel" --pieces 20 --seed 1 --json "$out/$i.$j.json" --quiet 2>"$out/$i.$j.err"
  done
done <"$list"

/usr/bin/python3 - "$out" <<'PY'
import glob, json, os, statistics, sys
out = sys.argv[1]
rows = []
for f in sorted(glob.glob(out + "/*.name"), key=lambda p: int(os.path.basename(p).split(".")[0])):
    i = os.path.basename(f).split(".")[0]
    runs = []
    for j in (1, 2):
        try:
            d = json.load(open(f"{out}/{i}.{j}.json"))
        except (OSError, ValueError):
            runs.append(None)
            continue
        stages = {s["name"]: s["seconds"] for s in d["stages"]}
        runs.append({"total": d["timings"]["total"], "load": stages.get("load", 0.0),
                     "solid": d["timings"]["solid"], "levelset": d["timings"]["levelset"],
                     "validate": d["timings"]["validate"], "fragments": len(d["fragments"]),
                     "exact": sum(x["method"] == "clip" for x in d["fragments"]), "volume": d["volume_sum"]})
    rows.append((open(f).read().strip().split("/")[-1], runs))
for name, runs in rows:
    cells = ["refused or failed" if r is None else "%6.2f s (level set %5.2f) %3d/%3d exact" %
             (r["total"], r["levelset"], r["exact"], r["fragments"]) for r in runs]
    print("%-34s %s | %s" % (name[:34], cells[0], cells[1]))
both = [runs for _, runs in rows if all(runs)]
print(f"\n{len(both)} of {len(rows)} models ran with both")
if both:
    for k, label in enumerate(("old", "new")):
        med = {s: statistics.median(r[k][s] for r in both) for s in ("total", "load", "solid", "levelset", "validate")}
        ex = sum(r[k]["exact"] for r in both)
        fr = sum(r[k]["fragments"] for r in both)
        print(f"{label}: median total {med['total']:.3f} s (load {med['load']:.3f}, solid {med['solid']:.3f}, "
              f"level set {med['levelset']:.3f}, validate {med['validate']:.3f}); sum "
              f"{sum(r[k]['total'] for r in both):.1f} s; exact {ex} of {fr}")
    print("median ratio new/old of the totals: %.3f" % statistics.median(r[1]["total"] / r[0]["total"] for r in both))
    moved = [abs(r[1]["volume"] / r[0]["volume"] - 1) for r in both if r[0]["volume"]]
    print("volume sums differing by more than 1e-6: %d (largest %.2g)" % (sum(m > 1e-6 for m in moved), max(moved)))
PY
