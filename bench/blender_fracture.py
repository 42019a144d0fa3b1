# Blender's Cell Fracture add-on on one mesh, headless, for bench/shatter_vs_blender.sh.
# usage: blender -b --factory-startup --python bench/blender_fracture.py -- MESH.off|MESH.obj PIECES SEED OUT.json
# Times the fracture operator alone (not Blender's start-up or the mesh import), with seeds drawn
# uniformly in the mesh's bounding box, and reports the fragments' volume sum and non-manifold edges.
# An OBJ goes through Blender's own importer (wm.obj_import), keeping the file's axes, and all its
# objects are joined into one, as a user would before Cell Fracture.
import json
import random
import sys
import time

import addon_utils
import bmesh
import bpy

args = sys.argv[sys.argv.index("--") + 1:]
mesh_path, piece_count, seed, report_path = args[0], int(args[1]), int(args[2]), args[3]


def read_off(path):
    words = []
    with open(path) as f:
        for line in f:
            words.extend(line.split("#", 1)[0].split())
    if not words[0].endswith("OFF"):
        raise SystemExit(path + ": not an OFF file")
    nv, nf = int(words[1]), int(words[2])
    at = 4
    verts = []
    for _ in range(nv):
        verts.append((float(words[at]), float(words[at + 1]), float(words[at + 2])))
        at += 3
    faces = []
    for _ in range(nf):
        n = int(words[at])
        faces.append(tuple(int(w) for w in words[at + 1:at + 1 + n]))
        at += 1 + n
    return verts, faces


def signed_volume(obj):
    bm = bmesh.new()
    bm.from_mesh(obj.data)
    bm.transform(obj.matrix_world)
    v = bm.calc_volume(signed=True)
    bm.free()
    return v


bpy.ops.wm.read_factory_settings(use_empty=True)
addon_utils.enable("object_fracture_cell", default_set=True)
if mesh_path.lower().endswith(".obj"):
    bpy.ops.wm.obj_import(filepath=mesh_path, forward_axis='Y', up_axis='Z')
    parts = [o for o in bpy.context.scene.objects if o.type == 'MESH']
    if not parts:
        raise SystemExit(mesh_path + ": no mesh objects")
    bpy.ops.object.select_all(action='DESELECT')
    for o in parts:
        o.select_set(True)
    bpy.context.view_layer.objects.active = parts[0]
    if len(parts) > 1:
        bpy.ops.object.join()
    obj = bpy.context.view_layer.objects.active
    bpy.ops.object.transform_apply(location=True, rotation=True, scale=True)
    obj.name = "object"
    verts = [tuple(v.co) for v in obj.data.vertices]
else:
    verts, faces = read_off(mesh_path)
    data = bpy.data.meshes.new("object")
    data.from_pydata(verts, [], faces)
    data.update()
    obj = bpy.data.objects.new("object", data)
    bpy.context.scene.collection.objects.link(obj)
bpy.context.view_layer.objects.active = obj
obj.select_set(True)
original = signed_volume(obj)

rng = random.Random(seed)
lo = [min(v[a] for v in verts) for a in range(3)]
hi = [max(v[a] for v in verts) for a in range(3)]
points = [tuple(lo[a] + rng.random() * (hi[a] - lo[a]) for a in range(3)) for _ in range(piece_count)]
cloud = bpy.data.meshes.new("seeds")
cloud.from_pydata(points, [], [])
cloud.update()
seeds = bpy.data.objects.new("seeds", cloud)
bpy.context.scene.collection.objects.link(seeds)
seeds.parent = obj

start = time.perf_counter()
bpy.ops.object.add_fracture_cell_objects(source={'VERT_CHILD'}, use_recenter=False, use_remove_original=False,
                                         recursion=0, use_smooth_faces=False, margin=0.0, use_sharp_edges=False,
                                         use_data_match=False)
seconds = time.perf_counter() - start

pieces = [o for o in bpy.context.scene.objects if o.name.startswith("object_cell")]
total = sum(signed_volume(o) for o in pieces)
nonmanifold = 0
for o in pieces:
    bm = bmesh.new()
    bm.from_mesh(o.data)
    nonmanifold += sum(1 for e in bm.edges if not e.is_manifold)
    bm.free()
with open(report_path, "w") as f:
    json.dump({"mesh": mesh_path, "pieces": piece_count, "fragments": len(pieces), "seconds": seconds,
               "triangles": sum(len(p.vertices) - 2 for p in obj.data.polygons),
               "volume_original": original, "volume_sum": total,
               "relative_error": (total - original) / original if original else None,
               "nonmanifold_edges": nonmanifold}, f, indent=1)
