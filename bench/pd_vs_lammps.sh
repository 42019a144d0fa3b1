#!/bin/bash
# cleave's PD engine against LAMMPS on LAMMPS's own peri/pmb example, side by side, with 1 and 2
# threads (LAMMPS: 1 and 2 MPI ranks). Prints wall times, ratios and the mean damage at steps 500/1000.
# Each side runs RUNS times (default 5), the two interleaved, and the medians are compared: the machine's
# speed wanders. LAMMPS's time is its "Loop time" (the run alone); cleave's is its whole job, bonds
# and set-up included.
# usage: [RUNS=5] bench/pd_vs_lammps.sh        (needs: apt-get install lammps lammps-examples)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${CLEAVE_BUILD_DIR:-$root/build}
example=/usr/share/lammps/examples/peri/in.peri.pmb
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
[ -f "$example" ] || { echo "lammps-examples is not installed" >&2; exit 1; }
# The example with the mean damage printed every 100 steps.
awk '/^run/ { print "compute 2 all reduce ave c_1"; print "thermo_style custom step c_2"; print "thermo 100" } { print }' \
  "$example" >"$work/in.peri"

lammps() { # ranks -> "seconds damage500 damage1000"
  local cmd=(lmp -in in.peri -log none -echo none)
  if [ "$1" -gt 1 ]; then cmd=(mpirun --allow-run-as-root --oversubscribe -np "$1" "${cmd[@]}"); fi
  (cd "$work" && "${cmd[@]}" >"lmp$1.txt" 2>&1)
  awk '/^Loop time/ { t = $4 } $1 == 500 && NF == 2 { a = $2 } $1 == 1000 && NF == 2 { b = $2 } END { print t, a, b }' \
    "$work/lmp$1.txt"
}
cleave() { # threads -> "seconds damage500 damage1000"
  "$build/bin/cleave" pd "$root/data/scenes/lammps-peri-pmb.json" --threads "$1" --json "$work/c$1.json" >/dev/null
  python3 -c "import json,sys; j=json.load(open(sys.argv[1])); d=dict((s,v) for s,v in j['mean_damage']); print(j['wall_seconds'], d[500], d[1000])" "$work/c$1.json"
}
runs=${RUNS:-5}
for n in 1 2; do
  : >"$work/times$n.txt"
  for ((r = 0; r < runs; ++r)); do
    echo "$(lammps "$n") $(cleave "$n")" >>"$work/times$n.txt"
  done
  python3 - "$n" "$work/times$n.txt" <<'PY'
import statistics, sys
n, rows = sys.argv[1], [list(map(float, line.split())) for line in open(sys.argv[2])]
lt, l5, l10, ct, c5, c10 = (statistics.median(col) for col in zip(*rows))
ratios = ", ".join(f"{r[0] / r[3]:.1f}x" for r in rows)
print(f"{n} thread(s), median of {len(rows)}: LAMMPS {lt:.2f} s (damage {l5:.4f} / {l10:.4f}), "
      f"cleave {ct:.3f} s (damage {c5:.4f} / {c10:.4f}), LAMMPS / cleave = {lt / ct:.1f}x (runs: {ratios})")
PY
done
