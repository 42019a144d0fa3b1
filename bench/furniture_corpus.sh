# Sourced by the bench scripts: unpacks Debian's sweethome3d-furniture corpus (the zip archives
# /usr/share/sweethome3d/furniture/*.sh3f, 820 OBJ+MTL models) under DIR, one folder per archive, and
# writes DIR/all, the sorted list of its OBJ files. Exits the calling script when the package is missing.
extract_furniture() {
  local dir=$1 a d
  for a in /usr/share/sweethome3d/furniture/*.sh3f; do
    [ -f "$a" ] || { echo "sweethome3d-furniture is not installed (apt-get install sweethome3d-furniture)" >&2; exit 1; }
    d="$dir/$(basename "$a" .sh3f)"
    mkdir -p "$d" && unzip -q -o "$a" -d "$d"
  done
  find "$dir" -name '*.obj' | sort >"$dir/all"
}
