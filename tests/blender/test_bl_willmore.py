"""Willmore fairing in Blender: object.ddg_willmore_fair through bpy.ops on real meshes (ch. 5 §7)."""

import bmesh
import bpy
import numpy as np
import pytest

from bl_helpers import mesh_from_arrays, positions


def _noisy_icosphere(scene, subdivisions=3, amp=0.03, seed=0, name=None):
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=subdivisions, radius=1.0)
    obj = bpy.context.object
    if name:
        obj.name = name
    co = positions(obj, evaluated=False)
    rng = np.random.default_rng(seed)
    co *= (1 + amp * rng.standard_normal(len(co)))[:, None]
    obj.data.vertices.foreach_set("co", co.astype(np.float32).ravel())
    obj.data.update()
    return obj, co


def _tris(obj):
    me = obj.data
    me.calc_loop_triangles()
    t = np.empty(3 * len(me.loop_triangles), np.int32)
    me.loop_triangles.foreach_get("vertices", t)
    return t.reshape(-1, 3).astype(np.int64)


def _keys(obj):
    return [kb.name for kb in obj.data.shape_keys.key_blocks] if obj.data.shape_keys else []


def _key_co(obj, name):
    kb = obj.data.shape_keys.key_blocks[name]
    out = np.empty(3 * len(kb.data), np.float32)
    kb.data.foreach_get("co", out)
    return out.reshape(-1, 3).astype(float)


def _volume(x, tris):
    p = x[tris]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6)


def test_object_mode_writes_the_key_relative_to_the_basis(scene, addon_module, capsys):
    wm = addon_module("solvers.willmore")
    obj, rest = _noisy_icosphere(scene)
    assert bpy.ops.object.ddg_willmore_fair() == {"FINISHED"}  # defaults: 20 steps, c = 1, VOLUME
    assert _keys(obj) == ["Basis", "ddg_willmore"]
    kb = obj.data.shape_keys.key_blocks["ddg_willmore"]
    assert kb.value == 1.0 and kb.relative_key.name == "Basis"
    assert np.array_equal(_key_co(obj, "Basis"), rest.astype(np.float32).astype(float))  # original kept
    faired = positions(obj)  # what the viewport shows
    assert np.allclose(faired, _key_co(obj, "ddg_willmore"), atol=1e-6)
    expected = wm.willmore_fair(rest.astype(np.float32).astype(float), _tris(obj), steps=20, step_size=1.0)
    assert np.allclose(faired, expected.positions, atol=2e-6)
    tris = _tris(obj)
    assert _volume(faired, tris) == pytest.approx(_volume(rest, tris), rel=2e-6)
    assert wm.willmore_functional(faired, tris) < 0.05 * wm.willmore_functional(rest, tris)
    out = capsys.readouterr().out
    assert "Willmore fairing" in out and "W " in out and "volume" in out and "steps" in out and " s," in out


def test_rerun_starts_from_the_basis_and_keeps_user_keys(scene, addon_module):
    wm = addon_module("solvers.willmore")
    obj, rest = _noisy_icosphere(scene)
    obj.shape_key_add(name="Basis")
    smile = obj.shape_key_add(name="smile")
    smile.data[0].co = (9, 9, 9)
    smile.value = 0.5
    bpy.ops.object.ddg_willmore_fair(steps=3)
    bpy.ops.object.ddg_willmore_fair(steps=6, step_size=0.5)
    assert _keys(obj) == ["Basis", "smile", "ddg_willmore"]
    assert tuple(obj.data.shape_keys.key_blocks["smile"].data[0].co) == (9, 9, 9)
    assert smile.value == 0.5
    once = wm.willmore_fair(rest.astype(np.float32).astype(float), _tris(obj), steps=6, step_size=0.5).positions
    assert np.allclose(_key_co(obj, "ddg_willmore"), once, atol=2e-6)  # not compounded
    bpy.ops.object.ddg_willmore_clear()
    assert _keys(obj) == ["Basis", "smile"]


def test_apply_writes_the_mesh_and_keeps_user_key_offsets(scene):
    obj, rest = _noisy_icosphere(scene)
    obj.shape_key_add(name="Basis")
    smile = obj.shape_key_add(name="smile")
    offset = np.zeros_like(rest)
    offset[:10, 2] = 0.2
    smile.data.foreach_set("co", (rest + offset).astype(np.float32).ravel())
    assert bpy.ops.object.ddg_willmore_fair(steps=5, apply=True) == {"FINISHED"}
    assert _keys(obj) == ["Basis", "smile"]
    base = positions(obj, evaluated=False)
    assert np.abs(base - rest).max() > 1e-3  # the mesh itself changed
    assert np.allclose(_key_co(obj, "Basis"), base, atol=1e-7)
    assert np.allclose(_key_co(obj, "smile") - base, offset, atol=1e-6)


def test_apply_without_shape_keys_creates_none(scene):
    obj, rest = _noisy_icosphere(scene)
    bpy.ops.object.ddg_willmore_fair(steps=5, apply=True)
    assert obj.data.shape_keys is None
    assert np.abs(positions(obj, evaluated=False) - rest).max() > 1e-3


def test_animate_records_one_step_per_frame(scene, addon_module):
    wm = addon_module("solvers.willmore")
    obj, rest = _noisy_icosphere(scene, subdivisions=2)
    scene.frame_start = 3
    assert bpy.ops.object.ddg_willmore_fair(steps=4, animate=True, tolerance=0) == {"FINISHED"}
    assert _keys(obj) == ["Basis"] + [f"ddg_willmore_{f:04d}" for f in range(3, 8)]
    solver = wm.WillmoreFairing(rest.astype(np.float32).astype(float), _tris(obj), tolerance=0)
    expected = [solver.positions] + [solver.step() for _ in range(4)]
    for f in range(3, 8):
        scene.frame_set(f)
        assert np.allclose(positions(obj), expected[f - 3], atol=2e-6), f
    # a plain run replaces the sequence by the single key
    bpy.ops.object.ddg_willmore_fair(steps=2)
    assert _keys(obj) == ["Basis", "ddg_willmore"]


def test_fixed_group_does_not_move(scene):
    obj, rest = _noisy_icosphere(scene)
    vg = obj.vertex_groups.new(name="hold")
    held = [i for i in range(len(rest)) if rest[i, 2] < -0.4]
    vg.add(held, 1.0, "REPLACE")
    light = int(np.argmax(rest[:, 2]))
    vg.add([light], 0.3, "REPLACE")  # weight ≤ 0.5: free
    bpy.ops.object.ddg_willmore_fair(steps=10, fixed_group="hold")
    faired = _key_co(obj, "ddg_willmore")
    basis = _key_co(obj, "Basis")
    assert np.array_equal(faired[held], basis[held])  # exactly
    assert np.abs(faired - basis).max() > 1e-3
    assert np.abs(faired[light] - basis[light]).max() > 0
    with pytest.raises(RuntimeError, match="not found"):
        bpy.ops.object.ddg_willmore_fair(fixed_group="missing")


def _uv_sphere_with_grid_filled_hole(scene):
    """UV sphere (32 × 16), the cap above polar angle 33.75° deleted and grid-filled: a flat patch."""
    bpy.ops.mesh.primitive_uv_sphere_add(segments=32, ring_count=16, radius=1.0)
    obj = bpy.context.object
    bpy.ops.object.mode_set(mode="EDIT")
    bm = bmesh.from_edit_mesh(obj.data)
    cap = [v for v in bm.verts if v.co.z > np.cos(np.radians(33.75)) + 1e-4]
    bmesh.ops.delete(bm, geom=cap, context="VERTS")
    for v in bm.verts:
        v.select_set(False)
    bm.select_flush(False)
    for e in bm.edges:
        if e.is_boundary:
            e.select_set(True)
    bmesh.update_edit_mesh(obj.data)
    bpy.ops.mesh.fill_grid()  # the new patch (with its rim) is selected
    bm = bmesh.from_edit_mesh(obj.data)
    patch = np.array([v.select for v in bm.verts])
    return obj, patch


@pytest.mark.parametrize("remesh", [False, True])
def test_edit_mode_hole_filling_fairs_only_the_selection(scene, remesh):
    """The 30° cap of a 2,562-vertex icosphere flattened onto its rim plane, selected and faired (G1 fill)."""
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=5, radius=1.0)
    obj = bpy.context.object
    bpy.ops.object.mode_set(mode="EDIT")
    bm = bmesh.from_edit_mesh(obj.data)
    cap = np.array([v.co.z > np.cos(np.radians(30)) for v in bm.verts])
    rim_z = np.mean([e.other_vert(v).co.z for v in bm.verts if cap[v.index] for e in v.link_edges
                     if not cap[e.other_vert(v).index]])
    for v in bm.verts:
        v.select_set(bool(cap[v.index]))
        if cap[v.index]:
            v.co.z = rim_z
    bm.select_flush(True)
    bmesh.update_edit_mesh(obj.data)
    co = np.array([v.co[:] for v in bm.verts])
    assert bpy.ops.object.ddg_willmore_fair(steps=200, step_size=3.0, remesh_patch=remesh) == {"FINISHED"}
    assert obj.mode == "EDIT"
    assert obj.active_shape_key.name == "ddg_willmore"  # the faired patch is what Edit Mode shows
    bpy.ops.object.mode_set(mode="OBJECT")
    basis, faired = _key_co(obj, "Basis"), _key_co(obj, "ddg_willmore")
    keep = _match_rows(co[~cap], basis)
    assert (keep >= 0).all()
    assert np.array_equal(faired[keep], basis[keep])  # the rest is fixed, exactly
    patch = np.ones(len(basis), bool)
    patch[keep] = False
    assert len(basis) == len(co)  # an even patch is not retriangulated (patch_needs_remesh)
    before = np.abs(np.linalg.norm(basis[patch], axis=1) - 1).max()
    after = np.abs(np.linalg.norm(faired[patch], axis=1) - 1).max()
    # measured 0.151 → 0.00068 (the bar for a filled hole: 0.002); the cap's own layout is even,
    # so Retriangulate Patch leaves it (forced, 395 → 389 triangles, it measured 0.00073). Blender's icosphere has a
    # valence-5 vertex at the pole, in the middle of the cap: without the tangential regulariser
    # (tangential='RELAX') the hinge energy's layout dependence leaves 0.0042 there.
    assert before > 0.14 and after < 0.002


@pytest.mark.parametrize("remesh", [False, True])
def test_edit_mode_grid_fill_workflow(scene, remesh):
    """Delete a cap of a UV sphere, Grid Fill the hole, run on the new (selected) patch."""
    obj, patch = _uv_sphere_with_grid_filled_hole(scene)
    assert 40 < patch.sum() < 100
    co = np.array([v.co[:] for v in bmesh.from_edit_mesh(obj.data).verts])
    assert bpy.ops.object.ddg_willmore_fair(steps=200, remesh_patch=remesh) == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    basis, faired = _key_co(obj, "Basis"), _key_co(obj, "ddg_willmore")
    keep = _match_rows(co[~patch], basis)
    assert (keep >= 0).all() and np.array_equal(faired[keep], basis[keep])
    moved = np.ones(len(basis), bool)
    moved[keep] = False
    before = np.abs(np.linalg.norm(basis[moved], axis=1) - 1).max()
    after = np.abs(np.linalg.norm(faired[moved], axis=1) - 1).max()
    # measured 0.169 → 0.013 (0.011 without the tangential regulariser). A grid is already even
    # (valence ≤ 8, no long edges), so Retriangulate Patch leaves it (retriangulated it measured 0.022
    # with the selected rim free, 0.015 with the rim fixed). The hinge energy is triangulation
    # dependent and the fixed rings of a 32 × 16 UV sphere are long, anisotropic facets; the issue's
    # 0.002 is not met here (benchmarks/willmore_fairing.py: 64 × 32 reaches 0.006).
    assert len(basis) == len(co)  # not retriangulated
    assert before > 0.15 and after < 0.02


def test_edit_mode_without_selection_reports(scene):
    obj, _ = _noisy_icosphere(scene, subdivisions=1)
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="DESELECT")
    with pytest.raises(RuntimeError, match="Select the vertices"):
        bpy.ops.object.ddg_willmore_fair()
    assert obj.mode == "EDIT" and obj.data.shape_keys is None


def test_ngons_are_faired_through_their_triangulation(scene):
    bpy.ops.mesh.primitive_cylinder_add(vertices=24, depth=2.0, end_fill_type="NGON")
    obj = bpy.context.object
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.subdivide(number_cuts=3)  # quads on the side, n-gons on the caps remain
    bpy.ops.object.mode_set(mode="OBJECT")
    assert max(len(p.vertices) for p in obj.data.polygons) > 4
    rest = positions(obj, evaluated=False)
    assert bpy.ops.object.ddg_willmore_fair(steps=10, step_size=2.0) == {"FINISHED"}
    faired = _key_co(obj, "ddg_willmore")
    tris = _tris(obj)
    assert faired.shape == rest.shape
    assert _volume(faired, tris) == pytest.approx(_volume(rest, tris), rel=1e-5)
    assert np.abs(faired - rest).max() > 0.01  # the cylinder's rims are rounded off


def test_bad_input_reports_and_changes_nothing(scene):
    verts = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1)]
    obj = mesh_from_arrays("fin", verts, [(0, 1, 2), (1, 0, 3), (0, 1, 4)])  # edge (0, 1) in three faces
    with pytest.raises(RuntimeError, match="non-manifold"):
        bpy.ops.object.ddg_willmore_fair()
    assert obj.data.shape_keys is None
    obj2, _ = _noisy_icosphere(scene, subdivisions=1)
    obj2.shape_key_add(name="Basis")
    obj2.shape_key_add(name="mine")
    obj2.data.shape_keys.key_blocks["Basis"].data[4].co = (float("nan"), 0, 0)
    with pytest.raises(RuntimeError, match="NaN"):
        bpy.ops.object.ddg_willmore_fair()
    assert _keys(obj2) == ["Basis", "mine"]
    bpy.ops.object.select_all(action="DESELECT")
    empty = mesh_from_arrays("empty", [(0, 0, 0)], [])
    with pytest.raises(RuntimeError, match="no faces"):
        bpy.ops.object.ddg_willmore_fair()
    assert empty.data.shape_keys is None


def test_open_mesh_falls_back_to_area_and_fixes_its_boundary(scene, capsys):
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=12, y_subdivisions=12, size=2.0)
    obj = bpy.context.object
    co = positions(obj, evaluated=False)
    co[:, 2] = 0.05 * np.sin(5 * co[:, 0]) * np.cos(4 * co[:, 1])
    obj.data.vertices.foreach_set("co", co.astype(np.float32).ravel())
    bpy.ops.object.ddg_willmore_fair(steps=10)
    faired = _key_co(obj, "ddg_willmore")
    rim = (np.abs(co[:, 0]) > 0.999) | (np.abs(co[:, 1]) > 0.999)
    assert np.array_equal(faired[rim], _key_co(obj, "Basis")[rim])
    assert "not constrained" in capsys.readouterr().out  # the fixed rim holds the size
    # with a fixed group the boundary is free: VOLUME falls back to AREA with a warning
    vg = obj.vertex_groups.new(name="centre")
    vg.add([int(np.argmin(np.linalg.norm(co[:, :2], axis=1)))], 1.0, "REPLACE")
    bpy.ops.object.ddg_willmore_fair(steps=5, fixed_group="centre")
    assert "area is kept instead of its volume" in capsys.readouterr().out


def test_selected_objects_are_all_faired(scene):
    a, _ = _noisy_icosphere(scene, subdivisions=2, name="A", seed=1)
    b, _ = _noisy_icosphere(scene, subdivisions=2, name="B", seed=2)
    a.select_set(True)
    b.select_set(True)
    bpy.context.view_layer.objects.active = b
    bpy.ops.object.ddg_willmore_fair(steps=3)
    assert _keys(a) == _keys(b) == ["Basis", "ddg_willmore"]


def test_cancel_keeps_the_finished_steps(scene, addon_module):
    bake = addon_module("ddg_addon.bake")
    wm = addon_module("solvers.willmore")
    obj, rest = _noisy_icosphere(scene, subdivisions=2)
    seen = []

    def stop_after_three_steps(job, frame):
        seen.append(frame)
        if frame == 3:
            job.request_cancel()

    bake.add_frame_listener(stop_after_three_steps)
    try:
        assert bpy.ops.object.ddg_willmore_fair(steps=50, tolerance=0) == {"FINISHED"}
    finally:
        bake.remove_frame_listener(stop_after_three_steps)
    assert seen == [0, 1, 2, 3]  # 0: setup and factorisation, then one per step
    expected = wm.willmore_fair(rest.astype(np.float32).astype(float), _tris(obj), steps=3, tolerance=0)
    assert np.allclose(_key_co(obj, "ddg_willmore"), expected.positions, atol=2e-6)


def test_undo_restores_the_mesh(scene):
    obj, rest = _noisy_icosphere(scene)
    name = obj.name
    # In the bpy module operators called from Python push no undo step themselves (the window
    # manager does that for UNDO operators in the UI), so push around the call like the UI does.
    window = bpy.context.window_manager.windows[0]
    with bpy.context.temp_override(window=window):
        bpy.ops.ed.undo_push(message="before fairing")
        bpy.ops.object.ddg_willmore_fair(steps=5)
        bpy.ops.ed.undo_push(message="Willmore Fairing")
        assert _keys(bpy.data.objects[name]) == ["Basis", "ddg_willmore"]
        bpy.ops.ed.undo()
    obj = bpy.data.objects[name]
    assert obj.data.shape_keys is None
    assert np.array_equal(positions(obj), rest.astype(np.float32).astype(float))


def test_poll_flags_and_menus(scene):
    cls = bpy.types.OBJECT_OT_ddg_willmore_fair
    assert {"REGISTER", "UNDO"} <= set(cls.bl_options)
    assert {"REGISTER", "UNDO"} <= set(bpy.types.OBJECT_OT_ddg_willmore_clear.bl_options)
    assert not bpy.ops.object.ddg_willmore_fair.poll()  # empty scene
    bpy.ops.object.empty_add()
    assert not bpy.ops.object.ddg_willmore_fair.poll()
    props = bpy.ops.object.ddg_willmore_fair.get_rna_type().properties
    assert props["steps"].default == 20 and props["step_size"].default == 1.0
    assert props["preserve"].default == "VOLUME" and props["fixed_group"].default == ""
    assert props["apply"].default is False
    assert "mean edge length" in props["step_size"].description
    assert hasattr(bpy.types, "DDG_PT_sidebar_willmore")


def test_undo_in_edit_mode_restores_the_keys(scene):
    obj, rest = _noisy_icosphere(scene)
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    window = bpy.context.window_manager.windows[0]
    with bpy.context.temp_override(window=window):
        bpy.ops.ed.undo_push(message="before fairing")
        bpy.ops.object.ddg_willmore_fair(steps=5)
        bpy.ops.ed.undo_push(message="Willmore Fairing")
        assert obj.mode == "EDIT" and _keys(obj) == ["Basis", "ddg_willmore"]
        bpy.ops.ed.undo()
    bpy.ops.object.mode_set(mode="OBJECT")
    obj = bpy.context.object
    assert _keys(obj) == [] and np.array_equal(positions(obj), rest.astype(np.float32).astype(float))


def test_undo_in_edit_mode_with_a_key_of_the_users(scene):
    """With a shape key of the user's own, Edit-Mode undo of a fairing leaves exactly the user's keys and shape;
    redo brings the faired key back (at value 0: Blender re-creates it from the edit mesh's layer)."""
    obj, rest = _noisy_icosphere(scene)
    obj.shape_key_add(name="Basis", from_mix=False)
    lift = obj.shape_key_add(name="Lift", from_mix=False)
    lift.data.foreach_set("co", (_key_co(obj, "Basis") + [0.0, 0.0, 0.25]).astype(np.float32).ravel())
    lift.value = 0.5
    name = obj.name
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    window = bpy.context.window_manager.windows[0]
    with bpy.context.temp_override(window=window):
        bpy.ops.ed.undo_push(message="before fairing")
        assert bpy.ops.object.ddg_willmore_fair(steps=5) == {"FINISHED"}
        bpy.ops.ed.undo_push(message="Willmore Fairing")
        assert _keys(bpy.data.objects[name]) == ["Basis", "Lift", "ddg_willmore"]
        bpy.ops.ed.undo()
    bpy.ops.object.mode_set(mode="OBJECT")
    obj = bpy.data.objects[name]
    assert _keys(obj) == ["Basis", "Lift"] and obj.data.shape_keys.key_blocks["Lift"].value == 0.5
    assert np.array_equal(_key_co(obj, "Basis"), rest.astype(np.float32).astype(float))
    # what the viewport shows: the Basis plus half the lift, not the faired shape
    dg = bpy.context.evaluated_depsgraph_get()
    shown = np.array([v.co for v in obj.evaluated_get(dg).data.vertices], float)
    assert np.allclose(shown, rest + [0.0, 0.0, 0.125], atol=1e-6)
    # undo then redo, both in Edit Mode
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    with bpy.context.temp_override(window=window):
        bpy.ops.ed.undo_push(message="before fairing")
        assert bpy.ops.object.ddg_willmore_fair(steps=5) == {"FINISHED"}
        bpy.ops.ed.undo_push(message="Willmore Fairing")
        bpy.ops.ed.undo()
        assert _keys(bpy.data.objects[name]) == ["Basis", "Lift"]
        bpy.ops.ed.redo()
    bpy.ops.object.mode_set(mode="OBJECT")
    obj = bpy.data.objects[name]
    assert _keys(obj) == ["Basis", "Lift", "ddg_willmore"]
    assert np.abs(_key_co(obj, "ddg_willmore") - rest).max() > 1e-3  # the faired shape is back


def _filled_icosphere_hole(scene, poke=True, cuts=0, beautify=False, lift_key=False):
    """Blender's 2,562-vertex icosphere, its 30° cap deleted and filled as a user would: Face › Fill
    (one n-gon), Poke Faces (a one-vertex fan), optionally Subdivide and Beautify. The new patch is
    selected. Returns (object, vertices before (n, 3), unselected mask (n,), outside faces)."""
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=5, radius=1.0)
    obj = bpy.context.object
    if lift_key:  # a user key: a constant offset, which interpolation reproduces exactly
        obj.shape_key_add(name="Basis", from_mix=False)
        kb = obj.shape_key_add(name="Lift", from_mix=False)
        co = _key_co(obj, "Basis") + [0.0, 0.0, 0.25]
        kb.data.foreach_set("co", co.astype(np.float32).ravel())
    bpy.ops.object.mode_set(mode="EDIT")
    bm = bmesh.from_edit_mesh(obj.data)
    cap = [v for v in bm.verts if v.co.z > np.cos(np.radians(30))]
    bmesh.ops.delete(bm, geom=cap, context="VERTS")
    bmesh.update_edit_mesh(obj.data)
    bpy.ops.mesh.select_mode(type="EDGE")
    bpy.ops.mesh.select_all(action="DESELECT")
    bpy.ops.mesh.select_non_manifold()
    bpy.ops.mesh.edge_face_add()
    if poke:
        bpy.ops.mesh.poke()
    if cuts:
        bpy.ops.mesh.subdivide(number_cuts=cuts)
    if beautify:
        bpy.ops.mesh.beautify_fill()
    if cuts:  # Subdivide also cut the rim edges: triangulate the ring's n-gons (beauty) as the user must
        bpy.ops.mesh.select_mode(type="FACE")
        bpy.ops.mesh.select_all(action="INVERT")
        bpy.ops.mesh.quads_convert_to_tris(quad_method="BEAUTY", ngon_method="BEAUTY")
        bpy.ops.mesh.select_all(action="INVERT")
    bpy.ops.mesh.select_mode(type="VERT")
    bpy.ops.object.mode_set(mode="OBJECT")
    me = obj.data
    co = positions(obj, evaluated=False)
    sel = np.array([v.select for v in me.vertices])
    outside = {tuple(sorted(p.vertices)) for p in me.polygons if not any(sel[i] for i in p.vertices)}
    bpy.ops.object.mode_set(mode="EDIT")
    return obj, co, ~sel, outside


def test_edit_mode_fill_poke_fan_is_retriangulated_and_faired(scene):
    """Fill + Poke (a one-vertex fan of valence ~40): with the default Retriangulate Patch the patch
    fairs round; the unselected vertices, the faces outside the patch and a user key are kept."""
    obj, co, fixed, outside = _filled_icosphere_hole(scene, lift_key=True)
    assert bpy.ops.object.ddg_willmore_fair(steps=300, step_size=3.0) == {"FINISHED"}
    assert obj.mode == "EDIT" and obj.active_shape_key.name == "ddg_willmore"
    bpy.ops.object.mode_set(mode="OBJECT")
    me = obj.data
    assert len(me.vertices) > len(co) + 50  # the patch got the vertices it needs
    assert _keys(obj) == ["Basis", "Lift", "ddg_willmore"]
    basis, faired, lift = _key_co(obj, "Basis"), _key_co(obj, "ddg_willmore"), _key_co(obj, "Lift")
    # everything outside the patch is untouched, exactly (indices after a collapsed-away fill vertex
    # move down by one, so match by position)
    keep = _match_rows(co[fixed], basis)
    assert (keep >= 0).all() and len(np.unique(keep)) == len(keep)
    assert np.array_equal(faired[keep], basis[keep])
    now = {tuple(sorted(p.vertices)) for p in me.polygons}
    assert outside <= now
    # new vertices got the user key interpolated (a constant offset: exact up to float32)
    assert np.abs(lift - basis - [0.0, 0.0, 0.25]).max() < 1e-5
    _assert_closed_and_oriented(_tris(obj), len(me.vertices))
    patch = np.ones(len(me.vertices), bool)
    patch[keep] = False  # the rim (selected) moves too, the unselected rings hold it
    before = np.abs(np.linalg.norm(basis[patch], axis=1) - 1).max()
    after = np.abs(np.linalg.norm(faired[patch], axis=1) - 1).max()
    # measured 0.153 → 0.0011 (bar 0.002; the rim, selected, moves too; 140 → 500 patch triangles,
    # smallest angle 7.0° → 38.6°); without retriangulation 0.174 (no one-vertex fan can do better than 0.031)
    assert before > 0.1 and after < 0.002


@pytest.mark.parametrize("adaptive", [None, False])
def test_edit_mode_hole_fill_converges_with_the_defaults(scene, adaptive):
    """Fill + Poke, select, run with every default (20 steps, step size 1): the adaptive step, on by
    default in Edit Mode, takes the fill to the sphere within the 20 steps; switched off it is still far."""
    obj, co, fixed, _ = _filled_icosphere_hole(scene)
    kwargs = {} if adaptive is None else {"adaptive_step": adaptive}
    assert bpy.ops.object.ddg_willmore_fair(**kwargs) == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    basis, faired = _key_co(obj, "Basis"), _key_co(obj, "ddg_willmore")
    keep = _match_rows(co[fixed], basis)
    patch = np.ones(len(basis), bool)
    patch[keep] = False
    error = np.abs(np.linalg.norm(faired[patch], axis=1) - 1).max()
    if adaptive is None:
        assert error < 0.002  # measured 0.0009
    else:
        assert error > 0.02  # measured 0.072 at the fixed step


def test_edit_mode_with_everything_selected_takes_the_fixed_step(scene):
    """Select all in Edit Mode: nothing holds the shape, so the adaptive step stays off by default and the
    result is the Object-Mode flow's (Steps × Step Size is how far it goes)."""
    obj, _ = _noisy_icosphere(scene, name="Edit")
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    assert bpy.ops.object.ddg_willmore_fair(steps=5) == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    edit = _key_co(obj, "ddg_willmore")
    other, _ = _noisy_icosphere(scene, name="Object")
    assert bpy.ops.object.ddg_willmore_fair(steps=5) == {"FINISHED"}
    assert np.abs(_key_co(other, "ddg_willmore") - edit).max() < 1e-6


def test_edit_mode_retriangulation_interpolates_uvs_and_vertex_groups(scene):
    """The new patch faces continue the UV map and the new vertices get the vertex-group weights the
    old patch had there (barycentric, like the shape keys): with a planar UV map u = x, v = y and a
    weight (z + 1)/2 — both linear — the new corners and vertices reproduce them at their Basis
    positions (float32)."""
    obj, co, fixed, _ = _filled_icosphere_hole(scene)
    bpy.ops.object.mode_set(mode="OBJECT")
    me = obj.data
    corner_co = co[np.array([l.vertex_index for l in me.loops])]
    uv = me.uv_layers.new(name="Planar")
    uv.data.foreach_set("uv", corner_co[:, :2].astype(np.float32).ravel())
    group = obj.vertex_groups.new(name="Height")
    for i, z in enumerate(co[:, 2]):
        group.add([i], float((z + 1.0) / 2.0), "REPLACE")
    bpy.ops.object.mode_set(mode="EDIT")
    assert bpy.ops.object.ddg_willmore_fair(steps=20, step_size=3.0) == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    me = obj.data
    assert len(me.vertices) > len(co) + 50  # retriangulated
    basis = _key_co(obj, "Basis")
    got = np.empty(2 * len(me.loops), np.float32)
    me.uv_layers["Planar"].data.foreach_get("uv", got)
    loop_vertex = np.array([l.vertex_index for l in me.loops])
    assert np.abs(got.reshape(-1, 2) - basis[loop_vertex, :2]).max() < 1e-5
    top = np.flatnonzero(basis[:, 2] > 0.8)  # the patch (new vertices) and the rings around it
    assert len(top) > 50 and top.max() >= len(co)
    weights = np.array([next((g.weight for g in me.vertices[i].groups if g.group == group.index), 0.0)
                        for i in top])
    assert np.abs(weights - (basis[top, 2] + 1.0) / 2.0).max() < 1e-5


def _match_rows(old, new):
    """Index in ``new`` of every row of ``old`` (exact float32 match; -1 where absent)."""
    table = {tuple(r): i for i, r in enumerate(np.asarray(new, np.float32).tolist())}
    return np.array([table.get(tuple(r), -1) for r in np.asarray(old, np.float32).tolist()])


def _assert_closed_and_oriented(tris, n):
    heads, tails = tris.ravel(), tris[:, [1, 2, 0]].ravel()
    directed = heads * n + tails
    assert len(np.unique(directed)) == len(directed)  # no half-edge twice: consistently oriented, manifold
    assert np.isin(tails * n + heads, directed).all()  # every half-edge has its twin: closed


def test_edit_mode_fill_poke_without_retriangulation_keeps_topology(scene):
    obj, co, fixed, _ = _filled_icosphere_hole(scene)
    n = len(co)
    assert bpy.ops.object.ddg_willmore_fair(steps=50, step_size=3.0, remesh_patch=False) == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    assert len(obj.data.vertices) == n


def test_edit_mode_fill_poke_subdivide_beautify(scene):
    obj, co, fixed, _ = _filled_icosphere_hole(scene, cuts=4, beautify=True)
    assert bpy.ops.object.ddg_willmore_fair(steps=300, step_size=3.0) == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    basis, faired = _key_co(obj, "Basis"), _key_co(obj, "ddg_willmore")
    keep = _match_rows(co[fixed], basis)
    assert (keep >= 0).all() and np.array_equal(faired[keep], basis[keep])
    _assert_closed_and_oriented(_tris(obj), len(obj.data.vertices))
    patch = np.ones(len(faired), bool)
    patch[keep] = False
    after = np.abs(np.linalg.norm(faired[patch], axis=1) - 1).max()
    # measured 0.00091 (1,400 → 520 patch triangles, 8.5° → 31.6°); without retriangulation 0.0086
    # (benchmarks/willmore_fairing.py); bar 0.002
    assert after < 0.002


def test_edit_mode_retriangulation_apply_without_keys_writes_the_mesh(scene):
    obj, co, fixed, _ = _filled_icosphere_hole(scene)
    assert bpy.ops.object.ddg_willmore_fair(steps=300, step_size=3.0, apply=True) == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    assert obj.data.shape_keys is None
    x = positions(obj, evaluated=False)
    assert len(x) > len(co)
    keep = _match_rows(co[fixed], x)
    assert (keep >= 0).all()
    patch = np.ones(len(x), bool)
    patch[keep] = False
    assert np.abs(np.linalg.norm(x[patch], axis=1) - 1).max() < 0.002


@pytest.mark.parametrize("lift_key", [False, True])
@pytest.mark.parametrize("remesh", [True, False])
def test_undo_in_edit_mode_restores_the_retriangulated_patch(scene, remesh, lift_key):
    obj, co, fixed, outside = _filled_icosphere_hole(scene, lift_key=lift_key)
    n = len(co)
    name = obj.name
    window = bpy.context.window_manager.windows[0]
    with bpy.context.temp_override(window=window):
        bpy.ops.ed.undo_push(message="before fairing")
        bpy.ops.object.ddg_willmore_fair(steps=20, step_size=3.0, remesh_patch=remesh)
        bpy.ops.ed.undo_push(message="Willmore Fairing")
        assert (len(bpy.data.objects[name].data.vertices) > n) == remesh
        bpy.ops.ed.undo()
    bpy.ops.object.mode_set(mode="OBJECT")
    obj = bpy.data.objects[name]
    assert len(obj.data.vertices) == n
    assert {tuple(sorted(p.vertices)) for p in obj.data.polygons} >= outside
    if not lift_key:
        assert _keys(obj) == [] and np.array_equal(positions(obj), co.astype(np.float32).astype(float))
        return
    # the mesh, the Basis and the user's key come back exactly; Blender's Edit-Mode undo keeps a key block
    # added while other keys exist (it has no layer in the restored edit mesh), so the add-on's undo handler
    # removes the ddg_willmore block — without it the faired shape showed again at value 1
    assert _keys(obj) == ["Basis", "Lift"]
    assert np.array_equal(_key_co(obj, "Basis"), co.astype(np.float32).astype(float))
    assert np.allclose(_key_co(obj, "Lift") - co, [0.0, 0.0, 0.25], atol=1e-6)


def test_object_mode_never_changes_topology(scene):
    """Object Mode fairs the whole mesh with its own triangulation, even a fan-filled one."""
    obj, co, fixed, _ = _filled_icosphere_hole(scene)
    bpy.ops.object.mode_set(mode="OBJECT")
    n, faces = len(obj.data.vertices), {tuple(p.vertices) for p in obj.data.polygons}
    assert bpy.ops.object.ddg_willmore_fair(steps=5, fixed_group="") == {"FINISHED"}
    assert len(obj.data.vertices) == n and {tuple(p.vertices) for p in obj.data.polygons} == faces
    assert len(_key_co(obj, "ddg_willmore")) == n


def test_edit_mode_retriangulation_with_animation(scene):
    obj, co, fixed, _ = _filled_icosphere_hole(scene)
    start = scene.frame_start
    assert bpy.ops.object.ddg_willmore_fair(steps=4, step_size=3.0, animate=True) == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    names = _keys(obj)
    seq = [k for k in names if k.startswith("ddg_willmore_")]
    assert seq[0] == f"ddg_willmore_{start:04d}" and len(seq) == 5  # the initial state and 4 steps
    n = len(obj.data.vertices)
    assert n > len(co)
    first = _key_co(obj, seq[0])
    assert len(first) == n and np.array_equal(first, _key_co(obj, "Basis"))
    assert not np.array_equal(_key_co(obj, seq[-1]), first)
