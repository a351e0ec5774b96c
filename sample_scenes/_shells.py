"""Helpers shared by the ``shells_*`` sample scenes (DDG Shell, course notes ch. 4–5)."""

from __future__ import annotations

import time

import bpy
import numpy as np


def material(name, rgb, roughness=0.6, metallic=0.0, sheen=0.0):
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*rgb, 1)
    bsdf.inputs["Roughness"].default_value = roughness
    bsdf.inputs["Metallic"].default_value = metallic
    for key in ("Sheen Weight", "Sheen"):
        if key in bsdf.inputs and sheen:
            bsdf.inputs[key].default_value = sheen
            break
    return mat


def checker_material(name, rgb_a, rgb_b, scale=8.0, roughness=0.7):
    """A two-colour checker on the UV map (shows folds and the material axis)."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nt = mat.node_tree
    bsdf = nt.nodes["Principled BSDF"]
    checker = nt.nodes.new("ShaderNodeTexChecker")
    checker.inputs["Scale"].default_value = scale
    checker.inputs["Color1"].default_value = (*rgb_a, 1)
    checker.inputs["Color2"].default_value = (*rgb_b, 1)
    uv = nt.nodes.new("ShaderNodeTexCoord")
    nt.links.new(uv.outputs["UV"], checker.inputs["Vector"])
    nt.links.new(checker.outputs["Color"], bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = roughness
    return mat


def grid_arrays(nu, nv, size_u, size_v):
    """Vertices ``(nu·nv, 3)`` in the XY plane (centred), quads, and per-loop UVs (u along X)."""
    u = np.linspace(-size_u / 2, size_u / 2, nu)
    v = np.linspace(-size_v / 2, size_v / 2, nv)
    a, b = np.meshgrid(u, v, indexing="ij")
    verts = np.c_[a.ravel(), b.ravel(), np.zeros(nu * nv)]
    idx = np.arange(nu * nv).reshape(nu, nv)
    quads = np.c_[idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()]
    return verts, quads


def mesh_object(name, verts, faces, mat=None, smooth=True, uv=True):
    me = bpy.data.meshes.new(name)
    me.from_pydata(np.asarray(verts, float).tolist(), [], [list(map(int, f)) for f in faces])
    me.update()
    if uv:
        lv = np.empty(len(me.loops), np.int32)
        me.loops.foreach_get("vertex_index", lv)
        p = np.asarray(verts, float)
        lo, hi = p.min(0), p.max(0)
        span = np.where(hi - lo > 0, hi - lo, 1.0)
        coords = (p[lv] - lo) / span
        axes = np.sort(np.argsort(hi - lo)[-2:])  # the sheet's two widest directions
        layer = me.uv_layers.new(name="UVMap")
        layer.uv.foreach_set("vector", coords[:, axes].astype(np.float32).ravel())
    if smooth:
        me.polygons.foreach_set("use_smooth", np.ones(len(me.polygons), bool))
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    if mat is not None:
        me.materials.append(mat)
    return obj


def bake(objects):
    """Select ``objects`` and run ``object.ddg_shell_bake`` once on all of them; returns seconds."""
    for o in bpy.context.view_layer.objects:
        o.select_set(o in objects)
    bpy.context.view_layer.objects.active = objects[0]
    t0 = time.perf_counter()
    if bpy.ops.object.ddg_shell_bake() != {"FINISHED"}:
        raise SystemExit(f"shell bake failed for {[o.name for o in objects]}")
    seconds = time.perf_counter() - t0
    print(f"shells: baked {[o.name for o in objects]} in {seconds:.1f} s", flush=True)
    return seconds


def evaluated_positions(obj):
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    me = ev.to_mesh()
    co = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    m = np.array(obj.matrix_world)
    return co.reshape(-1, 3).astype(float) @ m[:3, :3].T + m[:3, 3]


def wind_field(location, rotation, strength, noise=0.0, flow=0.0, seed=1):
    """A Wind force field; its noise ``seed`` fixed (Blender seeds a new field from the clock, so each run
    of a scene would blow other gusts)."""
    wind = bpy.data.objects.new("Wind", None)
    bpy.context.scene.collection.objects.link(wind)
    wind.empty_display_type = "SINGLE_ARROW"
    with bpy.context.temp_override(object=wind, active_object=wind):
        bpy.ops.object.forcefield_toggle()
    wind.field.type = "WIND"
    wind.field.strength = strength
    wind.field.noise = noise
    wind.field.flow = flow
    wind.field.seed = seed
    wind.location = location
    wind.rotation_euler = rotation
    return wind


def label(text, location, size=0.12, rotation=(1.5708, 0, 0), rgb=(0.9, 0.9, 0.9)):
    curve = bpy.data.curves.new(f"Label {text}", type="FONT")
    curve.body = text
    curve.size = size
    curve.align_x = "CENTER"
    obj = bpy.data.objects.new(f"Label {text}", curve)
    bpy.context.scene.collection.objects.link(obj)
    obj.location = location
    obj.rotation_euler = rotation
    mat = bpy.data.materials.new(f"Label {text}")
    mat.use_nodes = True
    mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (*rgb, 1)
    curve.materials.append(mat)
    return obj
