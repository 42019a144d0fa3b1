#!/bin/bash
# cleave shatter over Debian's sweethome3d-furniture corpus (820 textured OBJ+MTL models in the zip
# archives /usr/share/sweethome3d/furniture/*.sh3f), each into PIECES pieces, with a table per model
# and a summary against the issue's figures.
#
# usage: bench/assets.sh [OUT_DIR] [PIECES=20]
#   STRIDE=k   run every k-th model only (sorted by path; default 1: all)
#   OFFSET=j   starting from the j-th (0-based, below k; default 0): another sample of the same size
#   SHELL_RELATIVE=f  models refused for having no interior are run again with --shell f x diagonal
#                     (default 0.005; 0 turns the retry off)
#   TIMEOUT=s  seconds per run before it counts as a failure (default 120)
#   WRITE=0    time the shatter without writing the fragment files (default 1: each run writes its
#              fragments, with the asset's look carried, into a scratch folder, as a user's run does)
# For each model: triangles and parts (from the report), seconds by stage, fragments, exact (clip)
# fragments, cells split into several solids, the fragments' triangles, the volume sum against the
# winding-number volume of the input (bench/winding_volume: Monte Carlo, WN_SAMPLES samples (default
# 24000; WN_REFINE, default 4 x that, again where the volume is over 1% off and 3 sigma is over 1%
# too) stratified by a grid of near and far cells, exact where the soup is closed, the exact O(n)
# winding number of the repaired soup, independent of the pipeline's solid, fill and level set) and
# its sampling error, and the refusal with its reason.
set -uo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${CLEAVE_BUILD_DIR:-$root/build}
out=${1:-$build/assets}
pieces=${2:-20}
stride=${STRIDE:-1}
offset=${OFFSET:-0}
shell_rel=${SHELL_RELATIVE:-0.005}
timeout_s=${TIMEOUT:-120}
write=${WRITE:-1}
mkdir -p "$out/runs"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

. "$root/bench/furniture_corpus.sh"
extract_furniture "$work"
awk -v s="$stride" -v o="$offset" '(NR - 1) % s == o' "$work/all" >"$work/list"
echo "$(wc -l <"$work/list") models, $pieces pieces each" >&2

i=0
while read -r obj; do
  i=$((i + 1))
  name=$(echo "${obj#"$work"/}" | tr '/' '_' | sed 's/\.obj$//')
  json="$out/runs/$name.json"
  rm -f "$json" "$out/runs/$name.err" "$out/runs/$name.shell.json"
  files=()
  rm -rf "$work/fragments"
  [ "$write" = 1 ] && files=(--out "$work/fragments")
  start=$(date +%s.%N)
  timeout "$timeout_s" "$build/bin/cleave" shatter "$obj" --pieces "$pieces" --seed 1 --json "$json" --quiet \
    "${files[@]}" 2>"$out/runs/$name.err"
  rc=$?
  end=$(date +%s.%N)
  rm -rf "$work/fragments"
  echo "$rc $(echo "$end - $start" | bc)" >"$out/runs/$name.rc"
  timeout 600 "$build/bin/winding_volume" "$obj" "${WN_SAMPLES:-24000}" 1 >"$out/runs/$name.wn" 2>/dev/null
  # A volume more than 1% off a reference whose 3 sigma is over 1% too: the reference cannot tell, so
  # it is taken again with WN_REFINE samples (default 4 x WN_SAMPLES: half the sigma).
  if [ "$rc" = 0 ] && /usr/bin/python3 -c "
import json, sys
r, w = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
e = abs(r['volume_sum'] / w['volume'] - 1) if w['volume'] > 0 else 1
sys.exit(0 if e > 0.01 and 3 * w['stderr'] > 0.01 * w['volume'] else 1)" "$json" "$out/runs/$name.wn" 2>/dev/null; then
    timeout 1200 "$build/bin/winding_volume" "$obj" "${WN_REFINE:-$((4 * ${WN_SAMPLES:-24000}))}" 1 \
      >"$out/runs/$name.wn.refined" 2>/dev/null && mv "$out/runs/$name.wn.refined" "$out/runs/$name.wn"
  fi
  if [ "$rc" != 0 ] && grep -q "no interior" "$out/runs/$name.err" && [ "$shell_rel" != 0 ]; then
    diag=$(/usr/bin/python3 -c "import json,sys; print(json.load(open(sys.argv[1])).get('diagonal', 0))" "$out/runs/$name.wn" 2>/dev/null)
    if [ -n "$diag" ] && [ "$diag" != 0 ]; then
      t=$(/usr/bin/python3 -c "print($diag * $shell_rel)")
      timeout "$timeout_s" "$build/bin/cleave" shatter "$obj" --pieces "$pieces" --seed 1 --shell "$t" \
        --json "$out/runs/$name.shell.json" --quiet 2>"$out/runs/$name.shell.err"
    fi
  fi
  [ $((i % 20)) = 0 ] && echo "$i done" >&2
done <"$work/list"

/usr/bin/python3 - "$out" <<'PY'
import glob, json, os, statistics, sys
out = sys.argv[1]
rows, refused, failed = [], [], []
for rc_path in sorted(glob.glob(os.path.join(out, "runs", "*.rc"))):
    name = os.path.basename(rc_path)[:-3]
    base = os.path.join(out, "runs", name)
    rc, wall = open(rc_path).read().split()
    rc, wall = int(rc), float(wall)
    wn = None
    try:
        wn = json.load(open(base + ".wn"))
    except Exception:
        pass
    if rc != 0:
        err = open(base + ".err").read().strip().splitlines()
        why = err[-1] if err else f"exit {rc}"
        shell = None
        if os.path.exists(base + ".shell.json"):
            try:
                shell = json.load(open(base + ".shell.json"))
            except Exception:
                shell = None
        (refused if rc in (1, 2) else failed).append((name, why, shell))
        continue
    r = json.load(open(base + ".json"))
    f = r["fragments"]
    exact = sum(x["method"] == "clip" for x in f)
    bad = sum(1 for x in f if not x["closed"])
    ref = wn["volume"] if wn else None
    err = (r["volume_sum"] / ref - 1) if ref else None
    sig = (wn["stderr"] / ref) if ref else None
    t = r["timings"]
    rows.append(dict(name=name, tris=r["solid"]["triangles"], wall=wall, total=t["total"], solid=t.get("solid", 0),
                     levelset=t["levelset"], validate=t["validate"], frags=len(f), exact=exact, bad=bad,
                     split=r.get("cells_split", 0), err=err, sig=sig,
                     written=sum(x["triangles"] for x in f), mesher=r.get("mesher_triangles", 0),
                     extracted=r.get("extracted_triangles", 0)))
with open(os.path.join(out, "assets.tsv"), "w") as tsv:
    tsv.write("model\ttriangles\twall_s\ttotal_s\tsolid_s\tlevelset_s\tvalidate_s\tfragments\texact\topen\tcells_split\tvolume_vs_winding\tsampling_sigma\ttriangles_out\n")
    for x in rows:
        err = "" if x["err"] is None else f"{x['err']:+.4f}"
        sig = "" if x["sig"] is None else f"{x['sig']:.4f}"
        tsv.write(f"{x['name']}\t{x['tris']}\t{x['wall']:.3f}\t{x['total']:.3f}\t{x['solid']:.3f}\t{x['levelset']:.3f}\t"
                  f"{x['validate']:.3f}\t{x['frags']}\t{x['exact']}\t{x['bad']}\t{x['split']}\t{err}\t{sig}\t"
                  f"{x['written']}\n")
    for name, why, shell in refused + failed:
        tsv.write(f"{name}\trefused\t{why}\t{'shell: %d fragments' % len(shell['fragments']) if shell else ''}\n")
n = len(rows) + len(refused) + len(failed)
frags = sum(x["frags"] for x in rows)
exact = sum(x["exact"] for x in rows)
walls = sorted(x["wall"] for x in rows)
def pct(p):
    return walls[min(len(walls) - 1, int(p * len(walls)))] if walls else float("nan")
# Within 1% of the winding-number volume, or within three sampling sigmas of it (the Monte Carlo
# estimate itself is only that good).
checked = [x for x in rows if x["err"] is not None]
within = sum(1 for x in checked if abs(x["err"]) <= max(0.01, 3 * x["sig"]))
shelled = sum(1 for _, _, s in refused if s)
print(f"models {n}: shattered {len(rows)} ({100 * len(rows) / max(n, 1):.1f}%), refused {len(refused)}, failed {len(failed)}"
      f"; of the refused, {shelled} shatter with --shell")
print(f"fragments {frags}: exact {exact} ({100 * exact / max(frags, 1):.1f}%), open {sum(x['bad'] for x in rows)}, "
      f"cells split into solids {sum(x['split'] for x in rows)}")
print(f"fragment triangles {sum(x['written'] for x in rows)}; re-extracted ones simplified from "
      f"{sum(x['mesher'] for x in rows)} to {sum(x['extracted'] for x in rows)}")
print(f"volume within 1% (or 3 sigma) of the winding-number volume: {within} of {len(checked)} "
      f"({100 * within / max(len(checked), 1):.1f}%)")
if walls:
    print(f"whole command: median {statistics.median(walls):.2f} s, 95th percentile {pct(0.95):.2f} s, worst {walls[-1]:.2f} s")
    print(f"level set: median {statistics.median(x['levelset'] for x in rows):.2f} s; solid: median "
          f"{statistics.median(x['solid'] for x in rows):.3f} s")
reasons = {}
for _, why, _ in refused + failed:
    key = why.split(": ", 1)[-1][:60]
    reasons[key] = reasons.get(key, 0) + 1
for k, v in sorted(reasons.items(), key=lambda kv: -kv[1]):
    print(f"  refused x{v}: {k}")
print(f"table: {os.path.join(out, 'assets.tsv')}")
PY
