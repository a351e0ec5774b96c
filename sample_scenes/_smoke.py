"""Shared pieces of the DDG Smoke sample scenes (course notes ch. 9): procedural containers, materials, bake."""

from __future__ import annotations

import bpy
import numpy as np


def metaball_mesh(name, balls, resolution=0.05):
    """A closed mesh from metaball ellipsoids ``[(location, radius, (sx, sy, sz)), …]`` (converted, triangulated)."""
    mb = bpy.data.metaballs.new(name)
    mb.resolution = mb.render_resolution = resolution
    mb.threshold = 0.12
    for loc, radius, size in balls:
        el = mb.elements.new(type="ELLIPSOID")
        el.co = loc
        el.radius = radius
        el.size_x, el.size_y, el.size_z = size
    ball = bpy.data.objects.new(name + " Metaball", mb)
    bpy.context.scene.collection.objects.link(ball)
    dg = bpy.context.evaluated_depsgraph_get()
    mesh = bpy.data.meshes.new_from_object(ball.evaluated_get(dg))
    bpy.data.objects.remove(ball)
    bpy.data.metaballs.remove(mb)
    mesh.name = name
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    import bmesh

    bm = bmesh.new()
    bm.from_mesh(obj.data)
    bmesh.ops.remove_doubles(bm, verts=bm.verts, dist=1e-5)
    bmesh.ops.triangulate(bm, faces=bm.faces)
    bmesh.ops.recalc_face_normals(bm, faces=bm.faces)
    bm.to_mesh(obj.data)
    bm.free()
    obj.data.update()
    obj.data.shade_smooth()
    return obj


def bunny_container(name="Bunny"):
    """A bunny-shaped closed container about 1.1 m tall built from metaballs (body, head, ears, paws, tail).

    Procedural on purpose: sample scenes build their own meshes (no scanned bunny at runtime).
    """
    balls = [
        ((0.0, 0.0, 0.32), 0.34, (1.25, 1.0, 1.0)),     # body
        ((0.28, 0.0, 0.62), 0.22, (1.0, 0.9, 0.95)),    # head
        ((0.22, -0.07, 0.95), 0.11, (0.55, 0.75, 2.3)),  # ears
        ((0.22, 0.07, 0.95), 0.11, (0.55, 0.75, 2.3)),
        ((0.26, -0.12, 0.13), 0.13, (1.3, 0.8, 0.7)),   # front paws
        ((0.26, 0.12, 0.13), 0.13, (1.3, 0.8, 0.7)),
        ((-0.38, 0.0, 0.36), 0.12, (1.0, 1.0, 1.0)),    # tail
    ]
    return metaball_mesh(name, balls, resolution=0.035)


def glass_material(name="Glass", tint=(0.85, 0.92, 1.0), ior=1.05, roughness=0.02):
    """A thin-glass look: transmissive Principled BSDF with a low IOR (so the smoke inside stays readable)."""
    mat = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*tint, 1.0)
    bsdf.inputs["Roughness"].default_value = roughness
    bsdf.inputs["IOR"].default_value = ior
    key = "Transmission Weight" if "Transmission Weight" in bsdf.inputs else "Transmission"
    bsdf.inputs[key].default_value = 1.0
    return mat


def solid_material(name, rgb, roughness=0.5, emission=0.0):
    mat = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*rgb, 1.0)
    bsdf.inputs["Roughness"].default_value = roughness
    if emission:
        key = "Emission Color" if "Emission Color" in bsdf.inputs else "Emission"
        bsdf.inputs[key].default_value = (*rgb, 1.0)
        bsdf.inputs["Emission Strength"].default_value = emission
    return mat


def bake(domain):
    """Run ``object.ddg_smoke_bake`` on ``domain`` (synchronous in the background); exit if it fails."""
    for o in bpy.context.view_layer.objects:
        o.select_set(o is domain)
    bpy.context.view_layer.objects.active = domain
    if bpy.ops.object.ddg_smoke_bake() != {"FINISHED"}:
        raise SystemExit(f"smoke bake failed for {domain.name}")
    return bpy.data.objects[domain.name + "_ddg_smoke"]


def volume_render_settings(scene):
    """Fast smoke renders: ray-marched volumes on 5.x (its unbiased integrator is ~20× slower on these grids),
    single scattering, coarser volume steps, few glass bounces."""
    if hasattr(scene.cycles, "volume_biased"):
        scene.cycles.volume_biased = True
    scene.cycles.volume_bounces = 0
    scene.cycles.volume_step_rate = 2.0
    scene.cycles.max_bounces = 4
    scene.cycles.transmission_bounces = 4
    scene.cycles.glossy_bounces = 2
    scene.cycles.diffuse_bounces = 1


def point_attribute(mesh, name, values):
    attr = mesh.attributes.get(name) or mesh.attributes.new(name, "FLOAT", "POINT")
    attr.data.foreach_set("value", np.ascontiguousarray(values, np.float32))
    return attr


def vertices(obj):
    co = np.empty(3 * len(obj.data.vertices), np.float32)
    obj.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3).astype(float)


def union(objects, name):
    """One mesh object holding every closed part of ``objects`` (world space; overlaps are fine for the winding-number inside test)."""
    import bmesh

    bm = bmesh.new()
    for o in objects:
        part = o.data.copy()
        part.transform(o.matrix_world)
        bm.from_mesh(part)
        bpy.data.meshes.remove(part)
    mesh = bpy.data.meshes.new(name)
    bm.to_mesh(mesh)
    bm.free()
    for o in objects:
        data = o.data
        bpy.data.objects.remove(o)
        if data.users == 0:
            bpy.data.meshes.remove(data)
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj
