"""Bridge writers and the bake runner: shape keys, PC2, UVs, curves, attributes, cancel, CLI."""

import os
import subprocess
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest

from bl_helpers import attribute, key_names, mesh_from_arrays, positions
from conftest import ROOT, USER_DIR


def _noisy_sphere(scene, frames=5):
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=3)
    obj = bpy.context.object
    rng = np.random.default_rng(0)
    co = positions(obj, evaluated=False)
    co *= (1 + 0.03 * rng.standard_normal(len(co)))[:, None]
    obj.data.vertices.foreach_set("co", co.astype(np.float32).ravel())
    obj.data.update()
    scene.frame_start, scene.frame_end = 1, frames
    return obj, co


def test_shape_key_bake_round_trip(scene, addon_module):
    obj, rest = _noisy_sphere(scene, frames=6)
    obj.ddg_flow.output = "SHAPE_KEYS"
    assert bpy.ops.object.ddg_curvature_flow_bake() == {"FINISHED"}
    names = key_names(obj)
    assert names == ["Basis"] + [f"ddg_flow_{f:04d}" for f in range(1, 7)]
    # frame f shows key f exactly; frame_start is the initial state
    flow = addon_module("solvers.curvature_flow").CurvatureFlow(rest, _tris(obj), step=obj.ddg_flow.step)
    expected = [rest] + [flow.step() for _ in range(5)]
    for f in range(1, 7):
        scene.frame_set(f)
        assert np.allclose(positions(obj), expected[f - 1], atol=2e-6), f
    # subframes blend neighbouring keys only
    scene.frame_set(3, subframe=0.5)
    assert np.allclose(positions(obj), 0.5 * (expected[2] + expected[3]), atol=2e-6)


def _tris(obj):
    me = obj.data
    me.calc_loop_triangles()
    t = np.empty(3 * len(me.loop_triangles), np.int32)
    me.loop_triangles.foreach_get("vertices", t)
    return t.reshape(-1, 3)


def test_rebake_keeps_user_keys_and_free(scene):
    obj, rest = _noisy_sphere(scene, frames=3)
    obj.shape_key_add(name="Basis")
    mine = obj.shape_key_add(name="smile")
    mine.data[0].co = (9, 9, 9)
    obj.ddg_flow.output = "SHAPE_KEYS"
    bpy.ops.object.ddg_curvature_flow_bake()
    scene.frame_end = 4
    bpy.ops.object.ddg_curvature_flow_bake()  # re-bake replaces only ddg_flow_ keys
    names = key_names(obj)
    assert names == ["Basis", "smile"] + [f"ddg_flow_{f:04d}" for f in range(1, 5)]
    assert tuple(obj.data.shape_keys.key_blocks["smile"].data[0].co) == (9, 9, 9)
    bpy.ops.object.ddg_curvature_flow_free()
    assert key_names(obj) == ["Basis", "smile"]


def test_pc2_bake_round_trip(scene, addon_module, tmp_path):
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot.blend"))
    obj, rest = _noisy_sphere(scene, frames=4)
    obj.ddg_flow.output = "PC2"
    bpy.ops.object.ddg_curvature_flow_bake()
    cache = tmp_path / "ddg_cache" / f"{obj.name}_flow.pc2"
    assert cache.exists()
    frames, start, rate = addon_module("solvers.pc2").read_pc2(cache)
    assert frames.shape == (4, len(rest), 3) and start == 1.0
    mod = obj.modifiers[0]
    assert mod.type == "MESH_CACHE" and mod.name == "DDG Cache flow"
    assert obj.data.shape_keys is None  # PC2 writes no keys
    for f in range(1, 5):
        scene.frame_set(f)
        assert np.allclose(positions(obj), frames[f - 1], atol=1e-6), f
    assert np.allclose(frames[0], rest, atol=1e-6)


def test_auto_output_threshold(addon_module):
    w = addon_module("ddg_addon.writers")
    assert w.choose_output("AUTO", 100, 10) == "SHAPE_KEYS"
    assert w.choose_output("AUTO", 101, 10) == "PC2"
    assert w.choose_output("AUTO", 50, 100_001) == "PC2"
    assert w.choose_output("SHAPE_KEYS", 500, 10**6) == "SHAPE_KEYS"


def test_unsaved_file_cache_goes_to_user_folder_with_warning(scene, addon_module):
    w = addon_module("ddg_addon.writers")
    folder, warning = w.cache_directory("bl_ext.user_default.ddg_physics")
    assert warning and USER_DIR.resolve() in Path(folder).resolve().parents


def test_cancel_keeps_finished_frames(scene, addon_module):
    bake = addon_module("ddg_addon.bake")
    obj, _ = _noisy_sphere(scene, frames=10)
    obj.ddg_flow.output = "SHAPE_KEYS"
    seen = []

    def stop_after_three(job, frame):
        seen.append(frame)
        if len(seen) == 3:
            job.request_cancel()

    bake.add_frame_listener(stop_after_three)
    try:
        assert bpy.ops.object.ddg_curvature_flow_bake() == {"FINISHED"}
    finally:
        bake.remove_frame_listener(stop_after_three)
    assert seen == [1, 2, 3]
    assert key_names(obj) == ["Basis", "ddg_flow_0001", "ddg_flow_0002", "ddg_flow_0003"]
    scene.frame_set(3)
    assert np.allclose(positions(obj), np.array([kb.co for kb in obj.data.shape_keys.key_blocks[3].data]), atol=1e-6)


def test_cancel_before_first_frame_keeps_previous_bake(scene, addon_module):
    bake = addon_module("ddg_addon.bake")
    obj, _ = _noisy_sphere(scene, frames=3)
    obj.ddg_flow.output = "SHAPE_KEYS"
    bpy.ops.object.ddg_curvature_flow_bake()
    before = key_names(obj)

    # request the cancel before any step runs: the old keys must survive
    original = bake.BakeJob.step

    def step(self):
        self.request_cancel()
        return original(self)

    bake.BakeJob.step = step
    try:
        bpy.ops.object.ddg_curvature_flow_bake()
    finally:
        bake.BakeJob.step = original
    assert key_names(obj) == before


def test_invalid_input_changes_nothing(scene):
    obj, _ = _noisy_sphere(scene, frames=3)
    obj.shape_key_add(name="Basis")
    obj.shape_key_add(name="mine")
    obj.data.vertices[5].co = (float("nan"), 0, 0)
    with pytest.raises(RuntimeError, match="NaN"):
        bpy.ops.object.ddg_curvature_flow_bake()
    assert key_names(obj) == ["Basis", "mine"]
    obj.ddg_flow.pin_group = "missing"
    with pytest.raises(RuntimeError, match="not found"):
        bpy.ops.object.ddg_curvature_flow_bake()


def test_pin_group_weights(scene, addon_module):
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=6, y_subdivisions=6)
    obj = bpy.context.object
    vg = obj.vertex_groups.new(name="pin")
    vg.add([3, 10, 17], 1.0, "REPLACE")
    vg.add([4], 0.25, "REPLACE")
    w = addon_module("ddg_addon.bridge").vertex_group_weights(obj, "pin")
    expect = np.zeros(len(obj.data.vertices))
    expect[[3, 10, 17]] = 1.0
    expect[4] = 0.25
    assert np.allclose(w, expect)


def test_read_mesh_maps_and_flags(scene, addon_module):
    bridge = addon_module("ddg_addon.bridge")
    bpy.ops.mesh.primitive_cube_add()
    obj = bpy.context.object
    obj.location = (1, 2, 3)
    bpy.context.view_layer.update()
    me = obj.data
    me.edges[0].use_seam = True
    arr = bridge.read_mesh(obj, space="WORLD")
    assert arr.triangles.shape == (12, 3) and arr.triangle_loops.shape == (12, 3)
    # every triangle corner's loop points at the same vertex
    assert np.array_equal(arr.loop_vertices[arr.triangle_loops], arr.triangles)
    assert np.array_equal(np.sort(np.unique(arr.triangle_polygons)), np.arange(6))
    assert arr.seams.sum() == 1 and arr.seams[0]
    assert np.allclose(arr.positions, positions(obj, evaluated=False) + [1, 2, 3])
    # evaluated mesh (modifiers applied)
    obj.modifiers.new("sub", "SUBSURF").levels = 1
    ev = bridge.read_mesh(obj, evaluated=True)
    assert len(ev.positions) == 26


def _rna(collection, attr, n, dtype, width=1):
    out = np.empty(n * width, dtype)
    collection.foreach_get(attr, out)
    return out.reshape(n, width) if width > 1 else out


@pytest.mark.parametrize("triangulate", [True, False])
def test_read_mesh_attribute_fast_path_matches_rna(scene, addon_module, triangulate):
    """The attribute-storage reads give what Blender's RNA collections and loop triangles give."""
    bridge = addon_module("ddg_addon.bridge")
    bpy.ops.mesh.primitive_uv_sphere_add(segments=12, ring_count=7)  # quads and triangle fans
    obj = bpy.context.object
    if triangulate:
        obj.modifiers.new("tri", "TRIANGULATE")
        bpy.ops.object.modifier_apply(modifier="tri")
    me = obj.data
    me.vertices[3].co.x += 0.25
    arr = bridge.read_mesh(obj)
    n, e, p, l = len(me.vertices), len(me.edges), len(me.polygons), len(me.loops)
    me.calc_loop_triangles()
    t = len(me.loop_triangles)
    assert np.allclose(arr.positions, _rna(me.vertices, "co", n, np.float32, 3))
    assert np.array_equal(arr.edges, _rna(me.edges, "vertices", e, np.int32, 2))
    assert np.array_equal(arr.loop_vertices, _rna(me.loops, "vertex_index", l, np.int32))
    assert np.array_equal(arr.polygon_sizes, _rna(me.polygons, "loop_total", p, np.int32))
    assert np.array_equal(arr.polygon_loop_start, _rna(me.polygons, "loop_start", p, np.int32))
    assert np.array_equal(arr.triangles, _rna(me.loop_triangles, "vertices", t, np.int32, 3))
    assert np.array_equal(arr.triangle_loops, _rna(me.loop_triangles, "loops", t, np.int32, 3))
    assert np.array_equal(arr.triangle_polygons, _rna(me.loop_triangles, "polygon_index", t, np.int32))
    assert (p == t) == triangulate


def test_uv_writer_round_trip_and_ownership(scene, addon_module):
    w = addon_module("ddg_addon.writers")
    bridge = addon_module("ddg_addon.bridge")
    bpy.ops.mesh.primitive_plane_add()
    me = bpy.context.object.data
    user_uv, _ = bridge.read_uv(me, "UVMap")
    uv = np.random.default_rng(2).random((len(me.loops), 2))
    w.write_uv(me, uv)  # -> DDG_Conformal
    got, pinned = bridge.read_uv(me, "DDG_Conformal")
    assert np.allclose(got, uv, atol=1e-6) and not pinned.any()
    assert np.allclose(bridge.read_uv(me, "UVMap")[0], user_uv)  # the user's map is untouched
    with pytest.raises(PermissionError):
        w.write_uv(me, uv, name="UVMap")
    w.write_uv(me, uv, name="UVMap", replace=True)  # the user picked it
    assert np.allclose(bridge.read_uv(me, "UVMap")[0], uv, atol=1e-6)
    mask = np.zeros(len(me.loops), bool)
    mask[:2] = True
    w.write_uv(me, np.zeros_like(uv), loop_mask=mask)
    got, _ = bridge.read_uv(me, "DDG_Conformal")
    assert np.allclose(got[:2], 0) and np.allclose(got[2:], uv[2:], atol=1e-6)


def test_attribute_writers_round_trip(scene, addon_module):
    w = addon_module("ddg_addon.writers")
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=1)
    obj = bpy.context.object
    n = len(obj.data.vertices)
    vals = np.linspace(-1, 1, n)
    w.write_point_attribute(obj.data, "ddg_test", vals)
    assert np.allclose(attribute(obj, "ddg_test"), vals, atol=1e-6)
    vec = np.random.default_rng(0).random((n, 3))
    w.write_point_attribute(obj.data, "ddg_test", vec, data_type="FLOAT_VECTOR")  # type change replaces it
    assert np.allclose(attribute(obj, "ddg_test"), vec, atol=1e-6)
    obj.data.attributes.new("mine", "FLOAT", "POINT")
    with pytest.raises(PermissionError):
        w.write_point_attribute(obj.data, "mine", vals)


def test_curve_writer_and_curve_shape_keys(scene, addon_module):
    w = addon_module("ddg_addon.writers")
    t = np.linspace(0, 1, 11)
    line = np.stack([t, np.zeros_like(t), np.zeros_like(t)], 1)
    obj = w.write_curve_object("rope", [(line, False), (line + [0, 1, 0], True)], tilt=[t, 2 * t])
    assert [len(s.points) for s in obj.data.splines] == [11, 11]
    assert obj.data.splines[1].use_cyclic_u
    keys = w.CurveShapeKeyWriter(obj, "ddg_rod_")
    frames = {}
    for f in (1, 2, 3):
        pts = np.vstack([line, line + [0, 1, 0]]) + [0, 0, 0.1 * f]
        frames[f] = pts
        keys.write(f, pts, tilt=np.full(22, 0.5 * f))
    assert keys.finish() == [1, 2, 3]
    for f in (1, 2, 3):
        scene.frame_set(f)
        dg = bpy.context.evaluated_depsgraph_get()
        kb = obj.data.shape_keys.key_blocks[f"ddg_rod_{f:04d}"]
        assert kb.value == pytest.approx(1.0)
        co = np.array([p.co for p in kb.data])
        assert np.allclose(co, frames[f], atol=1e-6)
        assert np.allclose([p.tilt for p in kb.data], 0.5 * f)


def test_cli_bake_all_subprocess(scene, tmp_path):
    obj, _ = _noisy_sphere(scene, frames=3)
    obj.ddg_flow.enabled = True
    obj.ddg_flow.output = "SHAPE_KEYS"
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 1
    scene.render.resolution_x, scene.render.resolution_y = 32, 18
    scene.render.filepath = str(tmp_path / "frame_")
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (0, -6, 0)
    cam.rotation_euler = (1.5708, 0, 0)
    scene.camera = cam
    shot = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(shot))
    cli = Path(sys.modules["bl_ext.user_default.ddg_physics"].__file__).parent / "ddg_addon" / "cli.py"
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(USER_DIR))
    out = tmp_path / "baked.blend"
    res = subprocess.run([sys.executable, str(cli), str(shot), "--bake-all", "--output", str(out), "--render"],
                         env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "Curvature Flow on Icosphere: ok" in res.stdout
    assert "DDG Curvature Flow: 3/3" in res.stdout  # line-based progress in the background
    assert sorted(p.name for p in tmp_path.glob("frame_*.png")) == ["frame_0001.png", "frame_0002.png", "frame_0003.png"]
    bpy.ops.wm.open_mainfile(filepath=str(out))
    keys = bpy.data.objects["Icosphere"].data.shape_keys.key_blocks
    assert [k.name for k in keys] == ["Basis", "ddg_flow_0001", "ddg_flow_0002", "ddg_flow_0003"]
    # errors give a non-zero exit code
    bad = subprocess.run([sys.executable, str(cli), str(tmp_path / "missing.blend"), "--bake-all"],
                         env=env, capture_output=True, text=True, timeout=300)
    assert bad.returncode != 0
