"""object.ddg_smoke_bake / ddg_smoke_clear on real Blender meshes (simplicial smoke, ch. 9).

The container is an icosphere of radius 0.5 m centred at z = 0.5 (about 2.5K
tets), the emitter an icosphere of radius 0.12 m at z = 0.25; 24 fps. The
fresh-process test renders the saved .blend in a new Blender process whose
user directory does not even have the add-on installed.
"""

import json
import os
import subprocess
import sys
import textwrap

import bpy
import numpy as np
import pytest


TETS = 3000
CENTRE = np.array([0.0, 0.0, 0.5])
EMITTER = np.array([0.0, 0.0, 0.25])


def _ico(name, radius, location, subdivisions=3):
    bpy.ops.mesh.primitive_ico_sphere_add(radius=radius, subdivisions=subdivisions, location=tuple(location))
    obj = bpy.context.object
    obj.name = obj.data.name = name
    return obj


def _smoke_scene(scene, frames=10, tets=TETS):
    scene.frame_start, scene.frame_end = 1, frames
    scene.render.fps, scene.render.fps_base = 24, 1.0
    emitter = _ico("Burner", 0.12, EMITTER, subdivisions=2)
    emitter.ddg_smoke_emitter.enabled = True
    domain = _ico("Jar", 0.5, CENTRE)
    domain.ddg_smoke.target_tets = tets
    for o in bpy.context.view_layer.objects:
        o.select_set(o is domain)
    bpy.context.view_layer.objects.active = domain
    return domain, emitter


def _values(obj, name):
    attr = obj.data.attributes[name]
    out = np.empty(len(attr.data), np.float32)
    attr.data.foreach_get("value", out)
    return out.astype(float)


def _points(obj):
    out = np.empty(3 * len(obj.data.vertices), np.float32)
    obj.data.vertices.foreach_get("co", out)
    return out.reshape(-1, 3).astype(float)


def _frames_of(obj, field="density"):
    return sorted(int(a.name[len(field) + 1:]) for a in obj.data.attributes
                  if a.name.startswith(field + "_") and a.name[len(field) + 1:].isdigit())


def _inputs(obj):
    return _smoke_output().modifier_inputs(obj.modifiers["DDG Smoke"])


def _smoke_output():
    import importlib

    return importlib.import_module("bl_ext.user_default.ddg_physics.ddg_addon.smoke_output")


def _centroid_z(obj, frame):
    d = _values(obj, f"density_{frame:04d}")
    return float((_points(obj)[:, 2] * d).sum() / d.sum())


def test_registered_with_defaults_for_rising_hot_smoke(scene, addon_module):
    for op in (bpy.ops.object.ddg_smoke_bake, bpy.ops.object.ddg_smoke_clear):
        assert op.get_rna_type() is not None
    for cls in (bpy.types.OBJECT_OT_ddg_smoke_bake, bpy.types.OBJECT_OT_ddg_smoke_clear):
        assert {"REGISTER", "UNDO"} <= set(cls.bl_options)
    assert bpy.types.DDG_PT_smoke.bl_context == "physics" and bpy.types.DDG_PT_smoke.bl_label == "DDG Smoke"
    assert bpy.types.DDG_PT_smoke_emitter.bl_label == "DDG Smoke Emitter"
    obj = _ico("Probe", 1.0, (0, 0, 0), 1)
    s, e = obj.ddg_smoke, obj.ddg_smoke_emitter
    assert not s.enabled and not e.enabled and s.domain_type == "VOLUME"
    assert s.target_tets == 16000 and s.viscosity == 0.0 and s.substeps == 1 and s.dissipation == 0.0
    assert s.buoyancy_temperature == pytest.approx(0.02) and s.buoyancy_density == pytest.approx(0.05)
    assert e.rate == pytest.approx(1.0) and e.temperature == pytest.approx(10.0) and tuple(e.velocity) == (0, 0, 0)
    # net lift of fresh emitter smoke: β·ΔT − α·ρ > 0 (ρ ≤ 1 after a second)
    assert s.buoyancy_temperature * e.temperature - s.buoyancy_density * 1.0 > 0.1
    names = [b.name for b in addon_module("ddg_addon.registry").bake_entries()]
    assert "smoke" in names


def test_bake_writes_density_per_frame_and_the_smoke_rises(scene, addon_module):
    domain, emitter = _smoke_scene(scene, frames=12)
    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    out = bpy.data.objects["Jar_ddg_smoke"]
    assert out.type == "MESH" and len(out.data.polygons) == 0 and len(out.data.edges) == 0
    fluid = addon_module("solvers.fluid")
    tm = fluid.tetrahedralize(*_world_tris(domain), TETS)  # the cached mesh the bake used
    assert len(out.data.vertices) == len(tm.tets)
    centroids = tm.vertices[tm.tets].mean(axis=1)
    assert np.allclose(_points(out), centroids, atol=1e-6)  # sampled at tet centroids (inside the container)
    assert np.all(np.linalg.norm(_points(out) - CENTRE, axis=1) < 0.5)
    assert _frames_of(out) == list(range(1, 13)) and _frames_of(out, "temperature") == list(range(1, 13))
    assert np.all(_values(out, "density_0001") == 0.0)  # frame_start: the initial state, no smoke yet
    assert np.all(_values(out, "temperature_0001") == 0.0)  # ambient
    d12 = _values(out, "density_0012")
    pts = _points(out)
    near = np.linalg.norm(pts - EMITTER, axis=1) < 0.12
    assert d12[near].mean() > 0.2 and d12.max() == pytest.approx(d12[near].max())  # 11 frames × rate/24 ≈ 0.46
    assert d12[pts[:, 2] > 0.85].max() < 1e-3  # smoke has not reached the top in half a second
    hot = _values(out, "temperature_0012")
    assert 5.0 < hot[near].max() <= 10.0 + 1e-5 and hot.min() >= -1e-6  # emitter vertices at +10 K, centroids average 4
    z = [_centroid_z(out, f) for f in (3, 6, 9, 12)]
    assert all(b > a for a, b in zip(z, z[1:])) and z[-1] - z[0] > 0.01, z  # buoyant: the centroid rises
    inputs = _inputs(out)
    assert inputs["Frame Start"] == 1 and inputs["Frame End"] == 12
    assert inputs["Heat Scale"] == pytest.approx(0.1) and inputs["Material"].name == "Jar_ddg_smoke"
    mat = inputs["Material"]
    assert any(n.bl_idname == "ShaderNodeVolumePrincipled" for n in mat.node_tree.nodes)
    assert domain.hide_render and domain.display_type == "WIRE"  # the container would hide the smoke
    domain.ddg_smoke.hide_domain = False  # a glass container: shown again on the next bake
    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    assert not domain.hide_render and domain.display_type == "TEXTURED"
    scene.frame_set(7)
    ev = out.evaluated_get(bpy.context.evaluated_depsgraph_get())
    geometry = ev.evaluated_geometry()  # keep the geometry set alive while reading its volume
    vol = geometry.volume
    assert vol is not None and {g.name for g in vol.grids} == {"density", "heat"}


def _world_tris(obj):
    me = obj.data
    me.calc_loop_triangles()
    co = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", co)
    tri = np.empty(3 * len(me.loop_triangles), np.int32)
    me.loop_triangles.foreach_get("vertices", tri)
    m = np.array(obj.matrix_world)
    v = co.reshape(-1, 3).astype(float) @ m[:3, :3].T + m[:3, 3]
    return v, tri.reshape(-1, 3).astype(np.int64)


def test_rebake_updates_in_place_and_clear_removes_everything(scene, addon_module):
    domain, _ = _smoke_scene(scene, frames=8)
    n_obj, n_mesh, n_mat = len(bpy.data.objects), len(bpy.data.meshes), len(bpy.data.materials)
    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    cache = addon_module("solvers.fluid.tetmesh")._CACHE
    cached = len(cache)
    scene.frame_end = 5
    domain.ddg_smoke.emission_strength = 2.5
    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    assert len(cache) == cached  # same container: the tet mesh is reused
    assert [o.name for o in bpy.data.objects if o.name.startswith("Jar_ddg_smoke")] == ["Jar_ddg_smoke"]
    out = bpy.data.objects["Jar_ddg_smoke"]
    assert _frames_of(out) == [1, 2, 3, 4, 5] and _frames_of(out, "temperature") == [1, 2, 3, 4, 5]
    assert _inputs(out)["Frame End"] == 5
    glow = [n for n in out.data.materials[0].node_tree.nodes if n.label == "Emission Strength"][0]
    assert glow.inputs[1].default_value == pytest.approx(2.5)
    assert (len(bpy.data.objects), len(bpy.data.meshes), len(bpy.data.materials)) == (n_obj + 1, n_mesh + 1, n_mat + 1)
    # the container changes → re-meshed
    domain.data.vertices[0].co.z += 0.05
    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    assert len(cache) == cached + 1
    # clear from the output object: everything the bake made goes, the container shows again
    bpy.context.view_layer.objects.active = out
    assert bpy.ops.object.ddg_smoke_clear() == {"FINISHED"}
    assert bpy.data.objects.get("Jar_ddg_smoke") is None and bpy.data.meshes.get("Jar_ddg_smoke") is None
    assert bpy.data.materials.get("Jar_ddg_smoke") is None and bpy.data.node_groups.get("DDG Smoke Volume") is None
    assert (len(bpy.data.objects), len(bpy.data.meshes), len(bpy.data.materials)) == (n_obj, n_mesh, n_mat)
    assert not domain.hide_render and domain.display_type == "TEXTURED"
    bpy.context.view_layer.objects.active = domain
    assert bpy.ops.object.ddg_smoke_clear() == {"FINISHED"}  # nothing left: a no-op


def _snapshot(out):
    return (_frames_of(out), _values(out, "density_0004").copy(), _inputs(out)["Frame End"], len(out.data.vertices))


def test_bad_input_is_refused_and_changes_nothing(scene, capfd):
    import bmesh

    domain, emitter = _smoke_scene(scene, frames=4)
    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    out = bpy.data.objects["Jar_ddg_smoke"]
    before = _snapshot(out)
    n_obj = len(bpy.data.objects)
    # no emitter
    emitter.ddg_smoke_emitter.enabled = False
    with pytest.raises(RuntimeError, match="no smoke emitter"):
        bpy.ops.object.ddg_smoke_bake()
    emitter.ddg_smoke_emitter.enabled = True
    # the only emitter is outside the domain
    emitter.location = (3.0, 0.0, 0.25)
    with pytest.raises(RuntimeError, match="no smoke emitter inside the domain.*'Burner'.*outside the domain"):
        bpy.ops.object.ddg_smoke_bake()
    # a second emitter outside is reported, the bake goes on
    emitter.location = tuple(EMITTER)
    far = _ico("Stray", 0.1, (3.0, 0.0, 0.5), 1)
    far.ddg_smoke_emitter.enabled = True
    for o in bpy.context.view_layer.objects:
        o.select_set(o is domain)
    bpy.context.view_layer.objects.active = domain
    capfd.readouterr()
    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    assert "'Stray' is outside the domain" in capfd.readouterr().out
    bpy.data.objects.remove(far)
    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    before = _snapshot(out)
    # an open container: the message names the open boundary
    bm = bmesh.new()
    bm.from_mesh(domain.data)
    bm.faces.ensure_lookup_table()
    bm.faces.remove(bm.faces[0])
    bm.to_mesh(domain.data)
    bm.free()
    with pytest.raises(RuntimeError, match="Jar: .*not watertight: 3 open boundary edges, e.g. the edge between vertices"):
        bpy.ops.object.ddg_smoke_bake()
    # frame numbers must fit in 4 digits
    scene.frame_end = 10000
    with pytest.raises(RuntimeError, match="0–9999"):
        bpy.ops.object.ddg_smoke_bake()
    after = _snapshot(out)
    assert after[0] == before[0] and np.array_equal(after[1], before[1]) and after[2:] == before[2:]
    assert len(bpy.data.objects) == n_obj
    # a user object that happens to carry the output's name is never overwritten
    scene.frame_end = 4
    other = _ico("Other", 0.5, CENTRE)
    other.ddg_smoke.target_tets = TETS
    stranger = _ico("Other_ddg_smoke", 0.1, (2, 0, 0), 1)
    n_verts = len(stranger.data.vertices)
    bpy.context.view_layer.objects.active = other
    with pytest.raises(RuntimeError, match="'Other_ddg_smoke' exists and was not made by DDG Smoke"):
        bpy.ops.object.ddg_smoke_bake()
    assert len(stranger.data.vertices) == n_verts and not stranger.modifiers
    assert not any(a.name.startswith("density_") for a in stranger.data.attributes)


def test_cancel_keeps_the_finished_frames(scene, addon_module):
    bake = addon_module("ddg_addon.bake")
    domain, _ = _smoke_scene(scene, frames=10)

    def stop_after_four(job, frame):
        if frame == 4:
            job.request_cancel()

    bake.add_frame_listener(stop_after_four)
    try:
        assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    finally:
        bake.remove_frame_listener(stop_after_four)
    out = bpy.data.objects["Jar_ddg_smoke"]
    assert _frames_of(out) == [1, 2, 3, 4]
    assert _inputs(out)["Frame End"] == 4  # later frames hold frame 4
    assert _values(out, "density_0004").max() > 0


RENDER_SCRIPT = textwrap.dedent("""
    import json, sys
    import bpy, numpy as np
    blend, frames, png = sys.argv[1], [int(f) for f in sys.argv[2].split(",")], sys.argv[3]
    bpy.ops.wm.open_mainfile(filepath=blend)
    scene = bpy.context.scene
    result = {"addons": [a for a in bpy.context.preferences.addons.keys() if "ddg" in a],
              "modules": [m for m in sys.modules if "ddg_physics" in m], "world": scene.world is not None,
              "lights": sum(o.type == "LIGHT" for o in scene.objects), "frames": {}}
    for f in frames:
        scene.frame_set(f)
        ev = bpy.data.objects["Jar_ddg_smoke"].evaluated_get(bpy.context.evaluated_depsgraph_get())
        geometry = ev.evaluated_geometry()
        vol = geometry.volume
        scene.render.filepath = png % f
        bpy.ops.render.render(write_still=True)
        img = bpy.data.images.load(scene.render.filepath)
        px = np.array(img.pixels[:], dtype=np.float32).reshape(img.size[1], img.size[0], 4)[..., :3]
        result["frames"][f] = {"grids": sorted(g.name for g in vol.grids) if vol is not None else None,
                               "pixels": px.ravel().tolist()}
    print("RESULT " + json.dumps(result))
""")


def test_saved_file_renders_frame_f_in_a_fresh_process_without_the_addon(scene, tmp_path):
    domain, emitter = _smoke_scene(scene, frames=16)
    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    emitter.hide_render = True  # an unlit emitter would be a black ball in front of the smoke
    assert scene.world is None and not any(o.type == "LIGHT" for o in scene.objects)
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location, cam.rotation_euler = (0.0, -2.2, 0.5), (np.pi / 2, 0.0, 0.0)
    scene.camera = cam
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 8
    scene.cycles.use_denoising = False
    if hasattr(scene.cycles, "volume_biased"):  # 5.x: its unbiased volume integrator takes ~25 s here, ray marching ~1 s
        scene.cycles.volume_biased = True
    scene.render.resolution_x = scene.render.resolution_y = 64
    blend = tmp_path / "smoke.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    script = tmp_path / "render.py"
    script.write_text(RENDER_SCRIPT)
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "empty_user"))  # no add-on installed there
    res = subprocess.run([sys.executable, str(script), str(blend), "1,4,16", str(tmp_path / "f%d.png")],
                         env=env, capture_output=True, text=True, timeout=240)
    line = [l for l in res.stdout.splitlines() if l.startswith("RESULT ")]
    assert res.returncode == 0 and line, res.stdout[-2000:] + res.stderr[-2000:]
    r = json.loads(line[0][7:])
    assert r["addons"] == [] and r["modules"] == [] and not r["world"] and r["lights"] == 0
    img = {int(f): np.array(v["pixels"]).reshape(64, 64, 3) for f, v in r["frames"].items()}
    assert all(v["grids"] == ["density", "heat"] for v in r["frames"].values())
    lit = {f: im.sum(axis=2) > 0.02 for f, im in img.items()}
    assert lit[1].sum() == 0  # frame_start: no smoke yet, black
    assert lit[4].sum() >= 10 and lit[16].sum() > lit[4].sum()  # the plume grows
    assert np.abs(img[16] - img[4]).max() > 0.1  # frame f shows frame f
    rows = np.arange(64)[:, None] * np.ones((1, 64))  # Blender's pixel row 0 is the bottom of the image
    top4, top16 = rows[lit[4]].max(), rows[lit[16]].max()
    assert top16 > top4  # the glowing smoke reaches higher later


def test_surface_flow_bakes_dye_on_a_copy_that_rotates_with_the_vorticity(scene):
    """ω = z on the unit sphere is solid-body rotation at Ω = ½ rad/s about z: the dye turns 0.25 rad in 0.5 s."""
    scene.frame_start, scene.frame_end = 1, 13
    scene.render.fps, scene.render.fps_base = 24, 1.0
    globe = _ico("Globe", 1.0, (0, 0, 0), 3)
    me = globe.data
    p = _points(globe)
    me.attributes.new("ddg_vorticity", "FLOAT", "POINT").data.foreach_set("value", p[:, 2].astype(np.float32))
    dye = np.zeros((len(p), 4), np.float32)
    dye[:, 0] = p[:, 0] > 0.3
    dye[:, 2] = 1.0 - dye[:, 0]
    dye[:, 3] = 1.0
    me.color_attributes.new("Paint", "FLOAT_COLOR", "POINT").data.foreach_set("color", dye.ravel())
    globe.ddg_smoke.domain_type = "SURFACE"
    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    out = bpy.data.objects["Globe_ddg_smoke"]
    assert len(out.data.vertices) == len(p) and len(out.data.polygons) == len(me.polygons)
    assert np.allclose(_points(out), p, atol=1e-6)
    assert globe.hide_render and globe.hide_viewport  # the copy stands in for the surface

    def vectors(name):
        v = np.empty(3 * len(p), np.float32)
        out.data.attributes[name].data.foreach_get("vector", v)
        return v.reshape(-1, 3).astype(float)

    frames = sorted(int(a.name[4:]) for a in out.data.attributes if a.name.startswith("dye_"))
    assert frames == list(range(1, 14))
    assert np.allclose(vectors("dye_0001"), dye[:, :3])  # frame_start: the painted dye

    def angle(f):
        red = vectors(f"dye_{f:04d}")[:, 0]
        return np.arctan2((red * p[:, 1]).sum(), (red * p[:, 0]).sum())

    assert angle(1) == pytest.approx(0.0, abs=1e-6)
    assert angle(13) == pytest.approx(0.25, rel=0.1)  # Ω t = ½ · 12/24
    assert angle(7) == pytest.approx(0.125, rel=0.1)
    assert vectors("dye_0013").min() >= -1e-6 and vectors("dye_0013").max() <= 1 + 1e-6  # no over/undershoot
    # the modifier shows frame f's dye as the colour attribute the material reads
    scene.frame_set(7)
    ev = out.evaluated_get(bpy.context.evaluated_depsgraph_get())
    shown = ev.to_mesh()
    col = np.empty(4 * len(p), np.float32)
    shown.attributes["ddg_dye"].data.foreach_get("color", col)
    ev.to_mesh_clear()
    assert np.allclose(col.reshape(-1, 4)[:, :3], vectors("dye_0007"), atol=1e-6)
    mat = out.data.materials[0]
    assert any(n.bl_idname == "ShaderNodeAttribute" and n.attribute_name == "ddg_dye" for n in mat.node_tree.nodes)
    # no initial vorticity → refused, the previous bake stays
    globe.data.attributes.remove(globe.data.attributes["ddg_vorticity"])
    bpy.context.view_layer.objects.active = globe
    with pytest.raises(RuntimeError, match="no initial vorticity"):
        bpy.ops.object.ddg_smoke_bake()
    assert bpy.data.objects.get("Globe_ddg_smoke") is out
    assert bpy.ops.object.ddg_smoke_clear() == {"FINISHED"}
    assert bpy.data.objects.get("Globe_ddg_smoke") is None and not globe.hide_render and not globe.hide_viewport


def test_obstacles_are_holes_and_box_mode_fills_the_bounds(scene):
    domain, emitter = _smoke_scene(scene, frames=3)
    rock = _ico("Rock", 0.15, (0.0, 0.0, 0.65), 2)
    holes = bpy.data.collections.new("Obstacles")
    scene.collection.children.link(holes)
    holes.objects.link(rock)
    domain.ddg_smoke.obstacles = holes
    bpy.context.view_layer.objects.active = domain
    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    pts = _points(bpy.data.objects["Jar_ddg_smoke"])
    r = np.linalg.norm(pts - (0.0, 0.0, 0.65), axis=1)
    assert r.min() > 0.12  # no sample inside the rock (icosphere r = 0.15 has inradius ≈ 0.14)
    assert np.sum(r < 0.25) > 10  # but the fluid reaches round it
    domain.ddg_smoke.obstacles = None
    domain.ddg_smoke.use_box = True  # open air: the container's bounding box
    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    pts = _points(bpy.data.objects["Jar_ddg_smoke"])
    corner = np.array([0.5, 0.5, 1.0])
    assert np.linalg.norm(pts - corner, axis=1).min() < 0.2  # the box's corners are fluid too
    assert np.all(pts.min(axis=0) >= (-0.5, -0.5, 0.0)) and np.all(pts.max(axis=0) <= (0.5, 0.5, 1.0))


def test_keyframed_emitter_rate_is_followed_frame_by_frame(scene):
    domain, emitter = _smoke_scene(scene, frames=9)

    def masses():
        out = bpy.data.objects["Jar_ddg_smoke"]
        return np.array([_values(out, f"density_{f:04d}").sum() for f in range(1, 10)])

    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    steady = masses()
    e = emitter.ddg_smoke_emitter
    e.keyframe_insert("rate", frame=4)
    e.rate = 0.0
    e.keyframe_insert("rate", frame=5)  # a puff: emits through frame 4, then stops
    e.rate = 1.0  # the current value is not what the bake uses: the F-curve is
    bpy.context.view_layer.objects.active = domain
    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    puff = masses()
    assert np.allclose(puff[:5], steady[:5], rtol=1e-5)  # same until the rate drops
    assert steady[8] > 1.3 * steady[5]  # a steady emitter keeps adding smoke …
    assert puff[8] <= 1.01 * puff[5]  # … the puff does not


def test_rebake_reuses_the_material_so_user_edits_survive(scene):
    """The output material is reused by a re-bake: nodes a user added and values a user changed stay; of the panel's
    settings only those changed since the last bake are written (here the glow)."""
    domain, _ = _smoke_scene(scene, frames=3)
    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    out = bpy.data.objects["Jar_ddg_smoke"]
    mat = _inputs(out)["Material"]
    n_mat = len(bpy.data.materials)
    nodes = mat.node_tree.nodes
    vol = next(n for n in nodes if n.bl_idname == "ShaderNodeVolumePrincipled")
    vol.inputs["Color"].default_value = (0.2, 0.5, 0.9, 1.0)  # the user's tint
    note = nodes.new("ShaderNodeValue")
    note.label = "User node"
    domain.ddg_smoke.emission_strength = 1.5  # a panel change
    bpy.context.view_layer.objects.active = domain
    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    assert _inputs(out)["Material"] == mat and out.data.materials[0] == mat and len(bpy.data.materials) == n_mat
    assert any(n.label == "User node" for n in mat.node_tree.nodes)
    vol = next(n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeVolumePrincipled")
    assert tuple(vol.inputs["Color"].default_value)[:3] == pytest.approx((0.2, 0.5, 0.9))
    glow = next(n for n in mat.node_tree.nodes if n.label == "Emission Strength")
    assert glow.inputs[1].default_value == pytest.approx(1.5)
    domain.ddg_smoke.smoke_color = (0.9, 0.1, 0.1)  # now the panel colour changes: it is applied
    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    assert tuple(vol.inputs["Color"].default_value)[:3] == pytest.approx((0.9, 0.1, 0.1))
    # a material of the user's own in the modifier is used as it is
    own = bpy.data.materials.new("My Smoke")
    mod = out.modifiers["DDG Smoke"]
    _smoke_output()._set_inputs(mod, {"Material": own})
    assert _inputs(out)["Material"] == own, _inputs(out)
    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}
    assert _inputs(out)["Material"] == own and own.get("ddg_smoke_material") is None
    # clear removes only what the bake made
    bpy.context.view_layer.objects.active = out
    assert bpy.ops.object.ddg_smoke_clear() == {"FINISHED"}
    assert bpy.data.materials.get("My Smoke") is own


def _channel_object(name, length=1.0, width=0.3, spacing=0.03, hole=((0.3, 0.0), 0.04)):
    import importlib

    surface = importlib.import_module("bl_ext.user_default.ddg_physics.solvers.fluid.surface")
    v, f = surface.channel_mesh(length, width, spacing, *hole)
    me = bpy.data.meshes.new(name)
    me.from_pydata(v.tolist(), [], f.tolist())
    me.update()
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    for group, where in (("ddg_inflow", v[:, 0] < 1e-9), ("ddg_outflow", v[:, 0] > length - 1e-9)):
        obj.vertex_groups.new(name=group).add(np.flatnonzero(where).tolist(), 1.0, "REPLACE")
    dye = np.c_[(v[:, 1] > 0).astype(float), np.zeros(len(v)), (v[:, 1] <= 0).astype(float), np.ones(len(v))]
    me.color_attributes.new("Dye", "FLOAT_COLOR", "POINT").data.foreach_set("color", dye.astype(np.float32).ravel())
    obj.ddg_smoke.domain_type = "SURFACE"
    for o in bpy.context.view_layer.objects:
        o.select_set(o is obj)
    bpy.context.view_layer.objects.active = obj
    return obj, v


def test_surface_channel_with_inflow_and_a_sticky_obstacle(scene):
    """Fig. 7 set-up through the operator: fluid enters at 1 m/s through ddg_inflow, leaves through ddg_outflow;
    the dye (red above the axis, blue below) is carried downstream and the inlet keeps its colours."""
    scene.frame_start, scene.frame_end = 1, 13
    scene.render.fps, scene.render.fps_base = 24, 1.0
    ch, v = _channel_object("Channel")
    s = ch.ddg_smoke
    s.inflow_speed = 1.0
    s.viscosity = 1e-3
    s.no_slip_obstacles = True
    s.sharp_dye = True
    assert bpy.ops.object.ddg_smoke_bake() == {"FINISHED"}  # no ddg_vorticity attribute: starts irrotational
    out = bpy.data.objects["Channel_ddg_smoke"]

    def dye(f):
        d = np.empty(3 * len(v), np.float32)
        out.data.attributes[f"dye_{f:04d}"].data.foreach_get("vector", d)
        return d.reshape(-1, 3).astype(float)

    first, last = dye(1), dye(13)
    inlet = v[:, 0] < 1e-9
    assert np.allclose(last[inlet], first[inlet], atol=1e-6)  # the inlet feeds its dye
    # 0.5 s at 1 m/s: the upstream half keeps its bands (a uniform stream ahead of the disk) …
    ahead = (v[:, 0] < 0.2) & (np.abs(v[:, 1]) > 0.05)
    assert np.allclose(last[ahead], first[ahead], atol=0.1)
    # … and behind the disk the two colours have been carried round it and mixed into its wake
    wake = (v[:, 0] > 0.4) & (v[:, 0] < 0.7) & (np.abs(v[:, 1]) < 0.03)
    assert np.abs(last[wake] - first[wake]).max() > 0.2
    assert last.min() >= -1e-6 and last.max() <= 1 + 1e-6
    # a missing vertex group is refused, nothing changed
    s.outflow_group = "nope"
    with pytest.raises(RuntimeError, match="Outflow vertex group 'nope'"):
        bpy.ops.object.ddg_smoke_bake()
    assert bpy.data.objects.get("Channel_ddg_smoke") is out and out.data.attributes.get("dye_0013") is not None
