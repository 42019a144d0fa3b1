"""Cleave Fracture: shatters the selected mesh objects with cleave (the Python module of the cleave
package) into closed fragments that sum to the object's volume, keeping its materials and UVs on the
outer faces and giving the fracture faces their own material. With "Simulate", cleave's drop (flight,
peridynamics, rigid bodies) is baked into keyframes, so the scene plays with nothing else to set up.

Blender units are taken as metres. Install: Edit > Preferences > Add-ons > Install (this folder zipped),
or addon_utils.enable("cleave_fracture") with the folder on the add-on path.
"""

bl_info = {
    "name": "Cleave Fracture",
    "author": "the cleave authors",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "Object > Quick Effects > Cleave Fracture; View3D > Sidebar > Cleave",
    "description": "Exact Voronoi fracture of real meshes (open, overlapping, textured) with cleave",
    "category": "Object",
}

import threading
import time

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

FRACTURE_MATERIAL = "cleave fracture"


def _cleave():
    try:
        import cleave
    except ImportError as e:  # the add-on works only with the cleave package installed
        raise RuntimeError("the Python module cleave is not installed (%s)" % e)
    return cleave


def _material_items(self, context):
    try:
        return [(m["name"], m["name"], m["source"]) for m in _cleave().materials()]
    except RuntimeError:
        return [("glass", "glass", "")]


def object_arrays(obj, depsgraph):
    """The evaluated object in world coordinates: vertices (n, 3), triangles (m, 3), per-corner UVs of
    the active layer (m, 3, 2) or None, material slot per triangle (m,)."""
    evaluated = obj.evaluated_get(depsgraph)
    me = evaluated.to_mesh()
    try:
        me.calc_loop_triangles()
        n, m = len(me.vertices), len(me.loop_triangles)
        co = np.empty(n * 3)
        me.vertices.foreach_get("co", co)
        tris = np.empty(m * 3, dtype=np.int32)
        me.loop_triangles.foreach_get("vertices", tris)
        loops = np.empty(m * 3, dtype=np.int32)
        me.loop_triangles.foreach_get("loops", loops)
        slots = np.empty(m, dtype=np.int32)
        me.loop_triangles.foreach_get("material_index", slots)
        uvs = None
        if me.uv_layers.active is not None:
            uv = np.empty(len(me.loops) * 2, dtype=np.float32)
            me.uv_layers.active.data.foreach_get("uv", uv)
            uvs = uv.reshape(-1, 2)[loops].reshape(m, 3, 2)
    finally:
        evaluated.to_mesh_clear()
    world = np.array(obj.matrix_world)
    vertices = co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]
    tris = tris.reshape(m, 3)
    if np.linalg.det(world[:3, :3]) < 0:  # a mirroring transform turns the surface inside out
        tris = tris[:, ::-1]
        if uvs is not None:
            uvs = uvs[:, ::-1]
    return vertices, tris, uvs, slots


def fracture_material(colour):
    mat = bpy.data.materials.get(FRACTURE_MATERIAL)
    if mat is None:
        mat = bpy.data.materials.new(FRACTURE_MATERIAL)
        mat.use_nodes = True
        bsdf = mat.node_tree.nodes.get("Principled BSDF")
        if bsdf is not None:
            bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
            bsdf.inputs["Roughness"].default_value = 0.35
        mat.diffuse_color = (*colour, 1.0)
    return mat


def fragment_object(name, fragment, materials, cap_material, uv_name):
    """A Blender object for one fragment: origin at its centroid, the object's materials and UVs on the
    outer faces, the fracture material and the caps' planar UVs on the fracture faces."""
    c = fragment.centroid
    v = fragment.vertices - c
    f = fragment.faces.astype(np.int32)
    nf = len(f)
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(v))
    me.vertices.foreach_set("co", v.ravel())
    me.loops.add(nf * 3)
    me.loops.foreach_set("vertex_index", f.ravel())
    me.polygons.add(nf)
    me.polygons.foreach_set("loop_start", np.arange(0, 3 * nf, 3, dtype=np.int32))
    me.polygons.foreach_set("loop_total", np.full(nf, 3, dtype=np.int32))
    cap = fragment.cap
    uv = fragment.cap_uvs.copy()
    if fragment.uvs is not None:
        uv[~cap] = fragment.uvs[~cap]
    layer = me.uv_layers.new(name=uv_name)
    layer.data.foreach_set("uv", uv.ravel())
    for mat in materials:
        me.materials.append(mat)
    me.materials.append(cap_material)
    cap_slot = len(materials)
    ids = fragment.material_ids
    if ids is None or not materials:
        slot = np.zeros(nf, dtype=np.int32)
    else:
        slot = np.where(ids < len(materials), ids, 0).astype(np.int32)
    slot[cap] = cap_slot
    me.polygons.foreach_set("material_index", slot)
    me.polygons.foreach_set("use_smooth", np.zeros(nf, dtype=bool))
    me.update()
    obj = bpy.data.objects.new(name, me)
    obj.location = c
    obj["cleave_volume"] = fragment.volume
    obj["cleave_mass"] = fragment.mass
    obj["cleave_method"] = fragment.method
    return obj



def add_rigid_bodies(context, objects):
    """Active rigid bodies (convex hull shapes) with the masses cleave computed for the fragments."""
    if context.scene.rigidbody_world is None:
        bpy.ops.rigidbody.world_add()
    bpy.ops.object.select_all(action="DESELECT")
    for o in objects:
        o.select_set(True)
    context.view_layer.objects.active = objects[0]
    bpy.ops.rigidbody.objects_add(type="ACTIVE")
    for o in objects:
        o.rigid_body.collision_shape = "CONVEX_HULL"
        o.rigid_body.mass = o["cleave_mass"]


def bake(objects, result, frame_start):
    """Keyframes every frame of cleave's event onto the fragments (location and quaternion), linear."""
    frames = result.positions.shape[0]
    times = np.arange(frames, dtype=np.float64) + frame_start
    for f, obj in enumerate(objects):
        obj.rotation_mode = "QUATERNION"
        action = bpy.data.actions.new(obj.name + " cleave")
        obj.animation_data_create().action = action
        for path, values in (("location", result.positions[:, f, :]), ("rotation_quaternion", result.rotations[:, f, :])):
            for axis in range(values.shape[1]):
                curve = action.fcurves.new(path, index=axis)
                curve.keyframe_points.add(frames)
                curve.keyframe_points.foreach_set("co", np.column_stack([times, values[:, axis]]).ravel())
                curve.keyframe_points.foreach_set("interpolation", np.full(frames, 1, dtype=np.int32))  # LINEAR
                curve.update()


class CLEAVE_OT_fracture(bpy.types.Operator):
    """Shatter the selected mesh objects with cleave"""

    bl_idname = "object.cleave_fracture"
    bl_label = "Cleave Fracture"
    bl_options = {"REGISTER", "UNDO"}

    pieces: IntProperty(name="Pieces", description="Voronoi cells to cut", default=50, min=1, max=10000)
    impact: EnumProperty(
        name="Impact",
        items=[("CURSOR", "3D Cursor", "Cells crowd around the 3D cursor"),
               ("EMPTY", "Selected Empty", "Cells crowd around the selected empty"),
               ("UNIFORM", "None", "Cells spread uniformly through the object")],
        default="CURSOR")
    sigma: FloatProperty(name="Spread", description="Spread around the impact / the object's diagonal",
                         default=0.25, min=0.01, max=10.0)
    material: EnumProperty(name="Material", items=_material_items, description="cleave's material preset")
    seed: IntProperty(name="Seed", default=1, min=0)
    shell: FloatProperty(name="Shell", description="Thickness (m) given to open, single-sided parts; 0: none",
                         default=0.0, min=0.0, unit="LENGTH")
    interior_colour: bpy.props.FloatVectorProperty(name="Interior", subtype="COLOR", size=3, min=0.0, max=1.0,
                                                   default=(0.92, 0.91, 0.87))
    hide_original: BoolProperty(name="Hide Original", default=True)
    simulate: BoolProperty(name="Simulate", description="Drop the fragments with cleave and bake keyframes",
                           default=False)
    duration: FloatProperty(name="Duration", description="Seconds simulated", default=3.0, min=0.1, max=60.0)
    ground: FloatProperty(name="Ground Height", default=0.0, unit="LENGTH")
    rigid_bodies: BoolProperty(name="Rigid Bodies", default=False,
                               description="Make the fragments active rigid bodies (convex hulls) with cleave's "
                                           "masses, for Blender's own physics (not with Simulate)")
    join: BoolProperty(name="As One Object", default=True,
                       description="Shatter the selected meshes together, as one object (an asset made of "
                                   "parts breaks as a whole); off: each on its own")
    collection_name: StringProperty(name="Collection", description="Empty: <object> fragments", default="")

    @classmethod
    def poll(cls, context):
        return any(o.type == "MESH" for o in context.selected_objects)

    def impact_point(self, context):
        if self.impact == "CURSOR":
            return np.array(context.scene.cursor.location)
        if self.impact == "EMPTY":
            empties = [o for o in context.selected_objects if o.type == "EMPTY"]
            if not empties:
                raise RuntimeError("Impact is 'Selected Empty' but no empty is selected")
            return np.array(empties[0].matrix_world.translation)
        return None

    def execute(self, context):
        try:
            cleave = _cleave()
            impact = self.impact_point(context)
        except RuntimeError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        depsgraph = context.evaluated_depsgraph_get()
        cap_material = fracture_material(tuple(self.interior_colour))
        fps = context.scene.render.fps / context.scene.render.fps_base
        made = 0
        meshes = [o for o in context.selected_objects if o.type == "MESH"]
        active = context.view_layer.objects.active
        if active in meshes:  # the active object names a joined group
            meshes.remove(active)
            meshes.insert(0, active)
        groups = [meshes] if self.join else [[o] for o in meshes]
        for group in groups:
            try:
                made += self.shatter_group(context, cleave, group, impact, depsgraph, cap_material, fps)
            except cleave.Error as e:
                self.report({"ERROR"} if len(groups) == 1 else {"WARNING"}, str(e))
        return {"FINISHED"} if made else {"CANCELLED"}

    def shatter_group(self, context, cleave, group, impact, depsgraph, cap_material, fps):
        """Shatters the objects of `group` as one; returns the number of fragments made."""
        start = time.perf_counter()
        parts = [object_arrays(o, depsgraph) for o in group]
        materials, index = [], {}
        vertices, tris, uvs, ids = [], [], [], []
        offset = 0
        any_uv = any(p[2] is not None for p in parts)
        for obj, (v, t, uv, slots) in zip(group, parts):
            slot_map = []
            for s in obj.material_slots:  # slots of every part, merged by material; empty slots stay empty
                key = s.material.name if s.material is not None else None
                if key not in index:
                    index[key] = len(materials)
                    materials.append(s.material)
                slot_map.append(index[key])
            if not slot_map:
                if None not in index:
                    index[None] = len(materials)
                    materials.append(None)
                slot_map = [index[None]]
            vertices.append(v)
            tris.append(t + offset)
            offset += len(v)
            uvs.append(uv if uv is not None else np.zeros((len(t), 3, 2), dtype=np.float32))
            ids.append(np.asarray(slot_map)[np.minimum(slots, len(slot_map) - 1)])
        name = group[0].name
        mesh = cleave.Mesh(np.concatenate(vertices), np.concatenate(tris), name=name,
                           uvs=np.concatenate(uvs) if any_uv else None, material_ids=np.concatenate(ids),
                           materials=[m.name if m is not None else "" for m in materials])
        wm = context.window_manager
        main = threading.main_thread()

        def progress(stage, fraction):
            # cleave reports from its worker threads too; Blender's API is for the main thread only.
            if threading.current_thread() is main:
                wm.progress_update(int(100 * fraction))
            return True

        wm.progress_begin(0, 100)
        try:
            shatterer = cleave.Shatterer(mesh, material=self.material, shell=self.shell, progress=progress)
            pieces = shatterer.shatter(pieces=self.pieces, impact=impact, seed=self.seed, sigma=self.sigma,
                                       uniform=impact is None, progress=progress)
            result = None
            if self.simulate:
                result = cleave.simulate(pieces, mesh, material=self.material, ground=self.ground,
                                         duration=self.duration, frame_rate=fps, progress=progress)
        finally:
            wm.progress_end()
        coll = bpy.data.collections.new(self.collection_name or name + " fragments")
        context.scene.collection.children.link(coll)
        first = group[0].data.uv_layers.active
        uv_name = first.name if first is not None else "UVMap"
        objects = []
        for i, p in enumerate(pieces):
            frag = fragment_object("%s.cleave.%03d" % (name, i), p, materials, cap_material, uv_name)
            coll.objects.link(frag)
            objects.append(frag)
        if self.rigid_bodies and result is None:
            add_rigid_bodies(context, objects)
        if result is not None:
            bake(objects, result, context.scene.frame_start)
            context.scene.frame_end = max(context.scene.frame_end,
                                          context.scene.frame_start + result.positions.shape[0] - 1)
        if self.hide_original:
            for obj in group:
                obj.hide_set(True)
                obj.hide_render = True
        coll["cleave_seconds"] = time.perf_counter() - start
        coll["cleave_volume"] = sum(p.volume for p in pieces)
        coll["cleave_reference_volume"] = shatterer.volume  # the solid's: the mesh's own when it is closed
        coll["cleave_exact"] = shatterer.exact
        coll["cleave_bsp_fragments"] = sum(p.method == "bsp" for p in pieces)
        self.report({"INFO"}, "%s: %d fragments, volume %.6g%s" % (
            name, len(objects), coll["cleave_volume"], ", simulated" if result is not None else ""))
        return len(objects)



SETTINGS = ("pieces", "impact", "sigma", "material", "seed", "shell", "interior_colour", "hide_original", "join",
            "rigid_bodies", "simulate", "duration", "ground")


class CLEAVE_PG_settings(bpy.types.PropertyGroup):
    """The sidebar's settings (the scene keeps them); the panel's button runs the operator with them."""

    # The operator's own property definitions, one list for both (SETTINGS).
    __annotations__ = {name: CLEAVE_OT_fracture.__annotations__[name] for name in SETTINGS}


class CLEAVE_PT_panel(bpy.types.Panel):
    bl_label = "Cleave Fracture"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Cleave"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.cleave_settings
        layout.label(text="Selected: %d mesh objects" % sum(o.type == "MESH" for o in context.selected_objects))
        col = layout.column()
        for name in ("pieces", "impact", "sigma", "material", "seed", "shell", "interior_colour", "join",
                     "hide_original", "rigid_bodies"):
            col.prop(settings, name)
        col.separator()
        col.prop(settings, "simulate")
        sub = col.column()
        sub.enabled = settings.simulate
        sub.prop(settings, "duration")
        sub.prop(settings, "ground")
        op = layout.operator(CLEAVE_OT_fracture.bl_idname, icon="MOD_EXPLODE")
        for name in SETTINGS:
            setattr(op, name, getattr(settings, name))


def menu_func(self, context):
    self.layout.operator(CLEAVE_OT_fracture.bl_idname, icon="MOD_EXPLODE")


classes = (CLEAVE_OT_fracture, CLEAVE_PG_settings, CLEAVE_PT_panel)


def register():
    for c in classes:
        bpy.utils.register_class(c)
    bpy.types.Scene.cleave_settings = bpy.props.PointerProperty(type=CLEAVE_PG_settings)
    bpy.types.VIEW3D_MT_object_quick_effects.append(menu_func)


def unregister():
    bpy.types.VIEW3D_MT_object_quick_effects.remove(menu_func)
    del bpy.types.Scene.cleave_settings
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
