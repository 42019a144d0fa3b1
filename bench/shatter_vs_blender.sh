#!/bin/bash
# cleave shatter against Blender's Cell Fracture on the same mesh and piece count, side by side.
# usage: bench/shatter_vs_blender.sh [MESH.off] [PIECES] [RUNS]   (defaults: CGAL's bunny00.off, 100, 5)
# Prints both times (cleave: median of RUNS whole commands and of their fracture stages; Blender: the
# fracture operator alone, one run), the ratio, both volume errors and both non-manifold edge counts.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${CLEAVE_BUILD_DIR:-$root/build}
mesh=${1:-$build/corpus/cgal/data/meshes/bunny00.off}
pieces=${2:-100}
runs=${3:-5}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

for i in $(seq "$runs"); do
  "$build/bin/cleave" shatter "$mesh" --pieces "$pieces" --seed 1 --uniform --out "$work/frag" --json "$work/c$i.json" --quiet
done
if command -v blender >/dev/null; then
  blender -b --factory-startup --python "$root/bench/blender_fracture.py" -- "$mesh" "$pieces" 1 "$work/blender.json" \
    >"$work/blender.log" 2>&1 || { echo "blender failed:"; tail -5 "$work/blender.log"; exit 1; }
else
  echo "blender is not installed (apt-get install blender); cleave only" >&2
fi

python3 - "$work" "$runs" <<'PY'
import json, os, statistics, sys
work, runs = sys.argv[1], int(sys.argv[2])
c = [json.load(open(os.path.join(work, f"c{i}.json"))) for i in range(1, runs + 1)]
total = statistics.median(r["timings"]["total"] for r in c)
stages = statistics.median(sum(r["timings"][k] for k in ("seeds", "voronoi", "bsp", "clip")) for r in c)
last = c[-1]
ref = last["volume_reference"]["divergence"] or last["volume_reference"]["level_set"]
err = last["volume_sum"] / ref - 1
nonman = sum(0 if f["closed"] else 1 for f in last["fragments"])
print(f"mesh {os.path.basename(last['file'])}, {len(last['fragments'])} fragments from {last['cells']} cells")
print(f"cleave  whole command {total:.3f} s (median of {runs}), fracture stages {stages:.3f} s, "
      f"volume error {err:.2e}, open fragments {nonman}, re-extracted {last['fallbacks']}")
bp = os.path.join(work, "blender.json")
if os.path.exists(bp):
    b = json.load(open(bp))
    print(f"blender fracture operator {b['seconds']:.3f} s, {b['fragments']} fragments, volume error "
          f"{b['relative_error']:.2e}, non-manifold edges {b['nonmanifold_edges']}")
    print(f"ratio   blender / cleave whole command {b['seconds'] / total:.1f}x, "
          f"/ cleave fracture stages {b['seconds'] / stages:.1f}x")
PY
