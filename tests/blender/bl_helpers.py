"""Helpers for Blender tests (real bpy; import after conftest isolated the user directory)."""

import bpy
import numpy as np


def mesh_from_arrays(name, vertices, faces, scene=None):
    """Create and select a mesh object from numpy arrays (faces may be a list of polygons)."""
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(np.asarray(vertices, float).tolist(), [], [list(map(int, f)) for f in faces])
    mesh.update()
    return link_and_select(bpy.data.objects.new(name, mesh), scene)


def link_and_select(obj, scene=None):
    """Link ``obj`` into the scene and make it the only selected, active object."""
    (scene or bpy.context.scene).collection.objects.link(obj)
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    return obj


def key_names(obj):
    """Names of the shape keys of ``obj`` (mesh or curve), [] when it has none."""
    return [kb.name for kb in obj.data.shape_keys.key_blocks] if obj.data.shape_keys else []


def positions(obj, evaluated=True):
    """(n, 3) float64 vertex positions of ``obj`` (evaluated: modifiers and shape keys applied)."""
    if evaluated:
        dg = bpy.context.evaluated_depsgraph_get()
        ev = obj.evaluated_get(dg)
        me = ev.to_mesh()
        out = np.empty(3 * len(me.vertices), np.float32)
        me.vertices.foreach_get("co", out)
        ev.to_mesh_clear()
    else:
        out = np.empty(3 * len(obj.data.vertices), np.float32)
        obj.data.vertices.foreach_get("co", out)
    return out.reshape(-1, 3).astype(float)


def attribute(obj, name):
    attr = obj.data.attributes[name]
    width = {"FLOAT": 1, "FLOAT_VECTOR": 3, "FLOAT_COLOR": 4}[attr.data_type]
    key = {"FLOAT": "value", "FLOAT_VECTOR": "vector", "FLOAT_COLOR": "color"}[attr.data_type]
    out = np.empty(width * len(attr.data), np.float32)
    attr.data.foreach_get(key, out)
    return out.reshape(len(attr.data), -1).squeeze().astype(float)
