"""bench/winding_volume, the corpus benchmark's volume reference, against analytic volumes.

usage: winding_volume_check.py WINDING_VOLUME WORK_DIR

Each case is a soup written as OBJ; the reference must land within four of its own standard errors
(plus 1e-6 of it: the grid spans the soup's bounds, which may reach a hair past it) of the analytic
volume of { w > 1/2 }, and its error must be small enough to check a 1% claim with (a closed soup's
far cells are exact, so only its near cells are sampled).
"""
import json
import os
import subprocess
import sys

tool, work = sys.argv[1], sys.argv[2]
os.makedirs(work, exist_ok=True)

CUBE_FACES = [(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7), (0, 1, 5), (0, 5, 4),
              (1, 2, 6), (1, 6, 5), (2, 3, 7), (2, 7, 6), (3, 0, 4), (3, 4, 7)]


def cube(lo, hi):
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    v = [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0),
         (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)]
    return v, list(CUBE_FACES)


def write(name, parts):
    path = os.path.join(work, name + ".obj")
    with open(path, "w") as f:
        base = 1
        for v, faces in parts:
            for p in v:
                f.write("v %.17g %.17g %.17g\n" % p)
            for a, b, c in faces:
                f.write("f %d %d %d\n" % (base + a, base + b, base + c))
            base += len(v)
    return path


def reference(path, samples):
    out = subprocess.run([tool, path, str(samples), "1"], capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


failures = []


def check(name, parts, expected, samples, closed, most_relative_error):
    r = reference(write(name, parts), samples)
    err = abs(r["volume"] - expected)
    ok = (err <= 4 * r["stderr"] + 1e-6 * expected and r["closed"] == closed
          and r["stderr"] <= most_relative_error * expected)
    print("%-24s volume %.6f +- %.6f, analytic %.6f, closed %s: %s"
          % (name, r["volume"], r["stderr"], expected, r["closed"], "ok" if ok else "FAIL"))
    if not ok:
        failures.append(name)


# A closed cube whose faces lie off the grid's planes: only the cells its faces cross are sampled.
check("cube", [cube((0.013, 0.021, 0.007), (1.013, 1.021, 1.007))], 1.0, 6000, True, 0.003)
# Two cubes that interpenetrate (two closed parts, crossing faces): their union, 1 + 1 - 0.3375.
check("union", [cube((0, 0, 0), (1, 1, 1)), cube((0.5, 0.25, 0.1), (1.5, 1.25, 1.1))],
      2 - 0.5 * 0.75 * 0.9, 6000, True, 0.003)
# A cube inside a cube, turned inward: a cavity.
inner_v, inner_f = cube((0.3, 0.3, 0.3), (0.7, 0.7, 0.7))
check("cavity", [cube((0, 0, 0), (1, 1, 1)), (inner_v, [(a, c, b) for a, b, c in inner_f])],
      1 - 0.4 ** 3, 6000, True, 0.003)
# The cube with a single-sided card beside it: the soup is open, its far cells are sampled too, and
# the card (|w| < 1/2 on its own) adds no volume.
card = ([(1.5, 0.0, 0.0), (2.5, 0.0, 0.0), (2.0, 0.0, 1.0)], [(0, 1, 2)])
check("cube and card", [cube((0, 0, 0), (1, 1, 1)), card], 1.0, 6000, False, 0.03)

if failures:
    sys.exit("failed: " + ", ".join(failures))
