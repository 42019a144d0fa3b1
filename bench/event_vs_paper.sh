#!/bin/bash
# The paper's Table 1, 3 and 4 scenes (data/scenes/table*.json) run by cleave, each RUNS times (default
# 3), beside the paper's seconds per frame (i7-6700). Prints, per scene: fragments, pieces at the end,
# the median simulation seconds per frame (flight + peridynamics + rigid over the 60 fps frames), the
# paper's figure and the ratio, the median seconds per frame of all computing stages (shatter included),
# the median total seconds, and when the pieces came to rest, in seconds after the first contact ("-": not by
# the scene's end).
# usage: [SCENES=GLOB] bench/event_vs_paper.sh [RUNS]   (SCENES: which data/scenes/GLOB.json, default table*)
. "$(dirname "$0")/preamble.sh"
runs=${1:-3}
# The paper's seconds per frame (Tables 1, 3, 4). The camel stands in for the paper's horse.
declare -A paper=(
  [table1-cube]=0.012
  [table3-bunny-drop-10m]=0.010 [table3-camel-drop-10m]=0.016 [table3-duck-drop-10m]=0.011 [table3-cube-drop-10m]=0.006
  [table3-bunny-drop-20m]=0.017 [table3-camel-drop-20m]=0.023 [table3-duck-drop-20m]=0.024 [table3-cube-drop-20m]=0.011
  [table3-bunny-drop-10m-volumetric]=0.010
  [table4-bunny-ball-10ms]=0.007 [table4-bunny-ball-15ms]=0.013 [table4-bunny-ball-20ms]=0.029
  [table4-camel-ball-10ms]=0.011 [table4-camel-ball-15ms]=0.019 [table4-camel-ball-20ms]=0.032
)
printf '%-34s %5s %6s %11s %8s %7s %11s %8s %6s\n' scene frags pieces "s/frame" paper ratio "all s/frame" total rest
for scene in "$root"/data/scenes/${SCENES:-table*}.json; do
  name=$(basename "$scene" .json)
  for ((k = 0; k < runs; ++k)); do
    "$build/bin/cleave" run "$scene" --json >"$work/$name.$k.json"
  done
  python3 - "$work" "$name" "$runs" "${paper[$name]:-nan}" <<'PY'
import json, statistics, sys
work, name, runs, paper = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
reports = [json.load(open(f"{work}/{name}.{k}.json")) for k in range(runs)]
med = lambda key: statistics.median(r[key] for r in reports)
r = reports[0]
spf = med("seconds_per_frame")
ev = r.get("event", {})
rest = f"{ev['rest_time'] - ev['contact_time']:.2f}" if ev.get("at_rest") else "-"
print(f"{name:34s} {r['fragment_count']:5d} {r['pieces']:6d} {spf:11.5f} {paper:8.3f} {paper / spf:6.1f}x "
      f"{med('seconds_per_frame_all_stages'):11.5f} {med('total_seconds'):8.2f} {rest:>6s}")
PY
done
