#!/bin/bash
# Issue 25's figures for scenes of several objects that break (a world of bodies), on this machine,
# each run RUNS times (default 3), medians of the whole command's wall time (`total_seconds`):
#  - each demo of several objects in data/scenes/ (cafe-table-and-glasses from its glTF file) against
#    the single-object drop with the same total fragment count (its first object that breaks alone,
#    cut into as many fragments as the scene ended with, its lowest point 1 m above the ground, for
#    the same duration), and the ratio (the issue asks at most 3);
#    whether it came to rest, the worst switch's momentum and energy error, and the deepest piece below
#    the ground over its object's size;
#  - the cost of what is not hit: the shelf of glasses with 10 more glasses standing 20 m away, which
#    nothing reaches, against the shelf alone, over seeds 1 to SEEDS (default 5): the time ratio (the
#    issue asks at most 1.1), also over the seeds that cut the same glasses of the shelf with and
#    without the ten (a far body changes Bullet's floating-point path, and so which glasses the debris
#    reaches),
#    and the fragments (the 10 stay whole: one fragment each, never cut, never bonded).
# usage: [SCENES="shelf-of-glasses ..."] bench/world_scenes.sh [RUNS]   (SCENES: which of data/scenes;
#        default the scenes of several objects: the worlds, the model file, and the static, thrown and
#        secondary-fracture demos)
. "$(dirname "$0")/preamble.sh"
runs=${1:-3}
/usr/bin/python3 - "$build/bin/cleave" "$root" "$work" "$runs" "${SCENES-}" <<'PY'
import copy, json, os, statistics, subprocess, sys

cleave, root, work, runs = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])

def run(scene, name):
    path = f"{work}/{name}.json"
    with open(path, "w") as f:
        json.dump(scene, f)
    times, report = [], None
    for _ in range(runs):
        out = subprocess.run([cleave, "run", path, "--json"], capture_output=True, text=True)
        if out.returncode != 0:
            sys.exit(f"{name}: cleave exited {out.returncode}: {out.stderr.strip()}")
        report = json.loads(out.stdout)
        times.append(report["total_seconds"])
    return statistics.median(times), report

def load(name):
    with open(f"{root}/data/scenes/{name}.json") as f:
        scene = json.load(f)
    scene["outputs"] = {"fragments": False, "gltf": False, "frames": False}
    if "model" in scene and not scene["model"]["file"].startswith("/"):
        scene["model"]["file"] = f"{root}/data/scenes/{scene['model']['file']}"
    if "object" in scene:  # the single-object form, as a list
        scene["objects"] = [scene.pop("object")]
    for o in scene.get("objects", []):
        if "mesh" in o and not o["mesh"].startswith(("sweethome3d:", "cgal:", "assimp:", "/")):
            o["mesh"] = f"{root}/data/scenes/{o['mesh']}"
    return scene

def single(scene, fragments):
    # The first object that breaks, alone, as many fragments, its lowest point 1 m above the ground.
    s = copy.deepcopy(scene)
    if "model" in s:  # a scene from a model file: its first node that breaks
        s["objects"] = [{"mesh": s["model"]["file"], "node": first_node}]
        s.pop("model")
    first = next(o for o in s["objects"] if not o.get("static"))
    first = {k: v for k, v in first.items() if k not in ("velocity", "angular_velocity", "static")}
    first["position"] = [0, 0, 0]
    s["objects"] = [first]
    s.pop("impactors", None)
    s.pop("velocity", None)
    s["pd"] = {k: v for k, v in s.get("pd", {}).items() if k != "refracture_speed"}
    s["drop_height"] = 1.0
    s["seeding"] = {"count": fragments, "seed": 1}
    s.setdefault("ground", {"height": 0})
    return s

print(f"{'scene':24} {'fragments':>9} {'pieces':>6} {'scene s':>8} {'single s':>8} {'ratio':>6} "
      f"{'at rest':>7} {'switch err':>10} {'sink/size':>9}")
first_node = "StandingGlass"  # cafe-table-and-glasses.glb's first node that breaks
scenes = sys.argv[5].split() if len(sys.argv) > 5 and sys.argv[5] else [
    "shelf-of-glasses", "stack-of-plates", "cafe-table-and-glasses", "glass-onto-cafe-table", "ball-through-pane",
    "box-onto-box", "box-dropped-then-struck", "mug-onto-plate"]
sizes = {"stack-of-plates": 0.27, "mug-onto-plate": 0.27, "ball-through-pane": 0.6, "box-onto-box": 0.2, "box-dropped-then-struck": 0.2}
for name in scenes:
    scene = load(name)
    t_world, r = run(scene, name)
    n = r["fragment_count"]
    t_single, _ = run(single(scene, n), name + "-single")
    ev = r["event"]
    err = max([max(s["momentum_error"], s["energy_error"]) for s in ev["switches"]] or [0])
    size = sizes.get(name, 0.15)
    sink = max(0.0, -min(f["lowest_point"] for f in r["fragments"])) / size
    print(f"{name:24} {n:9d} {r['pieces']:6d} {t_world:8.2f} {t_single:8.2f} {t_world / t_single:6.2f} "
          f"{str(ev['at_rest']):>7} {err:10.1e} {sink:9.4f}")

# The cost of what is not hit. A far body still changes the world's floating-point path (Bullet orders
# the contacts of all its islands together), so one seed's outcome differs with and without the ten;
# the times are summed over seeds 1 to 5, each the median of RUNS runs.
scene = load("shelf-of-glasses")
glass = next(o for o in scene["objects"] if not o.get("static"))
crowd = copy.deepcopy(scene)
for k in range(10):
    extra = copy.deepcopy(glass)
    extra["position"] = [0.1 * k, 20.0, glass["size"] / 2]  # standing on the ground, 20 m away
    crowd["objects"].append(extra)
t_alone = t_crowd = t_same_alone = t_same_crowd = 0.0
cut_alone = cut_crowd = whole = same = 0
ten = {f"/objects/{len(scene['objects']) + k}" for k in range(10)}
seeds = int(os.environ.get("SEEDS", "5"))
for seed in range(1, seeds + 1):
    scene["seeding"]["seed"] = crowd["seeding"]["seed"] = seed
    ta, ra = run(scene, f"shelf-{seed}")
    tc, rc = run(crowd, f"shelf-and-10-{seed}")
    near = [f for f in rc["fragments"] if f["object"] not in ten]
    whole += len(rc["fragments"]) - len(near)
    # The same glasses cut (as many of the shelf's fragments: 20 per cut glass, one per whole one, bar
    # cells that split), so the same work beside the ten; the pieces may still differ.
    match = len(near) == ra["fragment_count"]
    print(f"  seed {seed}: alone {ta:.2f} s ({ra['fragment_count']} fragments, {ra['pieces']} pieces); "
          f"with the ten {tc:.2f} s ({len(near)} of the shelf's fragments){'' if match else ', other glasses cut'}")
    t_alone += ta
    t_crowd += tc
    cut_alone += ra["fragment_count"]
    cut_crowd += len(near)
    if match:
        same += 1
        t_same_alone += ta
        t_same_crowd += tc
print(f"shelf alone, seeds 1-{seeds}: {t_alone:.2f} s, {cut_alone} fragments; with 10 glasses nothing hits: "
      f"{t_crowd:.2f} s, {cut_crowd} of the shelf's fragments and {whole} of the ten's (each one whole glass); "
      f"ratio {t_crowd / t_alone:.3f}; over the {same} seeds that cut the same glasses: "
      f"{t_same_crowd / t_same_alone if same else float('nan'):.3f}")
PY
