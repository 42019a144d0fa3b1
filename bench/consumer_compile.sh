#!/usr/bin/env bash
# What an application pays to include cleave/cleave.hpp: compiles a 5-line program that includes it and
# calls loadMesh, and one that includes only Eigen/Geometry and the standard headers cleave's headers
# use, with g++ -std=c++20 -c. Prints, for each, the instructions the compiler executed (valgrind's
# callgrind; exact, whatever the machine's load) and the median user time of N runs.
# usage: bench/consumer_compile.sh [N, default 5]   (from the source tree; needs valgrind)
set -euo pipefail
cd "$(dirname "$0")/.."
n=${1:-5}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
inc=(-I mesh/include -I volume/include -I sim/include -I src/include -I /usr/include/eigen3)
cat >"$work/app.cpp" <<'CPP'
#include <cleave/cleave.hpp>
int main() {
  auto m = cleave::mesh::loadMesh("x.off");
  return m ? 0 : 1;
}
CPP
printf '#include <%s>\n' Eigen/Geometry algorithm functional mutex string vector optional \
  span memory atomic array limits cmath iosfwd string_view new >"$work/eigen_std.cpp"
for f in app eigen_std; do
  valgrind --tool=callgrind --trace-children=yes --callgrind-out-file="$work/cg.$f.%p" \
    g++ -std=c++20 -c "${inc[@]}" "$work/$f.cpp" -o /dev/null 2>/dev/null
  ir=$(cat "$work"/cg.$f.* | awk '/^summary:/ {s += $2} END {printf "%.2f", s / 1e9}')
  times=$(for i in $(seq "$n"); do /usr/bin/time -f %U g++ -std=c++20 -c "${inc[@]}" "$work/$f.cpp" -o /dev/null 2>&1; done | sort -n)
  median=$(echo "$times" | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}')
  lines=$(g++ -std=c++20 -E "${inc[@]}" "$work/$f.cpp" | wc -l)
  printf '%-10s %6s G instructions  median user %5.2f s of %d  %d preprocessed lines\n' "$f" "$ir" "$median" \
    "$n" "$lines"
done
