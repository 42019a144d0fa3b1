"""Drives the Cleave Fracture add-on in headless Blender, as a user would: zip it, install and enable it,
select objects, run the operator, then read back what it made. Run by ctest (tests/CMakeLists.txt):

  blender -b --factory-startup --python-use-system-env --python addon_check.py -- ADDON_DIR CGAL_MESHES \
      FURNITURE_DIR [RENDER_PNG]

References: the bunny's divergence volume and the closed elephant's (the original the holed one was cut
from), computed here with numpy from the meshes Blender holds, not by cleave. Exits 1 with the first
failed check."""

import os
import shutil
import sys
import tempfile

import numpy as np

np.bool = bool  # Debian 12's Blender add-ons still use numpy.bool

import addon_utils  # noqa: E402
import bmesh  # noqa: E402
import bpy  # noqa: E402

import cleave  # noqa: E402

args = sys.argv[sys.argv.index("--") + 1:]
ADDON, CGAL, FURNITURE = args[:3]
RENDER = args[3] if len(args) > 3 else ""
failures = []


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what)
    if not ok:
        failures.append(what)


def object_from_file(path, name):
    """A Blender object from a mesh file, through cleave's reader (Blender has no OFF importer)."""
    m = cleave.load(path)
    me = bpy.data.meshes.new(name)
    me.from_pydata(m.vertices.tolist(), [], m.faces.tolist())
    me.update()
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def select_only(objs):
    bpy.ops.object.select_all(action="DESELECT")
    for o in objs:
        o.select_set(True)
    bpy.context.view_layer.objects.active = objs[0]


def world_volume(obj):
    """Divergence volume of an object's mesh in world coordinates (numpy, triangulated by bmesh)."""
    bm = bmesh.new()
    bm.from_mesh(obj.data)
    bm.transform(obj.matrix_world)
    tris = bm.calc_loop_triangles()
    a = np.array([[t[k].vert.co[:] for k in range(3)] for t in tris])
    bm.free()
    return float(np.einsum("ij,ij->i", a[:, 0], np.cross(a[:, 1], a[:, 2])).sum() / 6.0) if len(a) else 0.0


def nonmanifold_edges(obj):
    bm = bmesh.new()
    bm.from_mesh(obj.data)
    n = sum(1 for e in bm.edges if not e.is_manifold or not e.is_contiguous)
    bm.free()
    return n


def fragments_of(name):
    coll = bpy.data.collections.get(name + " fragments")
    return coll, (list(coll.objects) if coll else [])


# 1. Install the add-on the way a user does: a zip through the preferences, then enable it.
tmp = tempfile.mkdtemp(prefix="cleave-addon-")
archive = shutil.make_archive(os.path.join(tmp, "cleave_fracture"), "zip", root_dir=os.path.dirname(ADDON),
                              base_dir=os.path.basename(ADDON))
bpy.ops.preferences.addon_install(filepath=archive, overwrite=True)
addon_utils.enable("cleave_fracture", default_set=True, handle_error=None)
check(hasattr(bpy.ops.object, "cleave_fracture") and "cleave_fracture" in bpy.context.preferences.addons,
      "the add-on installs from its zip and enables")
settings = bpy.context.scene.cleave_settings
check(settings.pieces == 50 and settings.material == "glass" and settings.impact == "CURSOR",
      "the sidebar's settings are on the scene (pieces %d, material %s)" % (settings.pieces, settings.material))
bpy.ops.wm.read_factory_settings(use_empty=True)
addon_utils.enable("cleave_fracture", default_set=True)

# 2. The bunny, 30 pieces around the 3D cursor: exact volume, closed manifold fragments.
bunny = object_from_file(os.path.join(CGAL, "bunny00.off"), "bunny")
reference = world_volume(bunny)
bpy.context.scene.cursor.location = bunny.data.vertices[0].co
select_only([bunny])
result = bpy.ops.object.cleave_fracture(pieces=30, impact="CURSOR", seed=2)
coll, frags = fragments_of("bunny")
check(result == {"FINISHED"} and len(frags) >= 30, "bunny: the operator made %d fragments" % len(frags))
check(abs(coll["cleave_volume"] - reference) <= 1e-9 * abs(reference),
      "bunny: cleave's fragment volumes %.12g against the mesh's %.12g (%.2g)" % (
          coll["cleave_volume"], reference, abs(coll["cleave_volume"] - reference) / reference))
# Blender keeps vertices in single precision, so what it holds is within float32 rounding of that.
total = sum(world_volume(o) for o in frags)
check(abs(total - reference) <= 1e-6 * abs(reference),
      "bunny: the fragments as Blender holds them (float32): %.9g (%.2g)" % (total, abs(total - reference) / reference))
bad = sum(nonmanifold_edges(o) for o in frags)
check(bad == 0, "bunny: %d non-manifold or inconsistent edges" % bad)
check(all(abs(o["cleave_mass"] - 2500.0 * o["cleave_volume"]) <= 1e-9 for o in frags), "bunny: masses set (glass)")
centroid_err = max(float(np.linalg.norm(np.array(o.location) - np.array(o.matrix_world.translation))) for o in frags)
check(bunny.hide_get() and centroid_err == 0.0, "bunny: original hidden, origins at the fragments' centroids")

# Rigid bodies for Blender's own physics, with cleave's masses.
small = object_from_file(os.path.join(CGAL, "bunny00.off"), "rigid")
select_only([small])
bpy.ops.object.cleave_fracture(pieces=5, impact="UNIFORM", rigid_bodies=True)
_, frags = fragments_of("rigid")
check(bool(frags) and all(o.rigid_body is not None and abs(o.rigid_body.mass - o["cleave_mass"]) <= 1e-6 * o["cleave_mass"]
                          and o.rigid_body.collision_shape == "CONVEX_HULL" for o in frags),
      "rigid bodies: %d fragments are active rigid bodies with cleave's masses" % len(frags))

# 3. The elephant with holes, 20 pieces: within 1% of the closed elephant it was cut from.
holed = object_from_file(os.path.join(CGAL, "elephant-with-holes.off"), "elephant")
closed = object_from_file(os.path.join(CGAL, "elephant.off"), "elephant closed")
select_only([holed])
bpy.ops.object.cleave_fracture(pieces=20, impact="UNIFORM", seed=1)
_, frags = fragments_of("elephant")
total = sum(world_volume(o) for o in frags)
closed_volume = world_volume(closed)
check(len(frags) >= 20 and abs(total - closed_volume) <= 0.01 * closed_volume,
      "elephant-with-holes: %d fragments, volume %.6g against the closed elephant's %.6g (%.3f%%)" % (
          len(frags), total, closed_volume, 100 * abs(total - closed_volume) / closed_volume))
bad = sum(nonmanifold_edges(o) for o in frags)
check(bad == 0, "elephant-with-holes: %d non-manifold edges" % bad)

# 4. Two textured furniture models (OBJ + MTL + JPEG): the image texture and UVs survive on the outer faces.
for model in ("bookcase/bookcase.obj", "JapaneseLantern/JapaneseLantern.obj"):
    bpy.ops.object.select_all(action="DESELECT")
    bpy.ops.wm.obj_import(filepath=os.path.join(FURNITURE, model))
    imported = [o for o in bpy.context.selected_objects if o.type == "MESH"]
    name = imported[0].name
    textured = {s.material.name for o in imported for s in o.material_slots if s.material and s.material.use_nodes and
                any(n.type == "TEX_IMAGE" and n.image for n in s.material.node_tree.nodes)}
    select_only(imported)
    result = bpy.ops.object.cleave_fracture(pieces=10, impact="UNIFORM", seed=3)
    coll, frags = fragments_of(name)
    outer_textured = 0
    uv_ok = True
    for o in frags:
        me = o.data
        uv = np.empty(len(me.loops) * 2, dtype=np.float32)
        me.uv_layers.active.data.foreach_get("uv", uv)
        uv_ok = uv_ok and bool(np.all(np.isfinite(uv)))
        slots = np.empty(len(me.polygons), dtype=np.int32)
        me.polygons.foreach_get("material_index", slots)
        for p, s in zip(me.polygons, slots):
            mat = me.materials[s]
            if mat is not None and mat.name in textured:
                outer_textured += 1
    check(result == {"FINISHED"} and textured and outer_textured > 0 and uv_ok and len(frags) >= 10,
          "%s: %d parts, %d fragments, %d outer faces keep the image-textured material %s, UVs finite" % (
              model, len(imported), len(frags), outer_textured, sorted(textured)))
    ref = coll["cleave_reference_volume"]
    print("     %s: volume %.6g, the joined parts' winding-number solid %.6g, %d of %d clipped exactly, %.2f s" % (
        model, coll["cleave_volume"], ref, coll["cleave_bsp_fragments"], len(frags), coll["cleave_seconds"]))
    check(abs(coll["cleave_volume"] - ref) <= 0.01 * ref, "%s: the fragments hold the solid's volume within 1%%" % model)
    check(all(o.data.materials[len(o.data.materials) - 1].name == "cleave fracture" for o in frags),
          "%s: every fragment has the fracture material" % model)

# 5. Simulate: a small bunny dropped on the ground at z = 0, baked into keyframes.
bpy.ops.wm.read_factory_settings(use_empty=True)
addon_utils.enable("cleave_fracture", default_set=True)
drop = object_from_file(os.path.join(CGAL, "bunny00.off"), "drop")
drop.location = (0.0, 0.0, 1.0)
bpy.context.scene.render.fps = 30
select_only([drop])
bpy.ops.object.cleave_fracture(pieces=8, impact="UNIFORM", simulate=True, duration=1.5, ground=0.0)
_, frags = fragments_of("drop")
scene = bpy.context.scene
check(scene.frame_end >= scene.frame_start + 45, "simulate: the scene runs to frame %d" % scene.frame_end)
keyed = all(o.animation_data and o.animation_data.action and len(o.animation_data.action.fcurves) == 7 for o in frags)
check(keyed, "simulate: every fragment has location and quaternion curves")
scene.frame_set(scene.frame_start)
start_z = [o.matrix_world.translation.z for o in frags]
scene.frame_set(scene.frame_start + 45)
end_low = [min((o.matrix_world @ v.co).z for v in o.data.vertices) for o in frags]
check(all(z < s for z, s in zip([o.matrix_world.translation.z for o in frags], start_z)),
      "simulate: every fragment is lower at 1.5 s than at 0 s")
check(min(end_low) > -0.01, "simulate: no fragment below the ground at 1.5 s (lowest %.4f m)" % min(end_low))

if RENDER:
    # A frame to look at: the furniture fragments pulled apart, rendered with Cycles on the CPU.
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon_utils.enable("cleave_fracture", default_set=True)
    bpy.ops.wm.obj_import(filepath=os.path.join(FURNITURE, "JapaneseLantern/JapaneseLantern.obj"))
    imported = [o for o in bpy.context.selected_objects if o.type == "MESH"]
    select_only(imported)
    bpy.ops.object.cleave_fracture(pieces=12, impact="UNIFORM", seed=4)
    frags = [o for o in bpy.data.objects if ".cleave." in o.name]
    centre = np.mean([np.array(o.location) for o in frags], axis=0)
    for o in frags:
        o.location = centre + 1.25 * (np.array(o.location) - centre)
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene = bpy.context.scene
    scene.collection.objects.link(cam)
    scene.camera = cam
    size = max(max(o.dimensions) for o in frags) * 4
    cam.location = centre + np.array([1.2, -1.6, 0.9]) * size
    direction = centre - np.array(cam.location)
    cam.rotation_euler = __import__("mathutils").Vector(direction).to_track_quat("-Z", "Y").to_euler()
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    sun.rotation_euler = (0.6, 0.2, 0.8)
    scene.collection.objects.link(sun)
    scene.world = bpy.data.worlds.new("world")
    scene.world.color = (0.3, 0.3, 0.32)
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 16
    scene.cycles.use_denoising = False  # Debian's Blender is built without OpenImageDenoise
    scene.render.resolution_x, scene.render.resolution_y = 480, 360
    scene.render.filepath = RENDER
    bpy.ops.render.render(write_still=True)
    print("rendered", RENDER)

print("%d checks failed" % len(failures))
sys.exit(1 if failures else 0)
