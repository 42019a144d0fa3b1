"""cleave's Blender operator against Blender's own Cell Fracture, side by side in one Blender process, on
the same objects with the same cell counts. For each mesh it prints the wall time of each (transfer into
Blender included), the fragments' volume error against the reference and their non-manifold edges,
then the speed ratio.

  blender -b --factory-startup --python-use-system-env --python bench/blender_cell_fracture.py -- \
      ADDON_DIR CGAL_MESHES [NAME:CELLS | obj:PATH:CELLS ...]
                                        (default: bunny00.off:100 elephant-with-holes.off:50)

obj:PATH imports an OBJ (a sweethome3d-furniture model unzipped from its .sh3f) with Blender's importer
and joins its parts into one object, which both tools then fracture.

The reference volume is the divergence volume of the closed mesh (for elephant-with-holes, of the closed
elephant.off it was cut from), computed here with numpy; for furniture, which has no closed original,
the volume of the parts' winding-number solid (cleave's level set). Volumes are measured on what Blender holds
(single-precision vertices). PYTHONPATH must reach the cleave module (build/python)."""

import os
import sys
import time

import numpy as np

np.bool = bool  # Debian 12's Blender add-ons still use numpy.bool

import addon_utils  # noqa: E402
import bmesh  # noqa: E402
import bpy  # noqa: E402

import cleave  # noqa: E402

args = sys.argv[sys.argv.index("--") + 1:]
ADDON, CGAL = args[:2]
CASES = [a.split(":") for a in args[2:]] or [["bunny00.off", "100"], ["elephant-with-holes.off", "50"]]
CLOSED = {"elephant-with-holes.off": "elephant.off"}


def make_object(path, name):
    m = cleave.load(path)
    me = bpy.data.meshes.new(name)
    me.from_pydata(m.vertices.tolist(), [], m.faces.tolist())
    me.update()
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    return obj, m


def measure(objects):
    volume, bad = 0.0, 0
    for o in objects:
        bm = bmesh.new()
        bm.from_mesh(o.data)
        bm.transform(o.matrix_world)
        bmesh.ops.triangulate(bm, faces=bm.faces)
        a = np.array([[v.co[:] for v in f.verts] for f in bm.faces])
        if len(a):
            volume += float(np.einsum("ij,ij->i", a[:, 0], np.cross(a[:, 1], a[:, 2])).sum() / 6.0)
        bad += sum(1 for e in bm.edges if not e.is_manifold)
        bm.free()
    return volume, bad


def divergence(m):
    a, b, c = (m.vertices[m.faces[:, k]] for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def select_only(obj):
    bpy.ops.object.select_all(action="DESELECT")
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj


sys.path.insert(0, os.path.dirname(ADDON))
addon_utils.enable("object_fracture_cell", default_set=True)
addon_utils.enable(os.path.basename(ADDON), default_set=True)
rows = []
def furniture_object(path, name):
    bpy.ops.object.select_all(action="DESELECT")
    bpy.ops.wm.obj_import(filepath=path)
    parts = [o for o in bpy.context.selected_objects if o.type == "MESH"]
    bpy.context.view_layer.objects.active = parts[0]
    if len(parts) > 1:
        bpy.ops.object.join()
    obj = bpy.context.view_layer.objects.active
    obj.name = name
    return obj


for case in CASES:
    furniture = case[0] == "obj"
    name, cells = (case[1], int(case[2])) if furniture else (case[0], int(case[1]))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon_utils.enable("object_fracture_cell", default_set=True)
    addon_utils.enable(os.path.basename(ADDON), default_set=True)
    reference = None if furniture else divergence(cleave.load(os.path.join(CGAL, CLOSED.get(name, name))))

    obj = furniture_object(name, "cf") if furniture else make_object(os.path.join(CGAL, name), "cf")[0]
    select_only(obj)
    before = set(bpy.data.objects)
    t = time.perf_counter()
    bpy.ops.object.add_fracture_cell_objects(source={"VERT_OWN"}, source_limit=cells, source_noise=0.0,
                                             use_recenter=True, use_remove_original=False, collection_name="cf")
    cf_time = time.perf_counter() - t
    cf_objects = [o for o in bpy.data.objects if o not in before and o.type == "MESH"]
    cf_volume, cf_bad = measure(cf_objects)

    obj2 = furniture_object(name, "cleave") if furniture else make_object(os.path.join(CGAL, name), "cleave")[0]
    select_only(obj2)
    t = time.perf_counter()
    bpy.ops.object.cleave_fracture(pieces=cells, impact="UNIFORM", seed=1, hide_original=False)
    cl_time = time.perf_counter() - t
    coll = bpy.data.collections.get("cleave fragments")
    if coll is None:
        print("cleave refused %s" % name)
        continue
    if reference is None:
        reference = coll["cleave_reference_volume"]
    cl_volume, cl_bad = measure(coll.objects)
    cl_exact = abs(coll["cleave_volume"] - reference) / reference

    rows.append((os.path.basename(name), cells, len(cf_objects), cf_time, abs(cf_volume - reference) / reference,
                 cf_bad, len(coll.objects), cl_time, cl_exact, abs(cl_volume - reference) / reference, cl_bad))

print()
print("%-24s %5s | %-34s | %-52s | %s" % ("mesh", "cells", "Cell Fracture: n, s, vol err, bad", "cleave: n, s, vol err (double / in Blender), bad edges", "speed-up"))
for r in rows:
    print("%-24s %5d | %4d %8.2f s %9.2e %6d | %4d %8.2f s %9.2e / %9.2e %6d | %6.1fx" % (
        r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10], r[3] / r[7]))
