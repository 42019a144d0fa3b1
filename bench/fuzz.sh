#!/usr/bin/env bash
# Runs each libFuzzer target (tests/fuzz) for SECONDS, from corpora seeded with real files, and sorts
# what it finds. Build first:
#   CLEAVE_BUILD_DIR=build-asan CLEAVE_SANITIZE=ON CLEAVE_FUZZ=ON .ci/bootstrap
# usage: bench/fuzz.sh [SECONDS per target, default 60] [BUILD folder, default build-asan] [OUT, default fuzz-out]
#        FUZZ_TARGETS="fuzz_scene" bench/fuzz.sh ... runs only the targets named (default: all three).
#
# Targets: fuzz_mesh (OFF, PLY, STL, OBJ, glTF, .glb, Collada and no extension, by the first byte),
# fuzz_scene (cleave run's scenes) and fuzz_pd_scene (cleave pd's scenes). fuzz_mesh runs assimp in
# its own process, as a library user with isolate_reader off would: libFuzzer's fork mode keeps going
# past assimp's own crashes, and each one is then replayed through `cleave info`, whose isolated
# reader must turn it into a one-line error. A finding is kept when it is not contained that way, or
# comes from cleave's own code (every crash of the two scene targets). Exit 1 when one is left.
# Prints per target: executions, executions per second, coverage (edges) and features reached.
set -uo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
build=${2:-build-asan}
out=${3:-fuzz-out}
# The replay uses the build's own CLI, or the plain build's when only the fuzz targets were built.
cleave_bin=${CLEAVE:-$build/bin/cleave}
[ -x "$cleave_bin" ] || cleave_bin=build/bin/cleave
targets=${FUZZ_TARGETS:-fuzz_mesh fuzz_scene fuzz_pd_scene}
for t in $targets; do
  case " fuzz_mesh fuzz_scene fuzz_pd_scene " in *" $t "*) ;; *) echo "fuzz.sh: unknown target $t" >&2; exit 2 ;; esac
  [ -x "$build/bin/$t" ] || { echo "fuzz.sh: $build/bin/$t is missing; build with CLEAVE_FUZZ=ON (see above)" >&2; exit 2; }
done
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=0:allocator_may_return_null=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
mkdir -p "$out"

# Seeds: small real files of every format, the first byte naming the extension as fuzz_mesh reads it
# (.off .ply .stl .obj .gltf .glb .dae, none).
seed_mesh() {
  local dir=$out/corpus/fuzz_mesh k=0 ext file
  mkdir -p "$dir"
  for ext in off ply stl obj gltf glb dae; do
    while IFS= read -r file; do
      { printf "\\$(printf '%03o' "$k")"; cat "$file"; } >"$dir/seed-$ext-$(basename "$file")"
    done < <(find "$build/corpus/cgal/data/meshes" /usr/share/assimp/models data/regressions -iname "*.$ext" \
               -size -48k 2>/dev/null | sort | head -12)
    k=$((k + 1))
  done
}
# The project's scenes, their meshes swapped for CGAL's 12-triangle cube: the parsers are the target,
# and the bunny's level set takes longer under the sanitizers than a fuzz input may.
seed_scenes() {
  local scenes=$out/corpus/fuzz_scene pd=$out/corpus/fuzz_pd_scene f
  mkdir -p "$scenes" "$pd"
  for f in data/scenes/*.json; do
    local dest
    if grep -q '"points"' "$f"; then dest=$pd; else dest=$scenes; fi
    sed -E 's#"(cgal|assimp):[^"]*"#"cgal:cube.off"#' "$f" >"$dest/$(basename "$f")"
  done
}
seed_mesh
seed_scenes

status=0
printf '%-14s %8s %10s %8s %8s %8s %s\n' target seconds execs exec/s cov ft findings
for t in $targets; do
  findings=$out/findings/$t
  mkdir -p "$findings"
  log=$out/$t.log
  extra=()
  # assimp crashes on some inputs inside this process; fork mode goes on past them.
  [ "$t" = fuzz_mesh ] && extra=(-fork=1 -ignore_crashes=1 -ignore_timeouts=1 -ignore_ooms=1)
  "$build/bin/$t" "$out/corpus/$t" -max_total_time="$seconds" -timeout=25 -rss_limit_mb=4096 -max_len=65536 \
    -print_final_stats=1 -artifact_prefix="$findings/" "${extra[@]}" >"$log" 2>&1
  # The last status line: "#N ... cov: C ft: F ..." (fork mode adds "exec/s: E").
  line=$(grep -E '^#[0-9]+.*cov: ' "$log" | tail -1)
  execs=$(grep -oE 'stat::number_of_executed_units: [0-9]+' "$log" | awk '{print $2}')
  [ -z "$execs" ] && execs=$(sed -E 's/^#([0-9]+).*/\1/' <<<"$line")
  cov=$(grep -oE 'cov: [0-9]+' <<<"$line" | awk '{print $2}')
  ft=$(grep -oE 'ft: [0-9]+' <<<"$line" | awk '{print $2}')
  rate=$(awk -v n="${execs:-0}" -v s="$seconds" 'BEGIN { printf "%.0f", n / s }')
  kept=0
  for f in "$findings"/crash-* "$findings"/timeout-* "$findings"/oom-* "$findings"/leak-*; do
    [ -e "$f" ] || continue
    if [ "$t" = fuzz_mesh ]; then
      # Replay through the CLI with the isolated reader, under the file's extension.
      exts=(off ply stl obj gltf glb dae "")
      k=$(($(od -An -tu1 -N1 "$f") % 8))
      replay=$(mktemp -d)/input${exts[$k]:+.${exts[$k]}}
      tail -c +2 "$f" >"$replay"
      timeout 120 "$cleave_bin" info "$replay" >/dev/null 2>"$replay.err"
      rc=$?
      if [ "$rc" -le 2 ] && [ "$(wc -l <"$replay.err")" -le 1 ]; then
        mv "$f" "$f.contained"
        continue
      fi
      echo "fuzz.sh: $f: cleave info exits $rc on it ($(head -c 200 "$replay.err"))" >&2
    fi
    kept=$((kept + 1))
  done
  printf '%-14s %8s %10s %8s %8s %8s %s\n' "$t" "$seconds" "${execs:-?}" "$rate" "${cov:-?}" "${ft:-?}" "$kept"
  [ "$kept" -gt 0 ] && status=1
done
contained=$(find "$out/findings" -name "*.contained" | wc -l)
echo "assimp crashes contained by the isolated reader (kept as *.contained): $contained"
exit $status
