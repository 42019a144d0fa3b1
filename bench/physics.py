#!/usr/bin/python3
"""The physics matrix of issue 24: drops and ball impacts on real meshes, several seeds, through
`cleave run`, with a table per run and a summary of the plausibility figures.

Usage: bench/physics.py CLEAVE [--out DIR] [--seeds N] [--objects bunny,camel,duck,box]
                        [--drops 2,5,10,20] [--balls 5,10,20] [--volumetric]
                        [--friction MU] [--cells N]

Per run: contact speed, the fastest piece at the switch to rigid bodies over the contact speed (drops)
or the ball's speed (balls), the horizontal centre-of-mass speed after the PD phase over the contact
speed (drops), the piece count, the largest piece's share of the mass, the energy balance error of the
PD phase and the wall time. The summary checks the issue's bounds: speed (1.5x drops, 1.2x balls),
drift (5%), monotone damage over the scene's severity, and the spread across seeds (CV <= 30% where
the mean count is at least 5). `--friction 0` runs the model without friction between fragments
(the behaviour before it), for a side-by-side table from one build.
"""
import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time

OBJECTS = {
    # name: (mesh, size in m, rotation in degrees)
    "bunny": ("cgal:bunny00.off", 0.3, [90, 0, 0]),
    "camel": ("cgal:camel.off", 0.3, [90, 0, 0]),
    "duck": ("assimp:Collada/duck.dae", 0.3, [0, 0, 0]),
    "box": (None, 0.3, [0, 0, 0]),
}


def scene(obj, kind, value, seed, mode, friction, cells):
    mesh, size, rotation = OBJECTS[obj]
    o = {"size": size, "rotation": rotation}
    if mesh:
        o["mesh"] = mesh
    else:
        o = {"primitive": "box", "dimensions": [0.3, 0.2, 0.1], "rotation": rotation}
    s = {
        "description": f"{obj} {kind} {value} seed {seed} {mode}",
        "object": o,
        "material": {"preset": "glass"},
        "ground": {"height": 0, "friction": 0.6, "restitution": 0.15},
        "seeding": {"seed": seed},
        "pd": {"mode": mode},
        "duration": 3,
        "frame_rate": 60,
        "outputs": {"frames": False, "gltf": False, "fragments": False},
    }
    if friction is not None:
        s["material"]["friction"] = friction
    if cells:
        s["seeding"]["count"] = cells
    if kind == "drop":
        s["drop_height"] = value
    else:
        s["drop_height"] = 0.0
        s["impactors"] = [{"radius": 0.05, "mass": 0.5, "position": [0.6, 0, 0.15], "velocity": [-value, 0, 0]}]
    return s


def run(cleave, out, s, name):
    path = os.path.join(out, name + ".json")
    with open(path, "w") as f:
        json.dump(s, f)
    t = time.monotonic()
    r = subprocess.run([cleave, "run", path, "--out", os.path.join(out, name), "--quiet"], capture_output=True, text=True)
    wall = time.monotonic() - t
    if r.returncode != 0:
        return {"name": name, "error": r.stderr.strip().splitlines()[-1] if r.stderr.strip() else f"exit {r.returncode}"}
    rep = json.load(open(os.path.join(out, name, "report.json")))
    e = rep["event"]
    masses = {}
    total = 0.0
    for fr in rep["fragments"]:
        masses[fr["piece"]] = masses.get(fr["piece"], 0.0) + fr["mass"]
        total += fr["mass"]
    after = next((w for w in e.get("switches", []) if w["name"] == "peridynamics to rigid"), None)
    drift = None
    if after and total > 0:
        p = after["momentum_after"]
        drift = math.hypot(p[0], p[1]) / total  # z is up in a scene
    return {
        "name": name,
        "contact": e["contact_speed"],
        "fastest": e["fastest_speed"],
        "drift": drift,
        "pieces": rep["pieces"],
        "cells": rep["fragment_count"],
        "largest": max(masses.values()) / total if total > 0 else None,
        "error": None,
        "pd_error": e["pd_energy_error"],
        "wall": wall,
        "piece_masses": sorted(masses.values(), reverse=True),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("cleave")
    ap.add_argument("--out", default="/tmp/cleave-physics")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--objects", default="bunny,camel,duck,box")
    ap.add_argument("--drops", default="2,5,10,20")
    ap.add_argument("--balls", default="5,10,20")
    ap.add_argument("--volumetric", action="store_true", help="also the 10 m drops and 10 m/s balls in volumetric mode")
    ap.add_argument("--friction", type=float, default=None, help="the material's fragment friction (default: the preset's)")
    ap.add_argument("--cells", type=int, default=0, help="a fixed cell count (default: Grady's law)")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    cases = []
    for obj in a.objects.split(","):
        for h in [float(x) for x in a.drops.split(",") if x]:
            cases.append((obj, "drop", h, "fragment"))
        for v in [float(x) for x in a.balls.split(",") if x]:
            cases.append((obj, "ball", v, "fragment"))
        if a.volumetric:
            cases.append((obj, "drop", 10.0, "volumetric"))
            cases.append((obj, "ball", 10.0, "volumetric"))
    rows = []
    print(f"{'run':34s} {'contact':>7s} {'fastest/ref':>11s} {'drift':>6s} {'pieces':>7s} {'largest':>7s} {'pd err':>8s} {'s':>6s}")
    for obj, kind, value, mode in cases:
        for seed in range(1, a.seeds + 1):
            name = f"{obj}-{kind}{value:g}-{mode}-s{seed}"
            r = run(a.cleave, a.out, scene(obj, kind, value, seed, mode, a.friction, a.cells), name)
            r.update({"object": obj, "kind": kind, "value": value, "mode": mode, "seed": seed})
            rows.append(r)
            if r["error"]:
                print(f"{name:34s} FAILED: {r['error']}")
                continue
            ref = r["contact"] if kind == "drop" else value
            r["ratio"] = r["fastest"] / ref if ref > 0 else float("nan")
            drift = f"{r['drift'] / r['contact']:6.1%}" if kind == "drop" and r["drift"] is not None else "     -"
            print(f"{name:34s} {r['contact']:7.2f} {r['ratio']:11.2f} {drift} {r['pieces']:7d} {r['largest']:7.1%} "
                  f"{r['pd_error']:8.1e} {r['wall']:6.1f}", flush=True)
    ok = [r for r in rows if not r["error"]]
    print("\nsummary")
    failures = len(rows) - len(ok)
    drops = [r for r in ok if r["kind"] == "drop"]
    balls = [r for r in ok if r["kind"] == "ball"]
    worst_drop = max((r["ratio"] for r in drops), default=float("nan"))
    worst_ball = max((r["ratio"] for r in balls), default=float("nan"))
    drifts = [r["drift"] / r["contact"] for r in drops if r["drift"] is not None and r["contact"] > 0]
    print(f"  runs {len(rows)}, failed {failures}")
    print(f"  speed: worst fastest/contact on drops {worst_drop:.2f} (bound 1.5), fastest/ball on balls {worst_ball:.2f} (bound 1.2)")
    if drifts:
        print(f"  drift: median {statistics.median(drifts):.1%}, worst {max(drifts):.1%} of the contact speed (bound 5%)")
    # Monotone damage and spread, per object, mode and kind.
    monotone_breaks = 0
    spread_breaks = 0
    for obj in a.objects.split(","):
        for kind in ("drop", "ball"):
            for mode in ("fragment", "volumetric"):
                group = sorted({r["value"] for r in ok if r["object"] == obj and r["kind"] == kind and r["mode"] == mode})
                if not group:
                    continue
                means, largest = [], []
                line = []
                for value in group:
                    rs = [r for r in ok if r["object"] == obj and r["kind"] == kind and r["mode"] == mode and r["value"] == value]
                    counts = [r["pieces"] for r in rs]
                    m = statistics.mean(counts)
                    cv = statistics.pstdev(counts) / m if m > 0 else 0
                    means.append(m)
                    largest.append(statistics.mean(r["largest"] for r in rs))
                    flag = ""
                    if m >= 5 and cv > 0.3:
                        spread_breaks += 1
                        flag = "!"
                    line.append(f"{value:g}: {m:.1f} pieces (CV {cv:.0%}{flag}, largest {largest[-1]:.0%})")
                for k in range(1, len(means)):
                    if means[k] < means[k - 1] or largest[k] > largest[k - 1]:
                        monotone_breaks += 1
                print(f"  {obj} {kind} {mode}: " + "; ".join(line))
    print(f"  monotone damage: {monotone_breaks} steps where the mean count fell or the largest share rose")
    print(f"  spread: {spread_breaks} scenes with a mean of 5+ pieces and a CV over 30%")
    with open(os.path.join(a.out, "physics.json"), "w") as f:
        json.dump(rows, f, indent=1)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
