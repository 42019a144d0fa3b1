# Sourced first by the bench scripts that run cleave in a scratch folder: strict mode; $root, the
# project's root; $build, its build folder ($CLEAVE_BUILD_DIR, default build/); and $work, a
# temporary folder removed when the script exits.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${CLEAVE_BUILD_DIR:-$root/build}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
