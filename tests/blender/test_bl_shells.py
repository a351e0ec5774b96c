"""object.ddg_shell_bake / ddg_shell_clear on real Blender meshes (discrete and cubic shells, ch. 4–5).

Everything runs through the installed zip and bpy.ops; numbers are asserted:
free fall against z₀ − g t²/2, pins, pin targets, wind, a Collision-modifier
sphere, PC2, clearing, bad input, cancel and Bake All.
"""

import math
import re

import bpy
import numpy as np
import pytest

from bl_helpers import key_names, link_and_select, mesh_from_arrays, positions

G = 9.81


def _grid(n, size=1.0, z=1.0, plane="XY", quads=True):
    """``(n², 3)`` vertices and faces of a square grid (quads, or triangles split along one diagonal)."""
    s = np.linspace(-size / 2, size / 2, n)
    a, b = np.meshgrid(s, s, indexing="ij")
    if plane == "XY":
        v = np.c_[a.ravel(), b.ravel(), np.full(n * n, z)]
    else:  # XZ, hanging from its top edge
        v = np.c_[a.ravel() + size / 2, np.zeros(n * n), z - (b.ravel() + size / 2)]
    idx = np.arange(n * n).reshape(n, n)
    q = np.c_[idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()]
    faces = q if quads else np.r_[q[:, [0, 1, 2]], q[:, [0, 2, 3]]]
    return v, faces


def _key(obj, frame):
    kb = obj.data.shape_keys.key_blocks[f"ddg_shell_{frame:04d}"]
    out = np.empty(3 * len(kb.data), np.float32)
    kb.data.foreach_get("co", out)
    return out.reshape(-1, 3).astype(float)


def _world(obj, local):
    m = np.array(obj.matrix_world)
    return local @ m[:3, :3].T + m[:3, 3]


def _sheet(name="Sheet", n=6, size=1.0, z=1.0, plane="XY", quads=True):
    v, f = _grid(n, size, z, plane, quads)
    obj = mesh_from_arrays(name, v, f)
    obj.ddg_shell.output = "SHAPE_KEYS"
    return obj, v


def _wind_field(scene, location, direction_euler, strength):
    wind = bpy.data.objects.new("Wind", None)
    scene.collection.objects.link(wind)
    with bpy.context.temp_override(object=wind, active_object=wind):
        bpy.ops.object.forcefield_toggle()
    wind.field.type = "WIND"
    wind.field.strength = strength
    wind.location = location
    wind.rotation_euler = direction_euler
    return wind


def _select(obj):
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)


def test_registration_and_defaults(scene, addon_module):
    assert bpy.ops.object.ddg_shell_bake.get_rna_type().identifier == "OBJECT_OT_ddg_shell_bake"
    assert bpy.ops.object.ddg_shell_clear.get_rna_type().identifier == "OBJECT_OT_ddg_shell_clear"
    for op in (bpy.types.OBJECT_OT_ddg_shell_bake, bpy.types.OBJECT_OT_ddg_shell_clear):
        assert {"REGISTER", "UNDO"} <= set(op.bl_options)
    obj, _ = _sheet()
    s = obj.ddg_shell
    assert not s.enabled and s.model == "CUBIC_SHELLS" and s.pin_group == "" and s.use_collisions
    assert bpy.types.Object.bl_rna.properties["ddg_shell"].fixed_type.properties["output"].default == "AUTO"
    assert 0.0 < s.air_damping <= 1.0 and s.substeps >= 1
    assert s.material == "COTTON" and s.membrane in {"SPRINGS", "STVK"} and s.integrator == "NEWMARK"
    # cotton-like, physical units: ~150 g/m², sub-millimetre, soft in bending
    assert 0.05 <= s.area_density <= 0.4 and 1e-5 <= s.thickness <= 1e-3
    bending = s.youngs_modulus * s.thickness ** 3 / (12 * (1 - s.poisson_ratio ** 2))
    assert 1e-7 < bending < 1e-2  # N·m
    entries = [e.name for e in addon_module("ddg_addon.registry").bake_entries()]
    assert "shells" in entries
    assert bpy.types.DDG_PT_shell_physics.bl_label == "DDG Shell"
    assert bpy.types.DDG_PT_shell_physics.bl_context == "physics"
    # every shipped preset applies and gives physical values (paper stiffer in bending than cotton)
    presets = addon_module("ddg_addon.presets_ui").SHIPPED / "shell"
    names = sorted(p.stem for p in presets.glob("*.py"))
    assert names == ["Cotton", "Paper", "Rubber", "Silk", "Thin Metal"]
    stiff = {}
    for name in names:
        with bpy.context.temp_override(object=obj, active_object=obj):
            exec(compile((presets / f"{name}.py").read_text(), name, "exec"), {})
        stiff[name] = s.youngs_modulus * s.thickness ** 3 / (12 * (1 - s.poisson_ratio ** 2))
        assert s.material != "CUSTOM", name  # the file's values are the material's
    assert stiff["Thin Metal"] > stiff["Paper"] > stiff["Cotton"] > stiff["Silk"]
    s.material = "SILK"
    assert s.area_density < 0.1
    s.thickness = 0.01  # editing a value makes the material custom
    assert s.material == "CUSTOM"
    # the strain limit of linearly implicit substeps: 10 % for cloth, paper and metal, off for rubber; a
    # custom material keeps whatever was set, and editing the limit leaves the material as it is
    assert obj.ddg_shell.bl_rna.properties["strain_limit"].default == pytest.approx(0.1)
    s.material = "RUBBER"
    assert s.strain_limit == 0.0
    s.material = "COTTON"
    assert s.strain_limit == pytest.approx(0.1)
    s.strain_limit = 0.05
    assert s.material == "COTTON"
    s.material = "CUSTOM"
    assert s.strain_limit == pytest.approx(0.05)
    shells_op = addon_module("operators.shells")
    sim = shells_op.build_simulation(bpy.context, obj, shells_op.scene_frames(bpy.context.scene)).sim
    assert sim.strain_limit == pytest.approx(0.05)
    # Adaptive Substeps: on by default, two halvings at most; off: none
    assert obj.ddg_shell.bl_rna.properties["adaptive_substeps"].default is True
    assert sim.substep_halvings == 2
    s.adaptive_substeps = False
    sim = shells_op.build_simulation(bpy.context, obj, shells_op.scene_frames(bpy.context.scene)).sim
    assert sim.substep_halvings == 0


def test_free_fall_is_exact_with_keys_by_absolute_frame(scene):
    """air_damping = 0: every vertex of a free sheet falls as z₀ − g t²/2, t = (f − frame_start)·fps_base/fps.

    The object is moved and rotated: gravity acts along world −Z, keys are local.
    Its faces include an n-gon (triangulated through loop triangles).
    """
    scene.frame_start, scene.frame_end = 3, 11
    scene.render.fps, scene.render.fps_base = 25, 1.0
    v, f = _grid(4, 1.0, 0.0, quads=True)
    hexagon = np.c_[2.0 + 0.3 * np.cos(np.arange(6) * np.pi / 3), 0.3 * np.sin(np.arange(6) * np.pi / 3), np.zeros(6)]
    faces = [list(q) for q in f] + [list(range(len(v), len(v) + 6))]
    obj = mesh_from_arrays("Fall", np.r_[v, hexagon], faces)
    obj.location = (0.5, -1.0, 3.0)
    obj.rotation_euler = (math.radians(30), 0.0, math.radians(45))
    bpy.context.view_layer.update()
    s = obj.ddg_shell
    s.output, s.air_damping = "SHAPE_KEYS", 0.0
    start = _world(obj, positions(obj, evaluated=False))
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    assert key_names(obj) == ["Basis"] + [f"ddg_shell_{fr:04d}" for fr in range(3, 12)]
    for fr in range(3, 12):
        t = (fr - 3) * scene.render.fps_base / scene.render.fps
        expected = start + np.array([0.0, 0.0, -0.5 * G * t * t])
        assert np.abs(_world(obj, _key(obj, fr)) - expected).max() < 2e-5, fr
    scene.frame_set(8)  # each frame shows its key
    assert np.allclose(positions(obj), _key(obj, 8), atol=1e-6)
    scene.frame_set(3)
    assert np.allclose(positions(obj), positions(obj, evaluated=False), atol=1e-6)


def test_pinned_corners_stay(scene):
    scene.frame_start, scene.frame_end = 1, 13
    obj, v = _sheet(n=8, z=1.0)
    corners = [0, 7]  # two corners along one side
    vg = obj.vertex_groups.new(name="pins")
    vg.add(corners, 1.0, "REPLACE")
    obj.ddg_shell.pin_group = "pins"
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    last = _key(obj, 13)
    assert np.abs(last[corners] - v[corners]).max() < 1e-6
    assert last[:, 2].min() < 1.0 - 0.15  # the free side swung down
    assert np.isfinite(last).all()


def test_pin_target_carries_the_pinned_vertices(scene):
    scene.frame_start, scene.frame_end = 1, 9
    obj, v = _sheet(n=6, z=1.0)
    pinned = [0, 5]
    obj.vertex_groups.new(name="pins").add(pinned, 1.0, "REPLACE")
    target = bpy.data.objects.new("Handle", None)
    scene.collection.objects.link(target)
    target.location = (0, 0, 0)
    target.keyframe_insert("location", frame=1)
    target.location = (0.4, 0.0, 0.2)
    target.keyframe_insert("location", frame=9)
    for fc in writers_fcurves(target):
        for kp in fc.keyframe_points:
            kp.interpolation = "LINEAR"
    _select(obj)
    obj.ddg_shell.pin_group = "pins"
    obj.ddg_shell.pin_target = target
    scene.frame_set(4)
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    assert scene.frame_current == 4  # the sampling restored the current frame
    for fr in (1, 5, 9):
        d = np.array([0.4, 0.0, 0.2]) * (fr - 1) / 8
        assert np.abs(_key(obj, fr)[pinned] - (v[pinned] + d)).max() < 1e-5, fr


def writers_fcurves(obj):
    ad = obj.animation_data
    try:
        from bpy_extras import anim_utils

        return anim_utils.action_get_channelbag_for_slot(ad.action, ad.action_slot).fcurves
    except (ImportError, AttributeError):
        return ad.action.fcurves


def test_flag_moves_downwind(scene):
    """A flag hanging from its pole (x = 0) with a Wind field blowing along +Y swings downwind about the pole.

    The pure pressure model pushes along the normal until the flag lies along the wind, so the flag swings
    like a pendulum: check the first quarter second (20 N/m² on 150 g/m² cotton: mean y ≈ 0.57 m at 0.125 s,
    from an explicit run with 2000 substeps per frame).
    """
    scene.frame_start, scene.frame_end = 1, 4
    obj, v = _sheet("Flag", n=8, size=1.0, z=2.0, plane="XZ")
    pole = np.flatnonzero(v[:, 0] < 1e-9).tolist()
    obj.vertex_groups.new(name="pole").add(pole, 1.0, "REPLACE")
    obj.ddg_shell.pin_group = "pole"
    obj.ddg_shell.use_wind = False
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    calm = _key(obj, 4)
    free = np.setdiff1d(np.arange(len(v)), pole)
    assert np.abs(calm[free, 1]).max() < 1e-3  # no wind: it hangs in its plane
    _wind_field(scene, (0.5, -2.0, 1.5), (-math.pi / 2, 0.0, 0.0), 20.0)  # local +Z → world +Y
    _select(obj)
    obj.ddg_shell.use_wind = True
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    mean_y = [_key(obj, f)[free, 1].mean() for f in range(1, 5)]
    assert mean_y[0] == 0.0 and mean_y[1] > 0.05 and mean_y[3] > 0.35  # downwind, metres
    assert np.all(np.diff(mean_y) > 0)
    assert np.abs(_key(obj, 4)[pole] - v[pole]).max() < 1e-6
    assert np.abs(_key(obj, 4)[free, 2] - v[free, 2]).max() < 0.1  # it turns about the pole, it does not fly off


def test_a_wind_tuned_for_blenders_cloth_is_reported(scene, capfd):
    """A field strength is a pressure (N/m²) on the sheet's real mass: 2000 — a strength that moves Blender's
    0.3 kg-per-vertex cloth — pushes 0.15 kg/m² cotton at ~1,400 g (face on, 1 + noise 0.0). The bake still
    runs and says so, naming the field; the 6 N/m² of a breeze with noise 1.5 (~10 g at its peak) says nothing."""
    scene.frame_start, scene.frame_end = 1, 2
    obj, v = _sheet("Flag", n=6, size=1.0, z=2.0, plane="XZ")
    obj.vertex_groups.new(name="pole").add(np.flatnonzero(v[:, 0] < 1e-9).tolist(), 1.0, "REPLACE")
    obj.ddg_shell.pin_group = "pole"
    obj.ddg_shell.integrator = "LINEARLY_IMPLICIT"
    wind = _wind_field(scene, (0.5, -2.0, 1.5), (-math.pi / 2, 0.0, 0.0), 2000.0)
    wind.name = "Gale"
    _select(obj)
    capfd.readouterr()
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    text = "".join(capfd.readouterr())
    peak_g = 2000.0 / (obj.ddg_shell.area_density * 9.81)
    found = re.search(r"Flag: Wind field 'Gale' pushes it at up to (\d+) g \(2000 N/m²", text)
    assert found, text[-2000:]
    assert int(found.group(1)) == round(peak_g)
    assert key_names(obj)[-1] == "ddg_shell_0002"
    wind.field.strength = 6.0
    wind.field.noise = 1.5
    capfd.readouterr()
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    assert "pushes it at up to" not in "".join(capfd.readouterr())


def test_gusts_follow_the_fields_seed_and_rebakes_repeat(scene):
    """Wind noise is drawn from the field's own ``seed`` (Blender gives a new field a time-based one): a
    re-bake of the same scene repeats every key exactly, and another seed blows other gusts."""
    scene.frame_start, scene.frame_end = 1, 6
    obj, v = _sheet("Flag", n=8, size=1.0, z=2.0, plane="XZ")
    pole = np.flatnonzero(v[:, 0] < 1e-9).tolist()
    obj.vertex_groups.new(name="pole").add(pole, 1.0, "REPLACE")
    obj.ddg_shell.pin_group = "pole"
    obj.ddg_shell.integrator = "LINEARLY_IMPLICIT"
    wind = _wind_field(scene, (0.5, -2.0, 1.5), (-math.pi / 2, 0.0, 0.0), 20.0)
    wind.field.noise = 1.0
    runs = []
    for seed in (3, 3, 4):
        wind.field.seed = seed
        _select(obj)
        assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
        runs.append(np.array([_key(obj, f) for f in range(1, 7)]))
    assert np.array_equal(runs[0], runs[1])
    assert np.abs(runs[2] - runs[0]).max() > 1e-3  # m

def test_sheet_on_a_collision_sphere_ends_outside_it(scene):
    scene.frame_start, scene.frame_end = 1, 30
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.3, location=(0, 0, 0), segments=24, ring_count=12)
    sphere = bpy.context.object
    sphere.modifiers.new("Collision", "COLLISION")
    obj, v = _sheet("Drape", n=12, size=1.0, z=0.55, quads=False)
    assert obj.ddg_shell.use_collisions
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    assert key_names(sphere) == []  # the collider is not baked
    for fr in (10, 20, 30):
        r = np.linalg.norm(_key(obj, fr), axis=1)
        # the sphere is a polygon approximation (inscribed faces): allow its sagitta
        assert r.min() > 0.3 * math.cos(math.pi / 12) - 1e-3, fr
    last = _key(obj, 30)
    centre = np.argmin(np.linalg.norm(v[:, :2], axis=1))
    assert 0.27 < last[centre, 2] < 0.36  # resting on top
    assert last[:, 2].min() < 0.2  # the rim fell past the equator


def test_linearly_implicit_drape_on_a_collision_sphere(scene):
    """The fast integrator through the operator: a cotton drape on a Collision sphere bakes every frame
    (shape keys by absolute frame), stays outside the sphere and rests on its top."""
    scene.frame_start, scene.frame_end = 1, 30
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.3, location=(0, 0, 0), segments=24, ring_count=12)
    sphere = bpy.context.object
    sphere.modifiers.new("Collision", "COLLISION")
    obj, v = _sheet("Drape", n=12, size=1.0, z=0.55, quads=False)
    obj.ddg_shell.integrator = "LINEARLY_IMPLICIT"
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    assert [k for k in key_names(obj) if k.startswith("ddg_shell_")] == [f"ddg_shell_{f:04d}" for f in range(1, 31)]
    for fr in (10, 20, 30):
        r = np.linalg.norm(_key(obj, fr), axis=1)
        assert r.min() > 0.3 * math.cos(math.pi / 12) - 1e-3, fr
    last = _key(obj, 30)
    centre = np.argmin(np.linalg.norm(v[:, :2], axis=1))
    assert 0.27 < last[centre, 2] < 0.36  # resting on top
    assert last[:, 2].min() < 0.2  # the rim fell past the equator


@pytest.mark.parametrize("integrator", ["NEWMARK", "LINEARLY_IMPLICIT"])
def test_cloth_half_over_the_edge_of_a_collision_plane_hangs_down(scene, integrator):
    """Blender's own Plane (2 m, open) with a Collision modifier, a 1 m sheet lying on it with half of it
    beyond the edge: the overhang hangs down over the edge, the rest stays on the plane (the overhang stayed
    flat in mid-air, or was thrown off, while the plane's open edge counted as a wall below its level)."""
    scene.frame_start, scene.frame_end = 1, 10
    bpy.ops.mesh.primitive_plane_add(size=2.0, location=(0, 0, 0))
    bpy.context.object.modifiers.new("Collision", "COLLISION")
    obj, v = _sheet("Tablecloth", n=11, size=1.0, z=0.01)
    obj.location.x = 1.0  # x from 0.5 to 1.5 m: the plane ends at x = 1
    obj.ddg_shell.integrator = integrator
    obj.ddg_shell.substeps = 4
    _select(obj)
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    lowest = min(_world(obj, _key(obj, fr))[:, 2].min() for fr in range(2, 11))
    assert lowest < -0.35
    last = _world(obj, _key(obj, 10))
    on_plane = v[:, 0] + 1.0 < 0.95
    assert np.abs(last[on_plane, 2]).max() < 0.03  # lying on it, within its Collision thickness


@pytest.mark.parametrize("integrator", ["NEWMARK", "LINEARLY_IMPLICIT"])
def test_tablecloth_on_a_collision_cube_hangs_on_every_side(scene, integrator):
    """Blender's Cube (0.6 m) with a Collision modifier and a 1.2 m sheet dropped on it, grid lines right above
    the cube's edges: the cloth hangs down on all four sides, nothing goes into the cube, nothing flies
    up (a vertex right above an edge, in the side face's plane, was pulled onto the cube's side)."""
    scene.frame_start, scene.frame_end = 1, 16
    bpy.ops.mesh.primitive_cube_add(size=0.6, location=(0, 0, -0.3))
    bpy.context.object.modifiers.new("Collision", "COLLISION")
    obj, v = _sheet("Tablecloth", n=25, size=1.2, z=0.05, quads=False)
    obj.ddg_shell.integrator = integrator
    obj.ddg_shell.substeps = 4
    _select(obj)
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    keys = [_world(obj, _key(obj, fr)) for fr in range(1, 17)]
    assert max(k[:, 2].max() for k in keys) < 0.05 + 1e-6  # nothing thrown up
    last = keys[-1]
    for axis in (0, 1):
        for sign in (-1, 1):
            skirt = sign * v[:, axis] > 0.45  # the sheet's outer band on that side
            assert np.median(last[skirt, 2]) < -0.1 and last[skirt, 2].max() < 0.0, (axis, sign)  # (corners fold out)
    inside = np.all(np.abs(last[:, :2]) < 0.3 - 1e-3, axis=1) & (last[:, 2] < -1e-3) & (last[:, 2] > -0.6)
    assert not inside.any()


def test_animated_collider_is_followed(scene):
    """A sphere keyframed to rise into a resting sheet (gravity off) pushes it up; it stays outside."""
    scene.frame_start, scene.frame_end = 1, 16
    scene.use_gravity = False
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.25, location=(0, 0, -0.4), segments=24, ring_count=12)
    sphere = bpy.context.object
    sphere.modifiers.new("Collision", "COLLISION")
    sphere.keyframe_insert("location", frame=1)
    sphere.location = (0, 0, 0.2)
    sphere.keyframe_insert("location", frame=16)
    obj, v = _sheet("Sheet", n=10, size=1.0, z=0.0, quads=False)
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    scene.frame_set(16)
    centre_z = _key(obj, 16)[np.argmin(np.linalg.norm(v[:, :2], axis=1)), 2]
    assert centre_z > 0.2 + 0.25 * math.cos(math.pi / 12) - 5e-3
    scene.use_gravity = True


def test_rest_shape_key_makes_a_shell(scene):
    """Rest = a curved shape key, start = the flat Basis, no gravity: the sheet springs toward its rest shape.

    A 20 cm rubber sheet; the rest key rolls it isometrically onto a cylinder of radius 10 cm (vertices at their
    arc-length positions), so only bending drives it (free-free period ≈ 0.8 s).
    """
    scene.frame_start, scene.frame_end = 1, 24
    scene.use_gravity = False
    obj, v = _sheet("Shell", n=9, size=0.2, z=0.0, quads=False)
    obj.shape_key_add(name="Basis")
    curved = obj.shape_key_add(name="Curved")
    R = 0.1
    bent = np.c_[R * np.sin(v[:, 0] / R), v[:, 1], R * (1 - np.cos(v[:, 0] / R))]
    curved.data.foreach_set("co", bent.astype(np.float32).ravel())
    curved.value = 0.0
    s = obj.ddg_shell
    s.material = "RUBBER"
    s.rest_shape = "Missing"
    with pytest.raises(RuntimeError, match="rest shape key 'Missing' not found"):
        bpy.ops.object.ddg_shell_bake()
    assert key_names(obj) == ["Basis", "Curved"]
    s.rest_shape = "Curved"
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    assert key_names(obj)[:2] == ["Basis", "Curved"]
    np.testing.assert_allclose(_key(obj, 1), v, atol=1e-6)  # it starts flat

    def bend(x):  # height of the side rows above the middle row: 0 flat, R(1 − cos 1) ≈ 4.6 cm at rest
        rows = v[:, 0]
        return x[np.isclose(np.abs(rows), 0.1), 2].mean() - x[np.isclose(rows, 0.0), 2].mean()

    target = bend(bent)
    bends = np.array([bend(_key(obj, fr)) for fr in range(1, 25)])
    assert abs(bends[0]) < 1e-9 and bends.max() > 0.5 * target
    e = np.array([tuple(ed.vertices) for ed in obj.data.edges])
    for fr in range(1, 25):  # nearly isometric: edge lengths stay within 2 % of the flat sheet's
        x = _key(obj, fr)
        ratio = np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1) / np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
        assert np.abs(ratio - 1).max() < 0.02, fr
    scene.use_gravity = True


def test_pc2_output_and_clear(scene, addon_module, tmp_path):
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot.blend"))
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 5
    obj, v = _sheet(n=5)
    obj.ddg_shell.output = "PC2"
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    cache = tmp_path / "ddg_cache" / f"{obj.name}_shell.pc2"
    assert cache.exists()
    frames, start, _ = addon_module("solvers.pc2").read_pc2(cache)
    assert frames.shape == (5, len(v), 3) and start == 1.0
    assert np.allclose(frames[0], v, atol=1e-6) and frames[-1][:, 2].max() < 1.0
    mod = obj.modifiers[0]
    assert mod.type == "MESH_CACHE" and mod.name == "DDG Cache shell"
    assert obj.data.shape_keys is None
    scene.frame_set(5)
    assert np.allclose(positions(obj), frames[-1], atol=1e-5)
    assert bpy.ops.object.ddg_shell_clear() == {"FINISHED"}
    assert len(obj.modifiers) == 0
    # AUTO: more than 100 frames go to PC2, fewer to shape keys
    scene.frame_end = 102
    obj.ddg_shell.output = "AUTO"
    obj.ddg_shell.substeps = 1
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    assert obj.modifiers[0].name == "DDG Cache shell" and obj.data.shape_keys is None
    scene.frame_end = 4
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}  # shape keys replace the cache
    assert len(obj.modifiers) == 0 and key_names(obj)[-1] == "ddg_shell_0004"


def test_clear_keeps_user_keys(scene):
    scene.frame_start, scene.frame_end = 1, 3
    obj, v = _sheet(n=4)
    obj.shape_key_add(name="Basis")
    mine = obj.shape_key_add(name="smile")
    mine.data[0].co = (9, 9, 9)
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    assert key_names(obj) == ["Basis", "smile", "ddg_shell_0001", "ddg_shell_0002", "ddg_shell_0003"]
    scene.frame_end = 4
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}  # a re-bake replaces only its own keys
    assert key_names(obj) == ["Basis", "smile"] + [f"ddg_shell_{f:04d}" for f in range(1, 5)]
    assert bpy.ops.object.ddg_shell_clear() == {"FINISHED"}
    assert key_names(obj) == ["Basis", "smile"]
    assert tuple(obj.data.shape_keys.key_blocks["smile"].data[0].co) == (9, 9, 9)


def test_bad_input_is_refused_and_nothing_changes(scene):
    scene.frame_start, scene.frame_end = 1, 3
    # zero-area face
    obj = mesh_from_arrays("Flat", [(0, 0, 0), (1, 0, 0), (2, 0, 0), (0, 1, 0)], [(0, 1, 2), (0, 1, 3)])
    with pytest.raises(RuntimeError, match="zero area"):
        bpy.ops.object.ddg_shell_bake()
    assert key_names(obj) == [] and len(obj.modifiers) == 0
    # duplicate (coincident) vertices
    obj = mesh_from_arrays("Dup", [(0, 0, 0), (1, 0, 0), (0, 1, 0), (1, 0, 0), (1, 1, 0)], [(0, 1, 2), (3, 4, 2)])
    with pytest.raises(RuntimeError, match="duplicate vertices"):
        bpy.ops.object.ddg_shell_bake()
    assert key_names(obj) == []
    # no faces
    obj = mesh_from_arrays("Points", [(0, 0, 0), (1, 0, 0)], [])
    with pytest.raises(RuntimeError, match="no faces"):
        bpy.ops.object.ddg_shell_bake()
    # NaN coordinates
    obj, _ = _sheet("NaN", n=3)
    obj.data.vertices[4].co = (float("nan"), 0, 0)
    with pytest.raises(RuntimeError, match="NaN"):
        bpy.ops.object.ddg_shell_bake()
    assert key_names(obj) == []
    # a missing pin group, a pin target without a pin group
    obj, _ = _sheet("Pins", n=3)
    obj.ddg_shell.pin_group = "missing"
    with pytest.raises(RuntimeError, match="pin group 'missing' not found"):
        bpy.ops.object.ddg_shell_bake()
    obj.ddg_shell.pin_group = ""
    obj.ddg_shell.pin_target = bpy.data.objects["Flat"]
    with pytest.raises(RuntimeError, match="set a pin group"):
        bpy.ops.object.ddg_shell_bake()
    assert key_names(obj) == []


def test_nonmanifold_edge_warns_and_still_bakes(scene):
    """Three triangles on one edge (a fin): treated as a boundary there, the bake runs and everything falls."""
    scene.frame_start, scene.frame_end = 1, 5
    verts = [(0, 0, 1), (1, 0, 1), (0.5, 1, 1), (0.5, -1, 1), (0.5, 0, 2)]
    obj = mesh_from_arrays("Fin", verts, [(0, 1, 2), (1, 0, 3), (0, 1, 4)])
    obj.ddg_shell.output = "SHAPE_KEYS"
    obj.ddg_shell.air_damping = 0.0
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    last = _key(obj, 5)
    t = 4 / scene.render.fps * scene.render.fps_base
    assert last.shape == (5, 3) and np.isfinite(last).all()
    assert np.allclose(last[:, 2], np.array(verts)[:, 2] - 0.5 * G * t * t, atol=1e-3)


def test_cancel_keeps_frames_so_far(scene, addon_module):
    bake = addon_module("ddg_addon.bake")
    scene.frame_start, scene.frame_end = 1, 10
    obj, _ = _sheet(n=5)
    seen = []

    def stop_after_four(job, frame):
        seen.append(frame)
        if len(seen) == 4:
            job.request_cancel()

    bake.add_frame_listener(stop_after_four)
    try:
        assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    finally:
        bake.remove_frame_listener(stop_after_four)
    assert seen == [1, 2, 3, 4]
    assert key_names(obj) == ["Basis"] + [f"ddg_shell_{f:04d}" for f in range(1, 5)]
    scene.frame_set(4)
    assert np.allclose(positions(obj), _key(obj, 4), atol=1e-6)


def test_bake_all_picks_it_up(scene):
    scene.frame_start, scene.frame_end = 1, 3
    a, _ = _sheet("On", n=4)
    a.ddg_shell.enabled = True
    b, _ = _sheet("Off", n=4, z=3.0)
    assert bpy.ops.scene.ddg_bake_all() == {"FINISHED"}
    assert key_names(a) == ["Basis", "ddg_shell_0001", "ddg_shell_0002", "ddg_shell_0003"]
    assert key_names(b) == []


def test_two_selected_objects_bake_together(scene):
    scene.frame_start, scene.frame_end = 1, 4
    a, _ = _sheet("A", n=4, z=1.0)
    b, _ = _sheet("B", n=5, z=2.0)
    a.select_set(True)
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    assert key_names(a)[-1] == "ddg_shell_0004" and key_names(b)[-1] == "ddg_shell_0004"


def test_instability_mid_bake_stops_and_keeps_frames(scene):
    """The explicit integrator far beyond its stability limit (0.2 mm aluminium, one step per frame) blows up:
    the bake stops with a message and keeps the finished frames, all finite."""
    scene.frame_start, scene.frame_end = 1, 30
    obj, v = _sheet("Metal", n=6)
    s = obj.ddg_shell
    s.material = "THIN_METAL"
    s.integrator = "EXPLICIT"
    s.substeps = 1
    obj.vertex_groups.new(name="pin").add([0], 1.0, "REPLACE")
    s.pin_group = "pin"
    with pytest.raises(RuntimeError, match="unstable"):
        bpy.ops.object.ddg_shell_bake()
    names = key_names(obj)
    kept = [int(n[-4:]) for n in names if n.startswith("ddg_shell_")]
    assert 1 <= len(kept) < 30 and kept == list(range(1, len(kept) + 1))
    assert all(np.isfinite(_key(obj, f)).all() for f in kept)
    np.testing.assert_allclose(_key(obj, 1), v, atol=1e-6)


def test_orthotropy_and_plasticity_reach_the_solver(scene):
    """A horizontal 10 cm rubber sheet clamped along one edge (two vertex rows) dips under gravity and springs
    back — an explicit run with 1600 substeps per frame dips 0.078 m; with a stiff material axis across the
    clamp (object axis X, Y0 = 20 E) 0.057 m, the same with a UV map whose u runs along X, and a u along the
    clamp stiffens nothing across it. Yielding hinges make it move differently; a UV axis without a UV map is
    refused."""
    scene.frame_start, scene.frame_end = 1, 8
    obj, v = _sheet("Cantilever", n=7, size=0.1, z=1.0, quads=False)
    obj.vertex_groups.new(name="hold").add(np.flatnonzero(v[:, 0] < -0.03).tolist(), 1.0, "REPLACE")
    s = obj.ddg_shell
    s.material = "RUBBER"
    s.pin_group = "hold"
    s.substeps = 4

    def dip():
        return 1.0 - min(_key(obj, f)[:, 2].min() for f in range(1, 9))

    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    iso = dip()
    iso_last = _key(obj, 8)
    assert 0.07 < iso < 0.09
    s.orthotropy = "UV"
    with pytest.raises(RuntimeError, match="UV map"):
        bpy.ops.object.ddg_shell_bake()
    s.orthotropy = "OBJECT"
    s.axis = "X"  # the sheet's own X: perpendicular to the held edge
    s.young_0, s.young_1 = 20.0, 1.0
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    object_axis = dip()
    assert 0.05 < object_axis < 0.85 * iso  # stiffer across the clamp
    # the same axis from a UV map whose u runs along x; one whose u runs along the clamp stiffens nothing there
    loops = np.empty(len(obj.data.loops), np.int32)
    obj.data.loops.foreach_get("vertex_index", loops)
    for name, columns in (("u_along_x", [0, 1]), ("u_along_y", [1, 0])):
        obj.data.uv_layers.new(name=name).uv.foreach_set("vector", v[loops][:, columns].astype(np.float32).ravel())
    s.orthotropy = "UV"
    s.uv_map = "u_along_x"
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    assert dip() == pytest.approx(object_axis, rel=1e-5)
    s.uv_map = "u_along_y"
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    assert dip() > 0.9 * iso
    s.orthotropy = "NONE"
    s.use_plasticity = True
    s.plastic_yield_angle = 0.0
    s.plastic_rate = 100.0
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    assert np.abs(_key(obj, 8) - iso_last).max() > 1e-3  # yielding hinges keep the bend: a different motion


def test_steps_that_did_not_converge_are_reported(scene, capfd):
    """Cotton (h²k/m ~ 10⁶) hanging from one edge, 16 × 16 vertices, Newmark at 2 substeps: the constant-Jacobian
    Newton solve fails on some substeps (measured 7 of 12 at the solver level), which the linearly implicit
    step redoes; the bake finishes, keeps every frame and says how many substeps were redone and what to try.
    With the exact Jacobian (full Newton) every step converges, and the linearly implicit integrator solves
    one linear system per substep: nothing to report."""
    scene.frame_start, scene.frame_end = 1, 7
    obj, v = _sheet("Hanging", n=16, plane="XZ")
    obj.vertex_groups.new(name="top").add([int(i) for i in np.flatnonzero(v[:, 0] < 1e-9)], 1.0, "REPLACE")
    s = obj.ddg_shell
    s.material = "COTTON"
    s.pin_group = "top"
    s.substeps = 2
    assert s.integrator == "NEWMARK"
    capfd.readouterr()
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    out = capfd.readouterr()
    text = out.out + out.err
    assert key_names(obj)[-1] == "ddg_shell_0007"
    assert all(np.isfinite(_key(obj, f)).all() for f in range(1, 8))
    found = re.search(r"Hanging: (\d+) of (\d+) substeps were redone by the linearly implicit step .*\(Newmark\)", text)
    assert found, text[-2000:]
    assert 1 <= int(found.group(1)) <= int(found.group(2)) == 12
    assert "Integrator › Linearly Implicit" in text and "Jacobian › Exact" in text
    s.jacobian = "EXACT"  # full Newton converges on cotton hanging in still air
    capfd.readouterr()
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    out = capfd.readouterr()
    assert "Newton did not converge" not in out.out + out.err and "stopped before Newton" not in out.out + out.err
    s.jacobian = "CONSTANT"
    s.integrator = "LINEARLY_IMPLICIT"
    capfd.readouterr()
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    out = capfd.readouterr()
    assert "Newton did not converge" not in out.out + out.err and "stopped before Newton" not in out.out + out.err
    # in a gusty wind full Newton costs 2–4× more per substep and still stops short: not suggested there
    s.integrator = "NEWMARK"
    wind = _wind_field(scene, (-1.0, 0.0, 0.5), (0.0, np.pi / 2, 0.5), 20.0)
    wind.field.noise, wind.field.seed = 0.5, 1
    capfd.readouterr()
    assert bpy.ops.object.ddg_shell_bake() == {"FINISHED"}
    out = capfd.readouterr()
    text = out.out + out.err
    assert re.search(r"Hanging: \d+ of 12 substeps were redone by the linearly implicit step .*\(Newmark\)", text), \
        text[-2000:]
    assert "Integrator › Linearly Implicit" in text and "Jacobian › Exact" not in text


def test_convergence_reports_name_what_ran_and_what_to_try(addon_module):
    """The closing reports from a simulation's counters: substeps redone by the linear fallback (a warning
    above a tenth of the substeps, else information), substeps kept unconverged (a warning), nothing when
    Newton converged; Jacobian › Exact only for cloth in still air without contact."""
    from types import SimpleNamespace

    reports = addon_module("operators.shells").convergence_reports

    def sim(integrator="NEWMARK", wind=(), jacobian="CONSTANT", faces=None, strain_limit=0.0, **stats):
        return SimpleNamespace(integrator=integrator, wind=wind, jacobian=jacobian, faces=faces,
                               strain_limit=strain_limit, stats={"steps": 46, **stats})

    (level, text), = reports([("Flag", sim(wind=("gusts",), linear_fallback_steps=45))])
    assert level == "WARNING" and text.startswith("Flag: 45 of 46 substeps were redone by the linearly implicit step")
    assert "Integrator › Linearly Implicit" in text and "Jacobian › Exact" not in text and "(Newmark)" in text
    (level, text), = reports([("Hat", sim(linear_fallback_steps=2, contacts_in_solve=10))])
    assert level == "INFO" and "2 of 46" in text and "Jacobian › Exact" not in text
    (level, text), = reports([("Curtain", sim(integrator="BACKWARD_EULER", unconverged_steps=3))])
    assert level == "WARNING" and "3 of 46 substeps stopped before Newton converged (Backward Euler)" in text
    assert "Jacobian › Exact" in text  # still air, no contact
    (level, text), = reports([("Sheet", sim(integrator="LINEARLY_IMPLICIT", unconverged_steps=1))])
    assert text.endswith("try more substeps")
    both = reports([("A", sim(linear_fallback_steps=20, unconverged_steps=1)), ("B", sim())])
    assert [t.split(":")[0] for _, t in both] == ["A", "A"]
    # the strain limit pulling back more than 1 % of the edges per substep: too long a substep for the mesh
    two_triangles = [[0, 1, 2], [0, 2, 3]]  # 5 edges

    def limited(k):
        return sim(integrator="LINEARLY_IMPLICIT", faces=two_triangles, strain_limit=0.1, strain_limited_edges=k)

    (level, text), = reports([("Drape", limited(46))])
    assert level == "WARNING" and text.startswith("Drape: on average 1 of its 5 edges per substep")
    assert "strain limit (0.1)" in text and text.endswith("try more substeps")
    assert reports([("Drape", limited(2))]) == []  # 2 in 46 substeps: under 1 % of the edges
    # or more than 5 % in one frame (a landing), named as a scene frame: frame index 4 after the initial state
    # at frame 1 is frame 6
    landing = sim(integrator="LINEARLY_IMPLICIT", faces=two_triangles, strain_limit=0.1, strain_limited_edges=2,
                  frames=23, peak_frame_strain_limited_edges=2, peak_strain_limited_frame=4)
    (level, text), = reports([("Drape", landing)], first_frame=1)
    assert level == "WARNING" and text.startswith("Drape: in frame 6 the strain limit (0.1) pulled back 1 of its 5 edges")
    assert text.endswith("try more substeps")
    (_, text), = reports([("Drape", landing)])
    assert text.startswith("Drape: in one frame")
    # substeps Adaptive Substeps took again as two halves: for information
    (level, text), = reports([("Drape", sim(integrator="LINEARLY_IMPLICIT", halved_substeps=3))])
    assert level == "INFO" and text.startswith("Drape: 3 substeps were taken again as two of half the length")
