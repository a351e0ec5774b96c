"""object.ddg_rod_bake / ddg_rod_clear on real Blender curves (discrete elastic rods, ch. 6)."""

import math

import bpy
import numpy as np
import pytest

from bl_helpers import key_names, link_and_select


def _poly_curve(name, points, cyclic=False, scene=None):
    curve = bpy.data.curves.new(name, type="CURVE")
    curve.dimensions = "3D"
    sp = curve.splines.new("POLY")
    pts = np.asarray(points, float)
    sp.points.add(len(pts) - 1)
    sp.points.foreach_set("co", np.column_stack([pts, np.ones(len(pts))]).astype(np.float32).ravel())
    sp.use_cyclic_u = cyclic
    return link_and_select(bpy.data.objects.new(name, curve), scene)


def _key_points(obj, frame, attr="co"):
    kb = obj.data.shape_keys.key_blocks[f"ddg_rod_{frame:04d}"]
    width = 3 if attr == "co" else 1
    out = np.empty(width * len(kb.data), np.float32)
    kb.data.foreach_get(attr, out)
    return out.reshape(len(kb.data), -1).squeeze().astype(float)


def _evaluated_points(obj):
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    me = ev.to_mesh()
    out = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", out)
    ev.to_mesh_clear()
    return out.reshape(-1, 3).astype(float)


def test_defaults_describe_a_soft_rope(scene):
    obj = _poly_curve("Rope", [(0, 0, 1), (1.5, 0, 1)])
    s = obj.ddg_rod
    assert s.radius == pytest.approx(0.005) and s.density == pytest.approx(1000.0)
    assert s.youngs_modulus == pytest.approx(1e6) and s.vertex_count >= 16
    assert s.clamp_start and not s.clamp_end and s.twist_turns == 0.0 and not s.enabled
    op = bpy.types.OBJECT_OT_ddg_rod_bake
    assert {"REGISTER", "UNDO"} <= set(op.bl_options)


def test_rope_clamped_at_one_end_swings_down(scene):
    """A 1.5 m two-point line is resampled to 32 vertices on a new POLY curve; its tip falls ~1.5 m."""
    scene.frame_start, scene.frame_end = 1, 24
    obj = _poly_curve("Rope", [(0, 0, 1), (1.5, 0, 1)])
    obj.data.bevel_depth = 0.005
    assert bpy.ops.object.ddg_rod_bake() == {"FINISHED"}
    out = bpy.data.objects["Rope_ddg_rod"]
    assert len(obj.data.splines[0].points) == 2 and obj.data.shape_keys is None  # the user's curve is untouched
    assert obj.hide_viewport and obj.hide_render
    assert len(out.data.splines) == 1 and len(out.data.splines[0].points) == 32
    assert out.data.bevel_depth == pytest.approx(0.005)
    assert key_names(out) == ["Basis"] + [f"ddg_rod_{f:04d}" for f in range(1, 25)]
    first = _key_points(out, 1)
    assert np.allclose(first[[0, -1]], [(0, 0, 1), (1.5, 0, 1)], atol=1e-6)
    tip_z = []
    for f in range(1, 25):
        p = _key_points(out, f)
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        assert np.allclose(seg, 1.5 / 31, rtol=1e-5), f  # inextensible (float32 keys)
        assert np.allclose(p[:2], first[:2], atol=1e-7)  # clamped edge
        tip_z.append(p[-1, 2])
    assert min(tip_z) < 1.0 - 1.2  # swung down
    assert tip_z[4] < tip_z[0] - 0.05  # falling from the start
    out.data.bevel_depth = 0.0  # evaluate the bare polyline
    scene.frame_set(12)
    assert np.allclose(_evaluated_points(out), _key_points(out, 12), atol=1e-6)  # frame f shows key f


def test_bake_on_the_object_itself_keeps_user_keys(scene):
    scene.frame_start, scene.frame_end = 1, 4
    pts = np.c_[np.linspace(0, 1, 16), np.zeros(16), np.zeros(16)]
    obj = _poly_curve("Wire", pts)
    obj.ddg_rod.vertex_count = 16
    obj.location = (0, 0, 2)
    bpy.context.view_layer.update()
    obj.shape_key_add(name="Basis")
    mine = obj.shape_key_add(name="mine")
    mine.data[3].co = (9, 9, 9)
    assert bpy.ops.object.ddg_rod_bake() == {"FINISHED"}
    assert bpy.data.objects.get("Wire_ddg_rod") is None
    assert key_names(obj) == ["Basis", "mine"] + [f"ddg_rod_{f:04d}" for f in range(1, 5)]
    assert tuple(obj.data.shape_keys.key_blocks["mine"].data[3].co) == (9, 9, 9)
    # keys are local: the rest frame equals the spline's own points
    assert np.allclose(_key_points(obj, 1), pts, atol=1e-6)
    assert _key_points(obj, 4)[-1, 2] < -0.01  # gravity acts in world space
    scene.frame_end = 3
    bpy.ops.object.ddg_rod_bake()  # re-bake replaces only ddg_rod_ keys
    assert key_names(obj) == ["Basis", "mine"] + [f"ddg_rod_{f:04d}" for f in range(1, 4)]
    bpy.ops.object.ddg_rod_clear()
    assert key_names(obj) == ["Basis", "mine"]


def test_twist_turns_produce_tilt(scene):
    """Both ends clamped, no gravity, 1 turn over the frame range: tilt 0 → 2π along the rod at the last frame."""
    scene.frame_start, scene.frame_end = 1, 10
    n = 20
    obj = _poly_curve("Ribbon", np.c_[np.linspace(0, 1, n), np.zeros(n), np.zeros(n)])
    s = obj.ddg_rod
    s.vertex_count = n
    s.clamp_end = True
    s.use_gravity = False
    s.twist_turns = 1.0
    assert bpy.ops.object.ddg_rod_bake() == {"FINISHED"}
    tilt = _key_points(obj, 10, "tilt")
    assert tilt[0] == pytest.approx(0.0, abs=1e-6) and tilt[-1] == pytest.approx(2 * math.pi, abs=1e-5)
    assert np.all(np.diff(tilt) > 0)
    assert np.allclose(np.diff(tilt)[1:-1], np.diff(tilt)[1], rtol=1e-4)  # uniform twist (eq. 5)
    assert _key_points(obj, 5, "tilt")[-1] == pytest.approx(2 * math.pi * 4 / 9, abs=1e-5)  # linear ramp
    # keyframed turns override the ramp
    s.keyframe_insert("twist_turns", frame=1)
    s.twist_turns = 0.5
    s.keyframe_insert("twist_turns", frame=3)
    bpy.ops.object.ddg_rod_bake()
    assert _key_points(obj, 10, "tilt")[-1] == pytest.approx(math.pi, abs=1e-5)


def test_bad_input_reports_and_changes_nothing(scene):
    obj = _poly_curve("Dot", [(0, 0, 0)])
    before = set(bpy.data.objects.keys())
    with pytest.raises(RuntimeError, match="1 point; a rod needs at least 2"):
        bpy.ops.object.ddg_rod_bake()
    assert set(bpy.data.objects.keys()) == before and obj.data.shape_keys is None
    assert not obj.hide_viewport
    ring = _poly_curve("Pair", [(0, 0, 0), (1, 0, 0)], cyclic=True)
    with pytest.raises(RuntimeError, match="cyclic rod needs at least 3"):
        bpy.ops.object.ddg_rod_bake()
    assert ring.data.shape_keys is None
    bpy.ops.object.select_all(action="DESELECT")
    bpy.context.view_layer.objects.active = None
    assert not bpy.ops.object.ddg_rod_bake.poll()


def test_a_degenerate_collision_object_is_reported_and_changes_nothing(scene):
    """A Collision object whose faces all have zero area (a Plane scaled flat to a line) stops the bake before
    anything is written, with a message naming the collision objects."""
    bpy.ops.mesh.primitive_plane_add(size=2.0, location=(0, 0, 0))
    line = bpy.context.object
    line.scale = (1.0, 0.0, 1.0)
    line.modifiers.new("Collision", "COLLISION")
    rope = _poly_curve("Rope", np.c_[np.linspace(-0.4, 0.4, 8), np.zeros(8), np.full(8, 0.1)])
    before = set(bpy.data.objects.keys())
    with pytest.raises(RuntimeError, match="collision objects: every collider triangle has zero area"):
        bpy.ops.object.ddg_rod_bake()
    assert set(bpy.data.objects.keys()) == before and rope.data.shape_keys is None


def test_bake_all_and_clear(scene):
    scene.frame_start, scene.frame_end = 1, 3
    obj = _poly_curve("Hair", [(0, 0, 0), (0.2, 0, 0.1), (0.4, 0, 0.1)])
    obj.ddg_rod.enabled = True
    obj.ddg_rod.vertex_count = 8
    bpy.ops.object.select_all(action="DESELECT")
    assert bpy.ops.scene.ddg_bake_all() == {"FINISHED"}
    out = bpy.data.objects["Hair_ddg_rod"]
    assert key_names(out)[-1] == "ddg_rod_0003"
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.object.ddg_rod_clear() == {"FINISHED"}
    assert bpy.data.objects.get("Hair_ddg_rod") is None and not obj.hide_viewport


def test_ring_from_a_bezier_circle_stays_a_ring(scene):
    scene.frame_start, scene.frame_end = 1, 3
    bpy.ops.curve.primitive_bezier_circle_add(radius=0.3, location=(0, 0, 1))
    obj = bpy.context.object
    obj.ddg_rod.vertex_count = 24
    obj.ddg_rod.use_gravity = False
    assert bpy.ops.object.ddg_rod_bake() == {"FINISHED"}
    out = bpy.data.objects[obj.name + "_ddg_rod"]
    sp = out.data.splines[0]
    assert sp.use_cyclic_u and len(sp.points) == 24
    p1, p3 = _key_points(out, 1), _key_points(out, 3)
    assert np.abs(p3 - p1).max() < 1e-3  # a (nearly) circular naturally straight ring is an equilibrium
    assert np.allclose(np.linalg.norm(p1[:, :2], axis=1), 0.3, rtol=1e-3) and np.allclose(p1[:, 2], 1.0)
    assert len(obj.data.splines[0].bezier_points) == 4  # the Bézier original is untouched


def test_collisions_keep_a_falling_rope_on_a_bar(scene):
    """Two curves baked together with Collisions on: the rope stays on top of the clamped bar."""
    scene.frame_start, scene.frame_end = 1, 12
    u = np.linspace(-0.5, 0.5, 21)
    bar = _poly_curve("Bar", np.c_[u, 0 * u, 0.03 * np.cos(np.pi * u)])
    rope = _poly_curve("Rope", np.c_[0 * u, u, 0.08 + 0 * u])
    for obj, stiff in ((bar, 1e9), (rope, 1e6)):
        s = obj.ddg_rod
        s.vertex_count = 21
        s.youngs_modulus = stiff
        s.self_collision = True
        s.clamp_start = s.clamp_end = obj is bar
    bar.select_set(True)
    bpy.context.view_layer.objects.active = rope
    assert bpy.ops.object.ddg_rod_bake() == {"FINISHED"}
    b, r = _key_points(bar, 12), _key_points(rope, 12)
    assert r[:, 2].min() < -0.05  # the rope's ends fall
    assert r[10, 2] > b[10, 2] + 0.008  # its middle rests on the bar (radii 5 mm + 5 mm)


def test_hair_curves_object_bakes_onto_a_poly_copy(scene):
    """A Curves (hair) object: every strand is a rod clamped at its root; keys on <name>_ddg_rod."""
    scene.frame_start, scene.frame_end = 1, 6
    data = bpy.data.hair_curves.new("Fur")
    data.add_curves([4, 6, 5])
    pts = np.vstack([np.c_[np.linspace(0, 0.1, size), np.full(size, 0.05 * k), np.zeros(size)]
                     for k, size in enumerate([4, 6, 5])])  # horizontal strands, roots at x = 0
    data.position_data.foreach_set("vector", pts.astype(np.float32).ravel())
    obj = bpy.data.objects.new("Fur", data)
    scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    obj.ddg_rod.vertex_count = 12
    assert bpy.ops.object.ddg_rod_bake() == {"FINISHED"}
    out = bpy.data.objects["Fur_ddg_rod"]
    assert len(out.data.splines) == 3 and all(len(sp.points) == 12 for sp in out.data.splines)
    assert out.data.bevel_depth == pytest.approx(obj.ddg_rod.radius)
    p1, p6 = _key_points(out, 1), _key_points(out, 6)
    roots = [0, 12, 24]
    assert np.allclose(p6[roots], p1[roots], atol=1e-7)  # clamped roots
    assert np.allclose(p1[[11, 23, 35], 0], 0.1, atol=1e-6) and np.all(p6[[11, 23, 35], 2] < -1e-3)  # tips droop
    assert obj.hide_viewport
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.object.ddg_rod_clear() == {"FINISHED"}
    assert bpy.data.objects.get("Fur_ddg_rod") is None and not obj.hide_viewport


def test_rope_lands_on_a_collision_object(scene):
    scene.frame_start, scene.frame_end = 1, 24
    bpy.ops.mesh.primitive_plane_add(size=4, location=(0, 0, 0))
    plane = bpy.context.object
    plane.modifiers.new("Collision", "COLLISION")
    plane.collision.thickness_outer = 0.001
    n = 16
    rope = _poly_curve("Rope", np.c_[np.linspace(-0.4, 0.4, n), np.zeros(n), np.full(n, 0.1)])
    s = rope.ddg_rod
    s.vertex_count = n
    s.clamp_start = False
    assert bpy.ops.object.ddg_rod_bake() == {"FINISHED"}
    z = _key_points(rope, 24)[:, 2]
    assert z.min() > 0.005 + 0.001 - 1e-5  # rod radius + outer thickness above the plane
    assert z.max() < 0.02  # it fell 0.1 m and lies on the plane


def test_rope_dropped_over_the_edge_of_a_collision_cube_hangs_down_beside_it(scene):
    """A rope dropped across the edge of Blender's Cube (0.6 m, Collision): the part over the cube lies on it,
    the rest hangs down beside it, nothing goes into the cube, nothing is moved far (every face whose plane a
    vertex was behind used to push it: vertices beside the cube were moved onto its other faces)."""
    scene.frame_start, scene.frame_end = 1, 24
    bpy.ops.mesh.primitive_cube_add(size=0.6, location=(0, 0, -0.3))  # top face at z = 0
    bpy.context.object.modifiers.new("Collision", "COLLISION")
    n = 21
    rope = _poly_curve("Rope", np.c_[np.linspace(0.0, 0.8, n), np.zeros(n), np.full(n, 0.05)])  # the edge at 0.3
    s = rope.ddg_rod
    s.vertex_count = n
    s.clamp_start = False
    assert bpy.ops.object.ddg_rod_bake() == {"FINISHED"}
    for frame in range(2, 25):
        p = _key_points(rope, frame)
        inside = np.all(np.abs(p[:, :2]) < 0.3 - 1e-3, axis=1) & (p[:, 2] < -1e-3) & (p[:, 2] > -0.6)
        assert not inside.any(), frame
        assert np.abs(p[:, 1]).max() < 0.05 and p[:, 0].min() > -0.1 and p[:, 2].max() < 0.06, frame
    last = _key_points(rope, 24)
    assert last[:, 2].min() < -0.2  # the overhang hangs beside the cube


def test_start_and_end_clamps_twist_on_their_own_schedules(scene):
    """twist_turns_start turns the start clamp, twist_turns the end clamp (both keyframable); uniform twist between."""
    scene.frame_start, scene.frame_end = 1, 10
    n = 20
    obj = _poly_curve("Twisted", np.c_[np.linspace(0, 1, n), np.zeros(n), np.zeros(n)])
    s = obj.ddg_rod
    s.vertex_count = n
    s.clamp_end = True
    s.use_gravity = False
    s.twist_turns = 1.0
    s.twist_turns_start = -0.5
    assert bpy.ops.object.ddg_rod_bake() == {"FINISHED"}
    tilt = _key_points(obj, 10, "tilt")
    assert tilt[0] == pytest.approx(-math.pi, abs=1e-5) and tilt[-1] == pytest.approx(2 * math.pi, abs=1e-5)
    assert np.allclose(np.diff(tilt)[1:-1], np.diff(tilt)[1], rtol=1e-4)
    s.keyframe_insert("twist_turns_start", frame=1)
    s.twist_turns_start = 0.25
    s.keyframe_insert("twist_turns_start", frame=4)
    bpy.ops.object.ddg_rod_bake()
    tilt = _key_points(obj, 10, "tilt")
    assert tilt[0] == pytest.approx(0.5 * math.pi, abs=1e-5) and tilt[-1] == pytest.approx(2 * math.pi, abs=1e-5)
    # only the start clamped: twist_turns still drives it, exactly as before twist_turns_start existed
    s.clamp_end = False
    obj.animation_data_clear()
    s.twist_turns_start = 0.0
    s.twist_turns = 0.5
    bpy.ops.object.ddg_rod_bake()
    assert _key_points(obj, 10, "tilt")[0] == pytest.approx(math.pi, abs=1e-5)


def test_radius_per_point_scales_stiffness_and_mass(scene):
    """A stiff cantilever sagging under gravity: doubling every point's radius makes I 16× and the weight 4×,
    so the tip deflection drops to 1/4 (small deflection, q L⁴/(8EI))."""
    scene.frame_start, scene.frame_end = 1, 24
    sags = []
    for name, r in (("Thin", 1.0), ("Thick", 2.0)):
        n = 16
        obj = _poly_curve(name, np.c_[np.linspace(0, 0.3, n), np.zeros(n), np.zeros(n)])
        radii = np.full(n, r, np.float32)
        obj.data.splines[0].points.foreach_set("radius", radii)
        s = obj.ddg_rod
        s.vertex_count = n
        s.radius = 0.002
        s.youngs_modulus = 1e9
        s.shear_modulus = 4e8
        s.use_point_radius = True
        s.damping = 1.0 * r**2
        assert bpy.ops.object.ddg_rod_bake() == {"FINISHED"}
        sags.append(-_key_points(obj, 24)[-1, 2])
        obj.select_set(False)
    thin, thick = sags
    span = 0.3 - 0.5 * 0.3 / 15  # the clamped first edge holds the rod from its midpoint on
    expected = 1000 * math.pi * 0.002**2 * 9.81 * span**4 / (8 * 1e9 * math.pi * 0.002**4 / 4)
    assert thin == pytest.approx(expected, rel=0.02)
    assert thick / thin == pytest.approx(0.25, rel=0.03)


def _cube(name, center, size):
    h = size / 2
    v = [(x, y, z) for x in (-h, h) for y in (-h, h) for z in (-h, h)]
    f = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(v, [], f)
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    obj.location = center
    return obj


def test_attached_body_is_simulated_keyed_and_cleared(scene):
    """A horizontal cord clamped at one end with a 0.2 kg cube welded to the other swings down; the cube gets
    location/rotation keys in a new action (its own action is put back by ddg_rod_clear)."""
    scene.frame_start, scene.frame_end = 1, 12
    n = 12
    cube = _cube("Bob", (0.65, 0, 1), 0.1)
    cube.rotation_mode = "XYZ"
    user_action = bpy.data.actions.new("UserScale")
    cube.animation_data_create().action = user_action
    obj = _poly_curve("Cord", np.c_[np.linspace(0, 0.6, n), np.zeros(n), np.ones(n)])
    s = obj.ddg_rod
    s.vertex_count = n
    s.attached_object = cube
    s.body_mass_mode = "DENSITY"
    s.body_density = 200.0  # 0.2 kg
    s.body_inertia = "MESH"
    assert bpy.ops.object.ddg_rod_bake() == {"FINISHED"}
    act = cube.animation_data.action
    assert act is not None and act is not user_action and act.get("ddg_rod_body_of") == "Bob"
    scene.frame_set(1)
    z1 = cube.matrix_world.translation.z
    scene.frame_set(12)
    z12 = cube.matrix_world.translation.z
    tip = _key_points(obj, 12)[-1]
    assert z1 == pytest.approx(1.0, abs=1e-6)
    assert z12 < 0.85  # it fell with the cord
    # the cube stays welded to the cord's last edge: its centre keeps its distance from the tip
    assert np.linalg.norm(np.array(cube.matrix_world.translation) - (np.array(obj.matrix_world) @ np.r_[tip, 1])[:3]) == pytest.approx(0.05, abs=2e-3)
    rot = cube.matrix_world.to_3x3()
    assert abs(rot.determinant() - 1) < 1e-5 and (rot.to_quaternion().angle > 0.2)  # it turned as it swung
    assert bpy.ops.object.ddg_rod_clear() == {"FINISHED"}
    assert cube.animation_data.action is user_action
    assert "ddg_rod_body_rest" not in cube and bpy.data.actions.get("Bob_ddg_rod_body") is None
    scene.frame_set(12)
    assert tuple(cube.matrix_world.translation) == pytest.approx((0.65, 0, 1), abs=1e-6)


def test_attached_body_bad_input(scene):
    scene.frame_start, scene.frame_end = 1, 3
    n = 8
    flat = bpy.data.objects.new("Sheet", bpy.data.meshes.new("Sheet"))
    flat.data.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])
    scene.collection.objects.link(flat)
    obj = _poly_curve("Cord", np.c_[np.linspace(0, 1, n), np.zeros(n), np.zeros(n)])
    obj.ddg_rod.vertex_count = n
    obj.ddg_rod.attached_object = flat
    with pytest.raises(RuntimeError, match="not closed"):
        bpy.ops.object.ddg_rod_bake()
    assert obj.data.shape_keys is None and flat.animation_data is None
    cube = _cube("Bob", (1.05, 0, 0), 0.1)
    obj.ddg_rod.attached_object = cube
    obj.ddg_rod.clamp_end = True
    with pytest.raises(RuntimeError, match="unclamp"):
        bpy.ops.object.ddg_rod_bake()
    assert obj.data.shape_keys is None and cube.animation_data is None


def test_an_animated_collision_object_lifts_the_rope(scene):
    """The plane is keyframed from z = 0 (frame 1) to 0.3 m (frame 13): its evaluated vertices are sampled per
    frame and the rope lying on it rides up with it."""
    scene.frame_start, scene.frame_end = 1, 13
    bpy.ops.mesh.primitive_plane_add(size=4, location=(0, 0, 0))
    plane = bpy.context.object
    plane.modifiers.new("Collision", "COLLISION")
    plane.collision.thickness_outer = 0.001
    plane.keyframe_insert("location", frame=1)
    plane.location.z = 0.3
    plane.keyframe_insert("location", frame=13)
    n = 16
    rope = _poly_curve("Rope", np.c_[np.linspace(-0.4, 0.4, n), np.zeros(n), np.full(n, 0.0062)])
    s = rope.ddg_rod
    s.vertex_count = n
    s.clamp_start = False
    scene.frame_set(5)
    assert bpy.ops.object.ddg_rod_bake() == {"FINISHED"}
    assert scene.frame_current == 5  # the sampling put the frame back
    z = _key_points(rope, 13)[:, 2]
    assert z.min() > 0.3 + 0.006 - 1e-4 and z.max() < 0.3 + 0.02
    scene.frame_set(7)
    plane_z = plane.matrix_world.translation.z
    assert _key_points(rope, 7)[:, 2].min() > plane_z + 0.006 - 1e-3  # above the plane half-way up too


def _load_trefoil_scene():
    """The sample scene's module (its knot geometry and distance helper), loaded from sample_scenes/."""
    import importlib.util
    import sys
    from pathlib import Path

    scenes = Path(__file__).resolve().parents[2] / "sample_scenes"
    if str(scenes) not in sys.path:
        sys.path.insert(0, str(scenes))
    spec = importlib.util.spec_from_file_location("rods_trefoil_scene", scenes / "rods_trefoil.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_pull_moves_the_end_clamp(scene):
    """ddg_rod.pull_distance moves the end clamp along the first → last chord, ramped over the frames."""
    scene.frame_start, scene.frame_end = 1, 5
    n = 12
    obj = _poly_curve("Slack", np.c_[np.linspace(0, 0.5, n), np.zeros(n), 0.15 * np.sin(np.linspace(0, np.pi, n)) + 1])
    s = obj.ddg_rod
    s.vertex_count = n
    s.clamp_start = s.clamp_end = True
    s.pull_distance = 0.04
    assert bpy.ops.object.ddg_rod_bake() == {"FINISHED"}
    p1, p3, p5 = _key_points(obj, 1), _key_points(obj, 3), _key_points(obj, 5)
    assert np.allclose(p5[0], p1[0], atol=1e-6) and np.allclose(p5[1], p1[1], atol=1e-6)  # start clamp stays
    assert np.allclose(p3[-1] - p1[-1], [0.02, 0, 0], atol=1e-5)  # half way at the middle frame
    assert np.allclose(p5[-1] - p1[-1], [0.04, 0, 0], atol=1e-5)
    assert np.allclose(p5[-2] - p1[-2], [0.04, 0, 0], atol=1e-5)  # the whole clamped edge translates
    s.clamp_end = False  # no end clamp: the pull does nothing, and says nothing wrong
    assert bpy.ops.object.ddg_rod_bake() == {"FINISHED"}


def test_trefoil_knot_pulled_tight_does_not_untie(scene):
    """The trefoil scene as it is (100 vertices, both ends clamped, self-contact with 16 contact passes, pulled
    0.6 m in 72 frames until the knot is tight): no two non-adjacent edges come closer than 1.2 rod radii in any
    frame, and at the end the strands are still pressed together (a knot; an untied rope pulled this far is
    straight, with no close pairs). Measured: with the default 4 passes this knot unties (strands slip through
    while it is pulled tight, closest 1.22 radii, straight at the end); with 16 the closest is 1.31 radii."""
    tre = _load_trefoil_scene()
    scene.render.fps = 24
    scene.frame_start, scene.frame_end = 1, 72
    pts = tre.open_trefoil()
    obj = _poly_curve("Knot", pts)
    s = obj.ddg_rod
    s.vertex_count, s.radius = 100, tre.RADIUS
    s.clamp_start = s.clamp_end = True
    s.self_collision = True
    s.contact_iterations = 16
    s.damping, s.substeps = 1.0, 20
    s.pull_distance = 0.6
    assert s.bl_rna.properties["contact_iterations"].default == 4
    assert bpy.ops.object.ddg_rod_bake() == {"FINISHED"}
    out = bpy.data.objects["Knot_ddg_rod"]
    closest = min(tre.min_nonadjacent_distance(_key_points(out, f)) for f in range(1, 73))
    last = _key_points(out, 72)
    assert closest >= 1.2 * tre.RADIUS
    assert tre.min_nonadjacent_distance(last) < 2.3 * tre.RADIUS  # strands still pressed together: knotted
    chord = np.linalg.norm(last[-1] - last[0])
    assert chord == pytest.approx(np.linalg.norm(pts[-1] - pts[0]) + 0.6, abs=1e-4)


def test_rest_shape_from_another_curve(scene):
    """Rest Shape = Curve Object: a rod drawn straight with a half-circle rest shape (same length), clamped at its
    start, weightless and damped, curls up towards the half circle (its chord → 2R = 2L/π); bad input is reported
    and changes nothing."""
    scene.frame_start, scene.frame_end = 1, 48
    n, length = 16, 0.3
    radius = length / np.pi
    ang = np.linspace(0.0, np.pi, n)
    arc = _poly_curve("Arc", np.c_[radius * np.sin(ang), radius * (1 - np.cos(ang)), np.ones(n)])
    obj = _poly_curve("Straight", np.c_[np.linspace(0, length, n), np.zeros(n), np.ones(n)])
    s = obj.ddg_rod
    s.vertex_count = n
    s.use_gravity = False
    s.damping = 0.5
    s.rest_shape = "OBJECT"
    with pytest.raises(RuntimeError, match="no Rest Curve is set"):
        bpy.ops.object.ddg_rod_bake()
    assert obj.data.shape_keys is None
    short = _poly_curve("Short", np.c_[np.linspace(0, 0.2, n), np.zeros(n), np.ones(n)])
    bpy.context.view_layer.objects.active = obj
    s.rest_object = short
    with pytest.raises(RuntimeError, match="within 5 %"):
        bpy.ops.object.ddg_rod_bake()
    assert obj.data.shape_keys is None
    s.rest_object = arc
    bpy.ops.object.select_all(action="DESELECT")
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.object.ddg_rod_bake() == {"FINISHED"}
    p1, p24 = _key_points(obj, 1), _key_points(obj, 48)
    assert np.linalg.norm(p1[-1] - p1[0]) == pytest.approx(length, rel=3e-3)  # starts straight (rest edge lengths)
    chord = np.linalg.norm(p24[-1] - p24[0])
    assert chord == pytest.approx(2 * radius, rel=0.03)  # curled into its rest half circle
    assert np.allclose(np.linalg.norm(np.diff(p24, axis=0), axis=1), np.linalg.norm(np.diff(p1, axis=0), axis=1), rtol=1e-5)
    assert arc.data.shape_keys is None  # the rest curve is only read


def test_wilberforce_spring_twists_its_bob_with_the_current_stiffness(scene):
    """A 5-turn helical spring (Direct α = 0.1, β = 0.025 N·m², 0.06 kg/m) with a 0.5 kg disc (I = 9.4e-4 kg·m²)
    dropped from the unloaded shape: its bouncing turns into twisting within ~1.2 s (the Wilberforce beat). With
    Implicit Stiffness Auto (→ Current State with an attached body) the disc turns by up to 1.76 rad by frame 30
    (measured); the straight-rod stencil damps the spring's rotation about its axis (0.32 rad)."""
    scene.frame_start, scene.frame_end = 1, 30
    scene.render.fps = 24
    s_ = np.linspace(0.0, 5, 41)
    pts = np.c_[0.03 * np.cos(2 * np.pi * s_), 0.03 * np.sin(2 * np.pi * s_), 1.0 - 0.04 * s_]
    turned = {}
    for mode in ("AUTO", "STRAIGHT"):
        bpy.ops.mesh.primitive_cylinder_add(vertices=32, radius=0.0612, depth=0.03, location=(0, 0, pts[-1, 2] - 0.02))
        bob = bpy.context.object
        obj = _poly_curve(f"Spring_{mode}", pts)
        s = obj.ddg_rod
        s.vertex_count = len(pts)
        s.radius = 0.00156
        s.density = 7850.0
        s.stiffness_mode = "DIRECT"
        s.bending_stiffness, s.twist_stiffness = 0.1, 0.025
        s.naturally_straight = False
        s.damping = 0.0
        s.substeps = 10
        s.attached_object = bob
        s.body_mass_mode, s.body_mass, s.body_inertia = "MASS", 0.5, "MESH"
        s.implicit_stiffness = mode
        assert bpy.ops.object.ddg_rod_bake() == {"FINISHED"}
        angles = []
        for f in range(1, 31):
            scene.frame_set(f)
            m = bob.matrix_world
            angles.append(math.atan2(m[1][0], m[0][0]))
        turned[mode] = float(np.abs(np.unwrap(angles)).max())
        assert bpy.ops.object.ddg_rod_clear() == {"FINISHED"}
        bpy.data.objects.remove(obj)
        bpy.data.objects.remove(bob)
    assert turned["AUTO"] > 1.2 and turned["STRAIGHT"] < 0.25 * turned["AUTO"], turned
