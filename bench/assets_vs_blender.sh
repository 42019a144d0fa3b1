#!/bin/bash
# cleave shatter against Blender's Cell Fracture on real assets: MODELS models spread evenly over
# Debian's sweethome3d-furniture corpus (the sorted list of its 820 OBJ files, every k-th), each into
# PIECES pieces with seeds drawn uniformly in the bounding box by both (--uniform, seed 1), side by side.
#
# usage: bench/assets_vs_blender.sh [OUT_DIR] [MODELS=20] [PIECES=20] [RUNS=3]
# For each model it prints cleave's whole command, its fragment files written (median of RUNS),
# against Blender's fracture operator alone (one run; Blender's start-up and its OBJ import are not
# counted), both volume errors against
# the independent winding-number volume of the input (bench/winding_volume, 20,000 Monte Carlo samples,
# with its standard error), and both outputs' non-manifold and open edges (cleave's from the fragment
# files by ../shared/tools/meshcheck.py when it is there, else from the report; Blender's from bmesh).
# A summary follows: median times and their ratio, and how many models each gets within 1% (or within
# three standard errors of the sampling, where that is wider).
set -uo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${CLEAVE_BUILD_DIR:-$root/build}
out=${1:-$build/assets_vs_blender}
models=${2:-20}
pieces=${3:-20}
runs=${4:-3}
command -v blender >/dev/null || { echo "blender is not installed (apt-get install blender)" >&2; exit 1; }
meshcheck=$root/../shared/tools/meshcheck.py
# The independent checker needs numpy in Debian's Python (python3-numpy); without it the fragments'
# closedness comes from cleave's own report.
/usr/bin/python3 -c "import numpy" 2>/dev/null || { echo "python3-numpy is missing: cleave's edges from its report" >&2; meshcheck=; }
mkdir -p "$out"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

. "$root/bench/furniture_corpus.sh"
extract_furniture "$work"
total=$(wc -l <"$work/all")
stride=$((total / models))
awk -v s="$stride" -v m="$models" '(NR - 1) % s == 0 && n < m { print; n++ }' "$work/all" >"$work/list"
echo "$(wc -l <"$work/list") of $total models (every ${stride}th), $pieces pieces each" >&2

while read -r obj; do
  name=$(echo "${obj#"$work"/}" | tr '/' '_' | sed 's/\.obj$//')
  base="$out/$name"
  rm -rf "$base.frag" "$base".c*.json "$base.blender.json" "$base.meshcheck.json"
  # Every run writes its fragment files (the asset's look carried), as a user's does; the last stays.
  for i in $(seq "$runs"); do
    rm -rf "$base.frag"
    timeout 300 "$build/bin/cleave" shatter "$obj" --pieces "$pieces" --seed 1 --uniform --out "$base.frag" \
      --json "$base.c$i.json" --quiet 2>"$base.cleave.err"
  done
  [ -n "$meshcheck" ] && [ -f "$meshcheck" ] && [ -d "$base.frag" ] && /usr/bin/python3 "$meshcheck" --sum "$base.frag" >"$base.meshcheck.json"
  timeout 600 blender -b --factory-startup --python "$root/bench/blender_fracture.py" -- "$obj" "$pieces" 1 \
    "$base.blender.json" >"$base.blender.log" 2>&1
  timeout 600 "$build/bin/winding_volume" "$obj" 20000 1 >"$base.wn" 2>/dev/null
  echo "$name" >&2
done <"$work/list"

/usr/bin/python3 - "$out" "$work/list" "$work" "$runs" <<'PY'
import json, os, statistics, sys
out, listing, work, runs = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])

def load(path):
    try:
        return json.load(open(path))
    except Exception:
        return None

rows = []
print(f"{'model':58} {'tris':>7} {'cleave s':>9} {'blender s':>9} {'ratio':>6} {'cleave err':>10} "
      f"{'blender err':>11} {'sigma':>6} {'cleave nm/open':>14} {'blender nm':>10}")
for obj in open(listing).read().split():
    name = obj[len(work) + 1:].replace("/", "_")[:-4]
    base = os.path.join(out, name)
    c = [load(f"{base}.c{i}.json") for i in range(1, runs + 1)]
    b, wn, mc = load(base + ".blender.json"), load(base + ".wn"), load(base + ".meshcheck.json")
    if not wn or not wn.get("volume"):
        print(f"{name:58} no winding-number reference")
        continue
    ref, sigma = wn["volume"], wn["stderr"] / wn["volume"]
    ok = [r for r in c if r]
    ct = statistics.median(r["timings"]["total"] for r in ok) if ok else None
    cerr = ok[-1]["volume_sum"] / ref - 1 if ok else None
    if mc:
        cbad = sum(f.get("nonmanifold_edges", 0) + f.get("misoriented_edges", 0) for f in mc["fragments"])
        copen = sum(f.get("boundary_edges", 0) for f in mc["fragments"])
    elif ok:
        cbad, copen = None, sum(0 if f["closed"] else 1 for f in ok[-1]["fragments"])
    else:
        cbad = copen = None
    bt = b["seconds"] if b else None
    berr = b["volume_sum"] / ref - 1 if b else None
    bnm = b["nonmanifold_edges"] if b else None
    rows.append(dict(name=name, ct=ct, bt=bt, cerr=cerr, berr=berr, sigma=sigma, cbad=cbad, copen=copen, bnm=bnm))
    f = lambda x, fmt: "-" if x is None else format(x, fmt)
    print(f"{name:58} {wn['triangles']:7d} {f(ct, '9.3f')} {f(bt, '9.3f')} "
          f"{f(bt / ct if ct and bt else None, '6.1f')} {f(cerr, '+10.2%')} {f(berr, '+11.2%')} {sigma:6.2%} "
          f"{f(cbad, 'd'):>7}/{f(copen, 'd'):<6} {f(bnm, '10d')}")

both = [r for r in rows if r["ct"] is not None and r["bt"] is not None]
if both:
    cm = statistics.median(r["ct"] for r in both)
    bm = statistics.median(r["bt"] for r in both)
    print(f"\n{len(both)} models run by both: median cleave {cm:.3f} s (whole command), Blender {bm:.3f} s "
          f"(fracture operator): Blender / cleave = {bm / cm:.2f}")
    within = lambda e, s: e is not None and abs(e) <= max(0.01, 3 * s)
    print(f"volume within 1% (or 3 sigma of the reference): cleave {sum(within(r['cerr'], r['sigma']) for r in both)}"
          f" of {len(both)}, Blender {sum(within(r['berr'], r['sigma']) for r in both)} of {len(both)}")
    print(f"non-manifold or misoriented edges: cleave {sum(r['cbad'] or 0 for r in both)}, "
          f"Blender {sum(r['bnm'] or 0 for r in both)}; open edges in cleave's fragments "
          f"{sum(r['copen'] or 0 for r in both)}")
    print(f"refused or failed: cleave {sum(1 for r in rows if r['ct'] is None)}, "
          f"Blender {sum(1 for r in rows if r['bt'] is None)}")
PY
