"""uv.ddg_conformal_unwrap through bpy.ops in Edit Mode on Blender primitives (real bpy, installed zip)."""

import re

import bpy
import numpy as np
import pytest

from bl_helpers import mesh_from_arrays

LAYER = "DDG_Conformal"


def _uv(mesh, name):
    out = np.empty(2 * len(mesh.loops), np.float32)
    mesh.uv_layers[name].uv.foreach_get("vector", out)
    return out.reshape(-1, 2).astype(float)


def _quality(addon_module, obj, name=LAYER, face_mask=None):
    """Quality of UV map ``name`` over the loop triangles (optionally of some polygons only)."""
    q = addon_module("solvers.conformal.quality")
    co, tv, tl, tp = _loop_triangles(obj.data)
    keep = np.ones(len(tp), bool) if face_mask is None else face_mask[tp]
    return q.uv_quality(co[tv[keep]], _uv(obj.data, name)[tl[keep]])


def _loop_triangles(me):
    """``(positions (n, 3), triangle vertices (t, 3), triangle loops (t, 3), triangle polygons (t,))``."""
    me.calc_loop_triangles()
    t = len(me.loop_triangles)
    tl = np.empty(3 * t, np.int32)
    me.loop_triangles.foreach_get("loops", tl)
    tv = np.empty(3 * t, np.int32)
    me.loop_triangles.foreach_get("vertices", tv)
    tp = np.empty(t, np.int32)
    me.loop_triangles.foreach_get("polygon_index", tp)
    co = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", co)
    return co.reshape(-1, 3).astype(float), tv.reshape(-1, 3), tl.reshape(-1, 3), tp


def _edit_all(obj=None):
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_mode(type="FACE")
    bpy.ops.mesh.select_all(action="SELECT")


def _seams_where(obj, predicate):
    """Mark seams (object mode) on edges whose two endpoints satisfy ``predicate(co) -> (n,) bool``."""
    me = obj.data
    co = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", co)
    ok = predicate(co.reshape(-1, 3))
    ev = np.empty(2 * len(me.edges), np.int32)
    me.edges.foreach_get("vertices", ev)
    seam = ok[ev.reshape(-1, 2)].all(axis=1)
    me.edges.foreach_set("use_seam", seam)
    return int(seam.sum())


def _report_numbers(scene):
    rep = scene.ddg.last_report
    m = re.search(r"(\d+) islands, (\d+) iterations, max \|u\| ([\d.e+-]+), qc mean ([\d.]+) max ([\d.e+inf]+), "
                  r"flips (\d+), zero-area (\d+)", rep)
    assert m, rep
    return dict(islands=int(m[1]), iterations=int(m[2]), max_u=float(m[3]), mean_qc=float(m[4]),
                flips=int(m[6]), zero=int(m[7]))


def test_uv_sphere_with_a_seam_keeps_the_users_maps(scene, addon_module):
    bpy.ops.mesh.primitive_uv_sphere_add(segments=32, ring_count=16, radius=1.0)
    obj = bpy.context.object
    me = obj.data
    me.uv_layers.new(name="Second")
    me.uv_layers.active = me.uv_layers["UVMap"]
    before = {name: _uv(me, name) for name in ("UVMap", "Second")}
    n_seams = _seams_where(obj, lambda p: (np.abs(p[:, 1]) < 1e-6) & (p[:, 0] >= -1e-6))  # one meridian
    assert n_seams == 16
    _edit_all()
    assert bpy.ops.uv.ddg_conformal_unwrap() == {"FINISHED"}
    assert obj.mode == "EDIT"
    bpy.ops.object.mode_set(mode="OBJECT")
    names = [layer.name for layer in me.uv_layers]
    assert names == ["UVMap", "Second", LAYER]
    assert me.uv_layers.active.name == "UVMap"  # the user's active map is kept
    for name, uv in before.items():
        assert np.array_equal(_uv(me, name), uv)  # and untouched
    nums = _report_numbers(scene)
    assert nums["islands"] == 1 and nums["flips"] == 0 and nums["zero"] == 0 and 1 <= nums["iterations"] <= 20
    q = _quality(addon_module, obj)
    assert q.flips == 0 and q.degenerate == 0
    uv = _uv(me, LAYER)
    assert uv.min() >= -1e-6 and uv.max() <= 1 + 1e-6  # packed into the unit square
    # against Blender's own ABF++ on the same seams (into the user's map, now that it was checked)
    _edit_all()
    bpy.ops.uv.unwrap(method="ANGLE_BASED", margin=0.001)
    bpy.ops.object.mode_set(mode="OBJECT")
    abf = _quality(addon_module, obj, "UVMap")
    assert q.mean_qc <= 1.005 * abf.mean_qc, (q.mean_qc, abf.mean_qc)


def test_cube_seams_give_six_square_islands_and_multi_object_edit(scene, addon_module):
    bpy.ops.mesh.primitive_cube_add(size=2.0, location=(-3, 0, 0))
    a = bpy.context.object
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.mesh.mark_seam(clear=False)  # every edge a seam
    bpy.ops.object.mode_set(mode="OBJECT")
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=6, y_subdivisions=6, size=2.0, location=(3, 0, 0))
    b = bpy.context.object
    co = np.empty(3 * len(b.data.vertices), np.float32)
    b.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    co[:, 2] = 0.3 * np.sin(2 * co[:, 0]) * np.cos(co[:, 1])  # a curved sheet
    b.data.vertices.foreach_set("co", co.ravel())
    b.data.update()
    for o in (a, b):
        o.select_set(True)
    bpy.context.view_layer.objects.active = a
    _edit_all()
    assert {o.name for o in bpy.context.objects_in_mode_unique_data} == {a.name, b.name}
    assert bpy.ops.uv.ddg_conformal_unwrap(pack=False) == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    nums = _report_numbers(scene)
    assert nums["islands"] == 7 and nums["flips"] == 0
    qa = _quality(addon_module, a)
    assert abs(qa.mean_qc - 1) < 1e-5 and qa.area_std < 1e-5  # six flat squares: isometric
    qb = _quality(addon_module, b)
    assert qb.flips == 0 and qb.mean_qc < 1.01
    # islands are scaled by 3D area: each cube face has UV area 4 (its 3D area), side by side
    # islands are scaled by 3D area: every cube face (and the sheet) at the same texel density
    uv = _uv(a.data, LAYER)
    side = np.array([np.linalg.norm(uv[poly.loop_indices[1]] - uv[poly.loop_indices[0]]) for poly in a.data.polygons])
    assert np.allclose(side, side[0], rtol=1e-5)


def test_ngons_keep_their_own_loops(scene, addon_module):
    bpy.ops.mesh.primitive_cylinder_add(vertices=16, depth=2.0, end_fill_type="NGON")
    obj = bpy.context.object
    me = obj.data
    assert max(p.loop_total for p in me.polygons) == 16
    # seams around both caps and down one side: three islands (two discs and the opened tube)
    co = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    ev = np.empty(2 * len(me.edges), np.int32)
    me.edges.foreach_get("vertices", ev)
    ev = ev.reshape(-1, 2)
    ring = np.abs(co[ev[:, 0], 2] - co[ev[:, 1], 2]) < 1e-6
    first = np.abs(co[ev, :2] - co[0, :2]).max(axis=(1, 2)) < 1e-6  # the vertical edge through vertex 0
    me.edges.foreach_set("use_seam", ring | first)
    _edit_all()
    assert bpy.ops.uv.ddg_conformal_unwrap() == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    assert _report_numbers(scene)["islands"] == 3
    uv = _uv(me, LAYER)
    cap = next(p for p in me.polygons if p.loop_total == 16)
    pts = uv[list(cap.loop_indices)]
    # the 16-gon stays one convex-ish polygon with its own 16 loops, counter-clockwise
    x, y = pts[:, 0], pts[:, 1]
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0
    assert len(np.unique(np.round(pts, 6), axis=0)) == 16
    q = _quality(addon_module, obj)
    assert q.flips == 0 and q.degenerate == 0
    # a flat disc maps isometrically (up to the common scale of the pack)
    qcap = _quality(addon_module, obj, face_mask=np.array([p.loop_total == 16 for p in me.polygons]))
    assert abs(qcap.mean_qc - 1) < 1e-4


def test_partial_selection_changes_only_its_loops(scene):
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=8, y_subdivisions=8, size=2.0)
    obj = bpy.context.object
    _edit_all()
    assert bpy.ops.uv.ddg_conformal_unwrap(pack=False) == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    obj.data.uv_layers[LAYER].uv.foreach_set("vector", np.full(2 * len(obj.data.loops), 7.0, np.float32))
    first = _uv(obj.data, LAYER)
    sel = np.zeros(len(obj.data.polygons), bool)
    sel[:20] = True
    obj.data.polygons.foreach_set("select", sel)
    bpy.ops.object.mode_set(mode="EDIT")
    assert bpy.ops.uv.ddg_conformal_unwrap(pack=False) == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    second = _uv(obj.data, LAYER)
    in_sel = np.zeros(len(obj.data.loops), bool)
    for p in np.flatnonzero(sel):
        in_sel[list(obj.data.polygons[p].loop_indices)] = True
    assert np.array_equal(second[~in_sel], first[~in_sel])
    assert (second[in_sel] != 7.0).all() and second[in_sel].max() <= 1.0


def test_target_active_and_pins_stay(scene, addon_module):
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=6, y_subdivisions=6, size=2.0)
    obj = bpy.context.object
    me = obj.data
    if len(me.uv_layers["UVMap"].pin) == 0:  # Blender 5.x creates the pin attribute on first use
        me.attributes.new(".pn.UVMap", "BOOLEAN", "CORNER")
    layer = me.uv_layers["UVMap"]
    uv0 = _uv(me, "UVMap")
    pins = np.zeros(len(me.loops), bool)
    corner_loops = [next(l for l in range(len(me.loops)) if me.loops[l].vertex_index == v) for v in (0, 48)]
    pins[corner_loops] = True
    moved = uv0.copy()
    moved[corner_loops[0]] = [0.1, 0.2]
    moved[corner_loops[1]] = [0.7, 0.9]
    layer.uv.foreach_set("vector", moved.astype(np.float32).ravel())
    layer.pin.foreach_set("value", pins)
    _edit_all()
    assert bpy.ops.uv.ddg_conformal_unwrap(target="ACTIVE", pack=False) == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    assert LAYER not in me.uv_layers and me.uv_layers.active.name == "UVMap"
    out = _uv(me, "UVMap")
    assert np.allclose(out[corner_loops], [[0.1, 0.2], [0.7, 0.9]], atol=1e-6)  # pinned UVs stay
    q = _quality(addon_module, obj, "UVMap")
    assert q.flips == 0 and abs(q.mean_qc - 1) < 1e-5  # the flat grid, rotated and scaled onto the pins
    pin_after = np.empty(len(me.loops), bool)
    me.uv_layers["UVMap"].pin.foreach_get("value", pin_after)
    assert np.array_equal(pin_after, pins)


def test_closed_mesh_is_cut_seams_marked_and_cones_placed(scene, addon_module):
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=3, radius=1.0)
    obj = bpy.context.object
    _edit_all()
    assert bpy.ops.uv.ddg_conformal_unwrap(cone_mode="COUNT", cone_count=6, mark_seams=True) == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    rep = scene.ddg.last_report
    assert "6 cones" in rep and "edges cut" in rep
    seam = np.empty(len(obj.data.edges), bool)
    obj.data.edges.foreach_get("use_seam", seam)
    n_cut = int(re.search(r"(\d+) edges cut", rep)[1])
    assert seam.sum() == n_cut > 0
    q = _quality(addon_module, obj)
    assert q.flips == 0 and q.degenerate == 0 and q.area_std < 0.5


def test_rectangle_boundary(scene, addon_module):
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=10, y_subdivisions=10, size=2.0)
    obj = bpy.context.object
    co = np.empty(3 * len(obj.data.vertices), np.float32)
    obj.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    co[:, 2] = 0.4 * co[:, 0] ** 2 - 0.2 * co[:, 1] ** 2  # a saddle
    obj.data.vertices.foreach_set("co", co.ravel())
    obj.data.update()
    _edit_all()
    assert bpy.ops.uv.ddg_conformal_unwrap(boundary="RECTANGLE", pack=False) == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    uv = _uv(obj.data, LAYER)
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    on_box = (np.abs(uv - lo) < 1e-5) | (np.abs(uv - hi) < 1e-5)
    corners = [l.index for l in obj.data.loops if l.vertex_index in (0, 10, 110, 120)]
    assert on_box[corners].all()  # the grid's corners are the rectangle's corners
    assert _quality(addon_module, obj).flips == 0


def test_bad_meshes_are_refused_and_nothing_changes(scene):
    v = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]]
    obj = mesh_from_arrays("fin", v, [[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    _edit_all()
    with pytest.raises(RuntimeError, match="non-manifold"):
        bpy.ops.uv.ddg_conformal_unwrap()
    bpy.ops.object.mode_set(mode="OBJECT")
    assert LAYER not in obj.data.uv_layers
    obj2 = mesh_from_arrays("sliver", [[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]], [[0, 1, 2], [0, 3, 1]][::-1])
    _edit_all()
    with pytest.raises(RuntimeError, match="zero area"):
        bpy.ops.uv.ddg_conformal_unwrap()
    bpy.ops.object.mode_set(mode="OBJECT")
    assert LAYER not in obj2.data.uv_layers


def test_poll_menus_and_undo(scene):
    bpy.ops.mesh.primitive_cube_add()
    assert not bpy.ops.uv.ddg_conformal_unwrap.poll()  # object mode: refused with a message
    with pytest.raises(RuntimeError, match="Edit Mode"):
        bpy.ops.uv.ddg_conformal_unwrap()
    assert {"REGISTER", "UNDO"} <= set(bpy.types.UV_OT_ddg_conformal_unwrap.bl_options)
    for menu in (bpy.types.VIEW3D_MT_uv_map, bpy.types.IMAGE_MT_uvs):
        funcs = menu._dyn_ui_initialize()
        assert any(getattr(f, "__module__", "").endswith("operators.conformal_uv") for f in funcs), menu
    props = bpy.ops.uv.ddg_conformal_unwrap.get_rna_type().properties
    defaults = {k: props[k].default for k in ("boundary", "cone_mode", "cone_count", "max_scale", "quantize_cones",
                                               "target", "pack", "mark_seams")}
    assert defaults == dict(boundary="FREE", cone_mode="OFF", cone_count=8, max_scale=5.0, quantize_cones=False,
                            target="NEW", pack=True, mark_seams=False)
    assert props["margin"].default == pytest.approx(0.001)


# --- distortion attributes ------------------------------------------------------------------------

QC_ATTR, LOG_AREA_ATTR = "ddg_conformal_qc", "ddg_conformal_log_area"


def _face_attribute(mesh, name):
    attr = mesh.attributes[name]
    assert (attr.domain, attr.data_type) == ("FACE", "FLOAT")
    out = np.empty(len(mesh.polygons), np.float32)
    attr.data.foreach_get("value", out)
    return out.astype(float)


def _expected_face_distortion(addon_module, obj, face_mask):
    """Per-polygon σ1/σ2 and centred log(A_uv/A_3D) from the UV map as stored, by quality.py's formulas."""
    q = addon_module("solvers.conformal.quality")
    me = obj.data
    co, tv, tl, tp = _loop_triangles(me)
    keep = face_mask[tp]
    tl, tv, tp = tl[keep], tv[keep], tp[keep]
    d = q.triangle_distortion(co[tv], _uv(me, LAYER)[tl])
    w = d.area3d
    dev = d.log_area - np.sum(w * d.log_area) / w.sum()  # one island
    n = len(me.polygons)
    wp = np.bincount(tp, w, n)
    return np.bincount(tp, w * d.qc, n)[face_mask] / wp[face_mask], np.bincount(tp, w * dev, n)[face_mask] / wp[face_mask]


def test_distortion_attributes_on_a_flat_grid_are_one_and_zero(scene):
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=8, y_subdivisions=8, size=2.0)  # quads: two triangles each
    obj = bpy.context.object
    _edit_all()
    assert bpy.ops.uv.ddg_conformal_unwrap() == {"FINISHED"}  # off by default: no attributes
    bpy.ops.object.mode_set(mode="OBJECT")
    assert QC_ATTR not in obj.data.attributes and LOG_AREA_ATTR not in obj.data.attributes
    _edit_all()
    assert bpy.ops.uv.ddg_conformal_unwrap(distortion_attributes=True) == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    qc, la = _face_attribute(obj.data, QC_ATTR), _face_attribute(obj.data, LOG_AREA_ATTR)
    assert len(qc) == 64 and np.abs(qc - 1).max() < 1e-5 and np.abs(la).max() < 1e-5  # float32 UVs


def test_distortion_attributes_on_a_sphere_cap_match_quality_py(scene, addon_module):
    bpy.ops.mesh.primitive_uv_sphere_add(segments=24, ring_count=12, radius=1.0)
    obj = bpy.context.object
    me = obj.data
    centre = np.empty(3 * len(me.polygons), np.float32)
    me.polygons.foreach_get("center", centre)
    cap = centre.reshape(-1, 3)[:, 2] > 0.3  # the pole's triangle fan and quad rings: one disk
    _edit_all()
    bpy.ops.mesh.select_all(action="DESELECT")
    bpy.ops.object.mode_set(mode="OBJECT")
    me.polygons.foreach_set("select", cap)
    bpy.ops.object.mode_set(mode="EDIT")
    assert bpy.ops.uv.ddg_conformal_unwrap(distortion_attributes=True) == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    qc, la = _face_attribute(me, QC_ATTR), _face_attribute(me, LOG_AREA_ATTR)
    want_qc, want_la = _expected_face_distortion(addon_module, obj, cap)
    assert "1 islands" in scene.ddg.last_report and "edges cut" not in scene.ddg.last_report  # a disk
    assert np.abs(qc[cap] - want_qc).max() < 1e-4 and np.abs(la[cap] - want_la).max() < 1e-4
    assert np.all(qc[~cap] == 0) and np.all(la[~cap] == 0)  # faces not unwrapped keep the new attribute's 0
    # a sphere cap is not flat: nearly conformal (measured qc 1.009–1.127 on these coarse faces), the pole
    # shrinks against the rim
    assert 1 <= qc[cap].min() and qc[cap].max() < 1.2 and la[cap].max() - la[cap].min() > 0.3
    ring_pole = np.argmax(centre.reshape(-1, 3)[:, 2])
    assert la[ring_pole] < 0 < la[cap][np.argmin(centre.reshape(-1, 3)[cap, 2])]


def test_distortion_attributes_never_overwrite_a_users_attribute(scene):
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=4, y_subdivisions=4, size=2.0)
    obj = bpy.context.object
    me = obj.data
    user = me.attributes.new(QC_ATTR, "FLOAT", "FACE")
    user.data.foreach_set("value", np.full(len(me.polygons), 42.0, np.float32))
    _edit_all()
    with pytest.raises(RuntimeError, match="was not made by this unwrap"):
        bpy.ops.uv.ddg_conformal_unwrap(distortion_attributes=True)
    bpy.ops.object.mode_set(mode="OBJECT")
    assert LAYER not in me.uv_layers and LOG_AREA_ATTR not in me.attributes  # nothing changed
    assert np.all(_face_attribute(me, QC_ATTR) == 42.0)
    # once renamed, the add-on creates its own and may update them on the next unwrap
    me.attributes[QC_ATTR].name = "my_qc"
    for _ in range(2):
        _edit_all()
        assert bpy.ops.uv.ddg_conformal_unwrap(distortion_attributes=True) == {"FINISHED"}
        bpy.ops.object.mode_set(mode="OBJECT")
        assert np.abs(_face_attribute(me, QC_ATTR) - 1).max() < 1e-5
    assert np.all(_face_attribute(me, "my_qc") == 42.0)


def test_undo_restores_the_uvs_of_the_active_layer(scene, addon_module):
    """Edit Mode undo after an unwrap into the active map gives back the user's UVs exactly.

    The bpy module pushes no undo step for Python-called operators (the window manager does that in
    the UI), so the test pushes around the call as the UI does."""
    bpy.ops.mesh.primitive_uv_sphere_add(segments=24, ring_count=12, radius=1.0)
    obj = bpy.context.object
    me = obj.data
    _seams_where(obj, lambda p: (np.abs(p[:, 1]) < 1e-6) & (p[:, 0] >= -1e-6))
    before = _uv(me, "UVMap")
    _edit_all()
    window = bpy.context.window_manager.windows[0]
    with bpy.context.temp_override(window=window):
        bpy.ops.ed.undo_push(message="before unwrap")
        assert bpy.ops.uv.ddg_conformal_unwrap(target="ACTIVE") == {"FINISHED"}
        bpy.ops.ed.undo_push(message="Conformal Unwrap")
        bpy.ops.object.mode_set(mode="OBJECT")
        changed = _uv(bpy.data.objects[obj.name].data, "UVMap")
        assert np.abs(changed - before).max() > 1e-3  # the unwrap did write the active map
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.ed.undo()
    bpy.ops.object.mode_set(mode="OBJECT")
    me = bpy.data.objects[obj.name].data
    assert [layer.name for layer in me.uv_layers] == ["UVMap"]
    assert np.array_equal(_uv(me, "UVMap"), before)
    assert {"REGISTER", "UNDO"} <= set(bpy.types.UV_OT_ddg_conformal_unwrap.bl_options)
