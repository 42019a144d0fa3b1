# Makes data/scenes/cafe-table-and-glasses.glb, a scene as an artist would hand it over: Debian's
# sweethome3d-furniture cafe table (0.75 m across; its glTF extras say cleave_static) with a highball
# glass (15 cm) standing on its top and another held 1.6 m up, 2.5 cm off the first one's axis, each a
# named node (Table, StandingGlass, FallingGlass). The two OBJ models are first unzipped from
# /usr/share/sweethome3d/furniture/KatorLegaz.sh3f into /tmp/sh3:
#   unzip -o -q /usr/share/sweethome3d/furniture/KatorLegaz.sh3f 'katorlegaz/cafe-table/*' \
#     'katorlegaz/highball-glass/*' -d /tmp/sh3
#   blender -b --factory-startup --python data/scenes/cafe-table-and-glasses.py -- OUT.glb
import bpy, sys
from mathutils import Vector
out = sys.argv[sys.argv.index("--") + 1]
bpy.ops.wm.read_factory_settings(use_empty=True)
def imp(path, name, size, bottom_centre, props):
    before = set(bpy.data.objects)
    bpy.ops.wm.obj_import(filepath=path)
    new = [o for o in bpy.data.objects if o not in before]
    bpy.ops.object.select_all(action='DESELECT')
    for o in new: o.select_set(True)
    bpy.context.view_layer.objects.active = new[0]
    if len(new) > 1: bpy.ops.object.join()
    ob = bpy.context.view_layer.objects.active
    bpy.ops.object.transform_apply(location=True, rotation=True, scale=True)
    pts = [ob.matrix_world @ v.co for v in ob.data.vertices]
    lo = Vector([min(p[i] for p in pts) for i in range(3)]); hi = Vector([max(p[i] for p in pts) for i in range(3)])
    s = size / max(hi - lo)
    ob.name = name; ob.data.name = name
    ob.scale = (s, s, s)
    bpy.ops.object.transform_apply(location=False, rotation=False, scale=True)
    pts = [v.co for v in ob.data.vertices]
    lo = Vector([min(p[i] for p in pts) for i in range(3)]); hi = Vector([max(p[i] for p in pts) for i in range(3)])
    c = Vector(((lo.x + hi.x) / 2, (lo.y + hi.y) / 2, lo.z))
    for v in ob.data.vertices: v.co -= c
    ob.location = bottom_centre
    for k, v in props.items(): ob[k] = v
    return ob, hi.z - lo.z
d = "/tmp/sh3/katorlegaz/"
_, top = imp(d + "cafe-table/cafe-table.obj", "Table", 0.75, (0, 0, 0), {"cleave_static": True})
imp(d + "highball-glass/highball-glass.obj", "StandingGlass", 0.15, (0.12, 0.05, top), {})
imp(d + "highball-glass/highball-glass.obj", "FallingGlass", 0.15, (0.145, 0.05, 1.6), {})
bpy.ops.export_scene.gltf(filepath=out, export_format='GLB', export_extras=True, export_yup=True)
print("wrote", out)
