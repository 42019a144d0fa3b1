#!/usr/bin/python3
"""Hostile inputs for cleave's readers and commands, made by mutating real files, and a verdict on each.

usage: bench/mutate.py [--count N] [--seed S] [--timeout T] [--out DIR] [--cleave BIN]

Each input is one seed file (CGAL's and assimp's models, one per format: OFF, OBJ, PLY in ASCII and
binary, STL, glTF, .glb, Collada) put through one mutation:
  - bytes flipped, a chunk cut out, the file truncated, or a chunk repeated;
  - a number replaced by nan, inf, -inf, 1e308, 0x41, -1, 1e-320 or 2147483647;
  - a line dropped or duplicated (text formats).
Every input runs `cleave info FILE --json J` and `cleave shatter FILE --pieces 4 --json J`. A run is
bad when it crashes (killed by a signal), hangs (past the timeout), exits with anything but 0, 1 or
2, prints more than one line on stderr on failure, writes a report holding NaN or Infinity, or, on
success, leaves temporary files behind. The summary lists each kind with the inputs that gave it, and
keeps those inputs in DIR/bad for replay. Deterministic for a given seed.
"""
import argparse
import json
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CGAL = os.path.join(ROOT, "build", "corpus", "cgal", "data", "meshes")  # unpacked by the build
SEEDS = [
    os.path.join(CGAL, "cube.off"),
    os.path.join(CGAL, "cube_quad.off"),
    os.path.join(CGAL, "colored_tetra.ply"),
    "/usr/share/assimp/models/OBJ/box.obj",
    "/usr/share/assimp/models/PLY/cube.ply",
    "/usr/share/assimp/models/PLY/cube_binary.ply",
    "/usr/share/assimp/models/STL/Spider_ascii.stl",
    "/usr/share/assimp/models/STL/triangle.stl",
    "/usr/share/assimp/models/glTF2/BoxTextured-glTF/BoxTextured.gltf",
    "/usr/share/assimp/models/glTF2/BoxTextured-glTF-Binary/BoxTextured.glb",
    "/usr/share/assimp/models/Collada/duck.dae",
]
NUMBERS = [b"nan", b"inf", b"-inf", b"1e308", b"0x41", b"-1", b"1e-320", b"2147483647", b"-2147483648", b"1e15"]
TEXT = (".off", ".obj", ".ply", ".stl", ".gltf", ".dae")


def mutate(data, rng, text):
    kinds = ["flip", "cut", "truncate", "repeat"] + (["number", "number", "line"] if text else [])
    kind = rng.choice(kinds)
    b = bytearray(data)
    if kind == "flip":
        for _ in range(rng.randint(1, 8)):
            i = rng.randrange(len(b))
            b[i] ^= 1 << rng.randrange(8)
    elif kind == "cut":
        i = rng.randrange(len(b))
        del b[i:i + rng.randint(1, 64)]
    elif kind == "truncate":
        del b[rng.randrange(len(b)):]
    elif kind == "repeat":
        i = rng.randrange(len(b))
        chunk = b[i:i + rng.randint(1, 256)]
        b[i:i] = chunk * rng.randint(2, 50)
    elif kind == "number":
        spans = [m.span() for m in re.finditer(rb"-?\d+(\.\d+)?(e-?\d+)?", bytes(b))]
        if spans:
            for _ in range(rng.randint(1, 3)):
                s, e = rng.choice(spans)
                b[s:e] = rng.choice(NUMBERS)
                spans = [m.span() for m in re.finditer(rb"-?\d+(\.\d+)?(e-?\d+)?", bytes(b))]
                if not spans:
                    break
    elif kind == "line":
        lines = bytes(b).split(b"\n")
        i = rng.randrange(len(lines))
        if rng.random() < 0.5:
            del lines[i]
        else:
            lines.insert(i, lines[i])
        b = bytearray(b"\n".join(lines))
    return bytes(b), kind


def has_nonfinite(path):
    try:
        text = open(path).read()
    except OSError:
        return False
    # Python's json writes NaN and Infinity bare; nlohmann's writes null for them. Look for both
    # spellings of a non-finite number outside strings.
    try:
        json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
    except ValueError:
        return True
    return re.search(r"(?<![\"\w])(-?nan|-?inf)(?![\"\w])", text, re.IGNORECASE) is not None


def run(cmd, timeout):
    try:
        p = subprocess.run(cmd, capture_output=True, timeout=timeout)
        return p.returncode, p.stderr.decode("utf-8", "replace")
    except subprocess.TimeoutExpired:
        return "timeout", ""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--count", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=60)
    ap.add_argument("--out", default=os.path.join(ROOT, "build", "mutate"))
    ap.add_argument("--cleave", default=os.path.join(ROOT, "build", "bin", "cleave"))
    a = ap.parse_args()
    seeds = [s for s in SEEDS if os.path.exists(s)]
    if not seeds:
        sys.exit("no seed files: run .ci/bootstrap (libcgal-demo, assimp-testmodels and the build)")
    rng = random.Random(a.seed)
    os.makedirs(os.path.join(a.out, "bad"), exist_ok=True)
    bad = {}
    counts = {"inputs": 0, "runs": 0, "exit0": 0, "exit1": 0, "exit2": 0}
    for n in range(a.count):
        seed = rng.choice(seeds)
        ext = os.path.splitext(seed)[1].lower()
        data, kind = mutate(open(seed, "rb").read(), rng, ext in TEXT)
        work = tempfile.mkdtemp(prefix="mutate-")
        try:
            # glTF's buffers and textures sit beside it: keep them there.
            for f in os.listdir(os.path.dirname(seed)):
                src = os.path.join(os.path.dirname(seed), f)
                if os.path.isfile(src) and f != os.path.basename(seed):
                    shutil.copy(src, work)
            name = "m%04d%s" % (n, ext)
            path = os.path.join(work, name)
            open(path, "wb").write(data)
            counts["inputs"] += 1
            for cmd in ("info", "shatter"):
                report = os.path.join(work, cmd + ".json")
                args = [a.cleave, cmd, path, "--json", report] + (["--pieces", "4", "--quiet"] if cmd == "shatter" else [])
                rc, err = run(args, a.timeout)
                counts["runs"] += 1
                why = None
                if rc == "timeout":
                    why = "hang"
                elif rc < 0:
                    why = "crash (signal %d)" % -rc
                elif rc not in (0, 1, 2):
                    why = "exit %d" % rc
                else:
                    counts["exit%d" % rc] += 1
                    lines = [l for l in err.splitlines() if l.strip() and not l.startswith("cleave: warning:")]
                    if rc != 0 and len(lines) != 1 and not (rc == 2 and len(lines) == 2 and "--help" in lines[1]):
                        why = "%d lines on stderr" % len(lines)
                    elif rc == 0 and has_nonfinite(report):
                        why = "NaN or Infinity in the report"
                    elif any(".tmp-" in f for f in os.listdir(work)):
                        why = "temporary file left"
                if why:
                    key = "%s: %s" % (cmd, why)
                    bad.setdefault(key, []).append("%s (%s of %s)" % (name, kind, os.path.basename(seed)))
                    shutil.copy(path, os.path.join(a.out, "bad", name))
        finally:
            shutil.rmtree(work, ignore_errors=True)
        if (n + 1) % 20 == 0:
            print("%d inputs, %d bad runs" % (n + 1, sum(len(v) for v in bad.values())), file=sys.stderr)
    print("%(inputs)d inputs, %(runs)d runs: exit 0 %(exit0)d, exit 1 %(exit1)d, exit 2 %(exit2)d" % counts)
    if not bad:
        print("no crash, no hang, no exit outside 0-2, no multi-line error, no NaN or Infinity, no temporary file")
    for key, inputs in sorted(bad.items()):
        print("%s: %d, e.g. %s" % (key, len(inputs), ", ".join(inputs[:5])))
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
