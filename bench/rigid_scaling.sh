#!/bin/bash
# How the rigid phase's time grows with its bodies (issue 25's figures). Two families of scenes, each
# run RUNS times (default 3), the medians of the rigid stage's seconds, the peridynamics stage's and
# the whole command's (`total_seconds`: every stage, shatter included) printed per size:
#  - pieces: the default bunny (30 cm, glass) dropped from 10 m, with seeding.count = N fragments, for
#    4.5 s: the 1.43 s fall, then 3 s of rigid motion at 60 frames per second;
#  - impactors: the same bunny standing on the ground (26 fragments), under a rain of N balls (2 cm,
#    30 g) released 0.4 to 0.7 m above it at 3 m/s downwards, for 3 s.
# Then the slope of log(time) against log(bodies), and against log(hulls), by least squares, per
# family: 1 is linear.
# usage: [PIECES="125 250 500 1000 2000"] [IMPACTORS="25 50 100"] bench/rigid_scaling.sh [RUNS]
. "$(dirname "$0")/preamble.sh"
runs=${1:-3}
/usr/bin/python3 - "$build/bin/cleave" "$work" "$runs" "${PIECES-125 250 500 1000 2000}" "${IMPACTORS-25 50 100}" <<'PY'
import json, math, statistics, subprocess, sys

cleave, work, runs = sys.argv[1], sys.argv[2], int(sys.argv[3])
pieces = [int(x) for x in sys.argv[4].split()]
impactors = [int(x) for x in sys.argv[5].split()]

def base():
    return {
        "object": {"mesh": "cgal:bunny00.off", "size": 0.3, "rotation": [90, 0, 0]},
        "material": {"preset": "glass"},
        "ground": {"height": 0, "friction": 0.6, "restitution": 0.15},
        "pd": {"mode": "fragment"},
        "frame_rate": 60,
        "outputs": {"fragments": False, "gltf": False, "frames": False},
    }

def drop(n):
    s = base()
    s.update({"drop_height": 10, "seeding": {"count": n, "seed": 1}, "duration": 4.5})
    return s

def rain(n):
    s = base()
    s.update({"drop_height": 0, "seeding": {"count": 26, "seed": 1}, "duration": 3})
    side = math.ceil(math.sqrt(n))
    balls = []
    for k in range(n):
        i, j, layer = k % side, (k // side) % side, k // (side * side)
        balls.append({"radius": 0.02, "mass": 0.03,
                      "position": [-0.15 + 0.3 * (i + 0.5) / side, -0.15 + 0.3 * (j + 0.5) / side,
                                   0.4 + 0.05 * layer + 0.3 * ((7 * k) % 11) / 11],
                      "velocity": [0, 0, -3]})
    s["impactors"] = balls
    return s

def rigid_seconds(scene, name):
    path = f"{work}/{name}.json"
    with open(path, "w") as f:
        json.dump(scene, f)
    times, pd, total, bodies, hulls = [], [], [], 0, 0
    for _ in range(runs):
        out = subprocess.run([cleave, "run", path, "--json"], capture_output=True, text=True)
        if out.returncode != 0:
            sys.exit(f"{name}: cleave exited {out.returncode}: {out.stderr.strip()}")
        r = json.loads(out.stdout)
        seconds = {s["name"]: s["seconds"] for s in r["stages"]}
        times.append(seconds["rigid"]), pd.append(seconds["peridynamics"]), total.append(r["total_seconds"])
        bodies = r["pieces"] + len(scene.get("impactors", []))
        hulls = r["fragment_count"] + len(scene.get("impactors", []))
    return bodies, hulls, statistics.median(times), statistics.median(pd), statistics.median(total)

def slope(xs, ys):
    mx, my = statistics.mean(xs), statistics.mean(ys)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)

# bodies: the rigid bodies (pieces at the switch, which hold one hull per fragment, and balls);
# hulls: the convex shapes Bullet tests (fragments and balls).
def family(label, sizes, make):
    print(f"{label:>9} {'bodies':>7} {'hulls':>7} {'rigid s':>9} {'pd s':>9} {'total s':>9}")
    xb, xh, ys = [], [], []
    for n in sizes:
        bodies, hulls, t, pd, total = rigid_seconds(make(n), f"{label}-{n}")
        print(f"{n:>9} {bodies:>7} {hulls:>7} {t:>9.3f} {pd:>9.3f} {total:>9.3f}")
        xb.append(math.log(bodies)), xh.append(math.log(hulls)), ys.append(math.log(max(t, 1e-6)))
    if len(ys) > 1:
        print(f"{label}: slope of log(rigid s) against log(bodies) {slope(xb, ys):.2f}, against log(hulls) "
              f"{slope(xh, ys):.2f}")

if pieces:
    family("pieces", pieces, drop)
if impactors:
    family("impactors", impactors, rain)
PY
