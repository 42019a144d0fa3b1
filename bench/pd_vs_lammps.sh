#!/bin/bash
# cleave's PD engine against LAMMPS on LAMMPS's own peri/pmb example, side by side, with 1 and 2
# threads (LAMMPS: 1 and 2 MPI ranks). Prints wall times, ratios and the mean damage at steps 500/1000.
# usage: bench/pd_vs_lammps.sh        (needs: apt-get install lammps lammps-examples)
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
for n in 1 2; do
  read -r lt l5 l10 < <(lammps "$n")
  read -r ct c5 c10 < <(cleave "$n")
  python3 - "$n" "$lt" "$l5" "$l10" "$ct" "$c5" "$c10" <<'PY'
import sys
n, lt, l5, l10, ct, c5, c10 = sys.argv[1], *map(float, sys.argv[2:])
print(f"{n} thread(s): LAMMPS {lt:.2f} s (damage {l5:.4f} / {l10:.4f}), cleave {ct:.2f} s (damage {c5:.4f} / {c10:.4f}), "
      f"LAMMPS / cleave = {lt / ct:.2f}x")
PY
done
