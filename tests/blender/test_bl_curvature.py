"""object.ddg_curvature_analysis through bpy.ops on real Blender meshes."""

import math

import bpy
import numpy as np
import pytest

from bl_helpers import attribute, mesh_from_arrays, positions

ATTRS = ["ddg_vertex_area", "ddg_gaussian_curvature", "ddg_mean_curvature"]


def _gauss_bonnet(obj):
    K = attribute(obj, "ddg_gaussian_curvature")
    A = attribute(obj, "ddg_vertex_area")
    return math.fsum(K * A)


def test_icosphere_attributes_and_color(scene):
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=4, radius=2.0)
    obj = bpy.context.object
    assert bpy.ops.object.ddg_curvature_analysis() == {"FINISHED"}
    for name in ATTRS:
        attr = obj.data.attributes[name]
        assert attr.domain == "POINT" and attr.data_type == "FLOAT"
    H = attribute(obj, "ddg_mean_curvature")
    assert np.all(H > 0) and np.allclose(H, 0.5, rtol=2e-3)  # float32 Blender coordinates
    assert _gauss_bonnet(obj) == pytest.approx(4 * math.pi, abs=1e-5)  # float32 attributes
    # the mixed areas tile the polyhedral surface exactly (inscribed: slightly below 16π)
    tri_area = sum(p.area for p in obj.data.polygons)
    assert attribute(obj, "ddg_vertex_area").sum() == pytest.approx(tri_area, rel=1e-5)
    color = obj.data.color_attributes["ddg_curvature_color"]
    assert color.domain == "POINT" and color.data_type == "FLOAT_COLOR"
    assert obj.data.color_attributes.active_color.name == "ddg_curvature_color"
    assert "genus 0" in scene.ddg.last_report and "χ 2" in scene.ddg.last_report


def test_gauss_bonnet_torus_and_world_scale(scene):
    bpy.ops.mesh.primitive_torus_add(major_segments=48, minor_segments=16)
    obj = bpy.context.object
    bpy.ops.object.ddg_curvature_analysis()
    assert abs(_gauss_bonnet(obj)) < 1e-4
    H1 = attribute(obj, "ddg_mean_curvature").copy()
    obj.scale = (3.0, 3.0, 3.0)
    bpy.context.view_layer.update()
    bpy.ops.object.ddg_curvature_analysis(space="WORLD")
    assert np.allclose(attribute(obj, "ddg_mean_curvature"), H1 / 3.0, rtol=1e-4, atol=1e-6)
    bpy.ops.object.ddg_curvature_analysis(space="OBJECT")
    assert np.allclose(attribute(obj, "ddg_mean_curvature"), H1, rtol=1e-5, atol=1e-6)
    assert "genus 1" in scene.ddg.last_report


def test_ngons_are_triangulated_with_results_per_vertex(scene):
    bpy.ops.mesh.primitive_cylinder_add(vertices=24, end_fill_type="NGON")
    obj = bpy.context.object
    assert max(p.loop_total for p in obj.data.polygons) == 24
    bpy.ops.object.ddg_curvature_analysis()
    assert len(obj.data.attributes["ddg_mean_curvature"].data) == len(obj.data.vertices)
    assert _gauss_bonnet(obj) == pytest.approx(4 * math.pi, abs=1e-5)


def test_open_mesh_boundary_terms(scene):
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=8, y_subdivisions=8, size=2.0)
    obj = bpy.context.object
    bpy.ops.object.ddg_curvature_analysis()
    assert _gauss_bonnet(obj) == pytest.approx(2 * math.pi, abs=1e-5)  # disk: χ = 1
    assert "boundary loops 1" in scene.ddg.last_report


def test_rerun_replaces_only_own_attributes(scene):
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2)
    obj = bpy.context.object
    user = obj.data.attributes.new("my_weights", "FLOAT", "POINT")
    user.data.foreach_set("value", np.arange(len(obj.data.vertices), dtype=np.float32))
    bpy.ops.object.ddg_curvature_analysis()
    bpy.ops.object.ddg_curvature_analysis()
    names = [a.name for a in obj.data.attributes]
    assert names.count("ddg_mean_curvature") == 1
    assert np.array_equal(attribute(obj, "my_weights"), np.arange(len(obj.data.vertices)))


def _snapshot(obj):
    return sorted(a.name for a in obj.data.attributes), positions(obj, evaluated=False)


def _assert_rejected(obj, match):
    before = _snapshot(obj)
    with pytest.raises(RuntimeError, match=match):
        bpy.ops.object.ddg_curvature_analysis()
    after = _snapshot(obj)
    assert before[0] == after[0] and not any(n.startswith("ddg_") for n in after[0])
    assert np.array_equal(before[1], after[1], equal_nan=True)


def test_nonmanifold_edge_reports_and_changes_nothing(scene):
    v = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]]
    obj = mesh_from_arrays("fin", v, [[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    _assert_rejected(obj, "1 non-manifold edges")


def test_nonmanifold_vertex_reports(scene):
    v = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]]
    obj = mesh_from_arrays("bowtie", v, [[0, 1, 2], [0, 3, 4]])
    _assert_rejected(obj, "1 non-manifold vertices")


def test_zero_area_and_nan(scene):
    v = [[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]]
    obj = mesh_from_arrays("sliver", v, [[0, 1, 2], [0, 1, 3]])
    _assert_rejected(obj, "zero area")
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=1)
    obj = bpy.context.object
    obj.data.vertices[0].co = (float("nan"), 0.0, 0.0)
    _assert_rejected(obj, "NaN")


def test_loose_vertices_warn(scene):
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2)
    obj = bpy.context.object
    obj.data.vertices.add(1)
    obj.data.vertices[-1].co = (5, 5, 5)
    assert bpy.ops.object.ddg_curvature_analysis() == {"FINISHED"}
    assert attribute(obj, "ddg_vertex_area")[-1] == 0.0


def test_empty_mesh(scene):
    obj = mesh_from_arrays("empty", np.zeros((0, 3)), [])
    with pytest.raises(RuntimeError, match="no faces"):
        bpy.ops.object.ddg_curvature_analysis()


def test_edit_mode_runs_and_keeps_mode(scene):
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2)
    bpy.ops.object.mode_set(mode="EDIT")
    assert bpy.ops.object.ddg_curvature_analysis() == {"FINISHED"}
    obj = bpy.context.object
    assert obj.mode == "EDIT"
    bpy.ops.object.mode_set(mode="OBJECT")
    assert "ddg_mean_curvature" in obj.data.attributes


def test_curve_circle_and_figure_eight(scene):
    bpy.ops.curve.primitive_bezier_circle_add(radius=1.5)
    obj = bpy.context.object
    assert bpy.ops.object.ddg_curvature_analysis() == {"FINISHED"}
    rep = scene.ddg.last_report
    assert "turning number 1" in rep or "turning number -1" in rep
    assert len(obj.data.splines) == 1 and not hasattr(obj.data, "attributes")
    # figure eight as a POLY spline
    t = 2 * np.pi * np.arange(120) / 120
    pts = np.stack([np.sin(t), np.sin(t) * np.cos(t), np.zeros_like(t)], 1)
    cu = bpy.data.curves.new("eight", "CURVE")
    sp = cu.splines.new("POLY")
    sp.points.add(len(pts) - 1)
    sp.points.foreach_set("co", np.column_stack([pts, np.ones(len(pts))]).astype(np.float32).ravel())
    sp.use_cyclic_u = True
    ob = bpy.data.objects.new("eight", cu)
    scene.collection.objects.link(ob)
    bpy.context.view_layer.objects.active = ob
    bpy.ops.object.ddg_curvature_analysis()
    assert "turning number 0" in scene.ddg.last_report


def test_one_point_curve_reports(scene):
    cu = bpy.data.curves.new("dot", "CURVE")
    cu.splines.new("POLY")  # one point
    ob = bpy.data.objects.new("dot", cu)
    scene.collection.objects.link(ob)
    bpy.context.view_layer.objects.active = ob
    with pytest.raises(RuntimeError, match="at least 2|no points"):
        bpy.ops.object.ddg_curvature_analysis()


def test_operators_support_undo(addon):
    # Undo itself needs a window (bpy.ops.ed.undo polls false in the bpy module), so check the flags.
    for cls in ("OBJECT_OT_ddg_curvature_analysis", "OBJECT_OT_ddg_curvature_flow_bake",
                "OBJECT_OT_ddg_curvature_flow_free", "SCENE_OT_ddg_bake_all"):
        assert {"REGISTER", "UNDO"} <= set(getattr(bpy.types, cls).bl_options), cls
