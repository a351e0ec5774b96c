"""Discrete shells and cubic shells on Blender meshes: settings, bake and clear operators, Physics panel.

Course notes ch. 4 (discrete shells: membrane + hinge bending, damping,
plasticity through rest angles), ch. 5 §1–6 (the isometric bending model /
cubic shells, orthotropy, inexact Newton with a constant Jacobian) and
ch. 12 (variational integrators). The physics lives in
:mod:`solvers.shells` (:class:`~solvers.shells.ShellSimulation`); this module
only gathers what the solver needs from the scene and writes the frames back.

What is read from Blender, in world space and SI units (metres, seconds):

* the mesh (n-gons triangulated through loop triangles; keys are written on
  the original vertices); its rest shape is the Basis or a chosen shape key
  (a curved rest shape is what makes a *shell*): rest = that key, start = the
  current Basis positions;
* pins: a vertex group (weight > 0.5), optionally following an animated
  *pin target* object — its ``matrix_world`` is sampled at every frame before
  the bake, and the pinned vertices move rigidly with it;
* colliders: every mesh with a Collision modifier (its evaluated world
  vertices, sampled at every frame when it moves), with the modifier's outer
  thickness; an optional ground plane;
* wind: every Wind force field of the scene (strength, noise, flow, location), blowing along the
  field's local +Z for every field shape, as Blender's own Wind does;
* the scene's gravity (``use_gravity``), frame range and frame rate: frame f
  is time ``(f − frame_start)·fps_base/fps``.

Frames go to shape keys ``ddg_shell_<frame>`` (keyed so each frame shows its
key) or to a PC2 cache played by a Mesh Cache modifier ``DDG Cache shell``
(``AUTO``: PC2 above 100 frames). ``object.ddg_shell_clear`` removes only those.
"""

from __future__ import annotations

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from ..ddg_addon import bridge, writers
from ..ddg_addon.bake import BakeError, BakeJob, BakeOperatorMixin, scene_frames
from ..ddg_addon.panels import DDGPhysicsPanel
from ..ddg_addon.polls import active_object_poll
from ..ddg_addon.registry import BakeEntry, register_bake, unregister_bake
from ..solvers import geometry, shells
from ..solvers.sparse_cholesky import default_backend

PREFIX = "ddg_shell_"
SOLVER = "shell"
CACHE_MODIFIER = f"DDG Cache {SOLVER}"

#: shipped material presets in physical units (area density kg/m², thickness m, Young's modulus Pa, Poisson ratio);
#: used when the solver package offers no MATERIAL_PRESETS of its own (the solver's values win)
#: the solver's presets as plain numbers (property defaults and the preset selector)
PRESET_VALUES = {name: {k: float(getattr(mat, k)) for k in ("area_density", "thickness", "youngs_modulus", "poisson_ratio")}
                 for name, mat in shells.MATERIAL_PRESETS.items()}

# the strain limit each preset sets (dimensionless; 0 = off): cloth, paper and metal stretch far less than 10 %
# under any load a bake applies, so a longer edge is the linearised step's error; rubber stretches for real
STRAIN_LIMITS = {"COTTON": 0.1, "SILK": 0.1, "PAPER": 0.1, "RUBBER": 0.0, "THIN_METAL": 0.1}

MATERIAL_ITEMS = [
    ("COTTON", "Cotton", "Shirting cotton, 150 g/m², bending rigidity 5e-6 N·m, tensile stiffness 1e4 N/m (an effective plate)"),
    ("SILK", "Silk", "Habotai silk, 40 g/m², bending rigidity 1e-6 N·m: drapes and flutters"),
    ("PAPER", "Paper", "80 g/m² office paper, 0.1 mm, E = 4 GPa: stiff in bending, creases with plasticity"),
    ("RUBBER", "Rubber", "1 mm natural-rubber sheet, E = 2 MPa, ν = 0.49: soft and stretchy"),
    ("THIN_METAL", "Thin Metal", "0.2 mm aluminium sheet, E = 69 GPa: nearly rigid, dents with plasticity"),
    ("CUSTOM", "Custom", "Your own area density, thickness, Young's modulus and Poisson ratio"),
]


def material_values(name: str) -> dict:
    """Physical parameters (kg/m², m, Pa, –) of the solver's preset ``name``."""
    return dict(PRESET_VALUES[name])


_applying = False


def _material_update(self, context):
    global _applying
    if self.material == "CUSTOM":
        return
    _applying = True
    try:
        for k, v in material_values(self.material).items():
            setattr(self, k, v)
        self.strain_limit = STRAIN_LIMITS.get(self.material, self.strain_limit)
    finally:
        _applying = False


def _custom_update(self, context):
    if not _applying and self.material != "CUSTOM":
        preset = material_values(self.material)
        if any(abs(getattr(self, k) - v) > 1e-6 * max(abs(v), 1e-12) for k, v in preset.items()):
            self["material"] = len(MATERIAL_ITEMS) - 1  # CUSTOM, without re-running the update


class DDG_PG_shell(bpy.types.PropertyGroup):
    """Discrete / cubic shell settings of one mesh object (Properties › Physics › DDG Shell).

    Defaults: a cotton-like cloth (150 g/m², bending rigidity 5e-6 N·m, tensile stiffness 1e4 N/m), cubic
    shells, spring membrane, Newmark, the scene's gravity and Wind fields,
    Collision-modifier objects as colliders, light air damping.
    """

    enabled: BoolProperty(name="DDG Shell", default=False,
                          description="Include this object in DDG bakes (Bake All, command-line --bake-all)")
    model: EnumProperty(name="Bending Model", default="CUBIC_SHELLS", items=[
        ("CUBIC_SHELLS", "Cubic Shells", "Isometric bending model (ch. 5): a constant bending Hessian plus the cubic "
                                         "curved-rest-shape term; fast, prefactored implicit steps"),
        ("DISCRETE_SHELLS", "Discrete Shells", "Nonlinear hinge bending (ch. 4): (θ − θ̄)²|ē|/h̄ per edge; handles large "
                                               "bending of curved shells exactly, slower"),
    ], description="Bending energy of the shell")
    material: EnumProperty(name="Material", items=MATERIAL_ITEMS, default="COTTON", update=_material_update,
                           description="Fill in area density, thickness, Young's modulus and Poisson ratio of a material")
    area_density: FloatProperty(name="Area Density", default=PRESET_VALUES["COTTON"]["area_density"], min=1e-6,
                                soft_max=20.0, precision=4, update=_custom_update,
                                description="Mass per unit area in kg/m² (cotton 0.15, paper 0.08, 0.5 mm aluminium 1.35)")
    thickness: FloatProperty(name="Thickness", default=PRESET_VALUES["COTTON"]["thickness"], min=1e-7, soft_max=0.05,
                             precision=5, unit="LENGTH", subtype="DISTANCE", update=_custom_update,
                             description="Sheet thickness t in metres; bending stiffness D = E·t³/(12(1−ν²)) grows with t³")
    youngs_modulus: FloatProperty(name="Young's Modulus", default=PRESET_VALUES["COTTON"]["youngs_modulus"], min=1.0,
                                  soft_max=3e11, update=_custom_update,
                                  description="Young's modulus E in Pa (rubber 1e6, cloth ~1e7–1e8, paper 3e9, aluminium 7e10)")
    poisson_ratio: FloatProperty(name="Poisson Ratio", default=PRESET_VALUES["COTTON"]["poisson_ratio"], min=0.0,
                                 max=0.49, precision=3, update=_custom_update,
                                 description="Poisson ratio ν (dimensionless, 0–0.49)")
    membrane: EnumProperty(name="Membrane", default="SPRINGS", items=[
        ("SPRINGS", "Edge Springs", "Edge springs k(|e| − |ē|)² (ch. 4 §3): cheap, robust under compression"),
        ("STVK", "St. Venant–Kirchhoff", "Constant-strain triangles with Young's modulus and Poisson ratio"),
    ], description="In-plane (stretch) energy")
    rest_shape: StringProperty(name="Rest Shape", default="",
                               description="Shape key holding the stress-free (rest) shape; empty: the Basis. The bake "
                                           "starts from the Basis positions, so a curved rest key makes a shell that "
                                           "springs back into it")
    pin_group: StringProperty(name="Pin Group", default="",
                              description="Vertex group whose vertices (weight > 0.5) are held in place")
    pin_target: PointerProperty(name="Pin Target", type=bpy.types.Object,
                                description="Optional object whose animated transform carries the pinned vertices along "
                                            "(sampled at every frame before the bake)")
    use_collisions: BoolProperty(name="Collision Objects", default=True,
                                 description="Collide with every mesh that has a Collision modifier (static or animated; "
                                             "its outer thickness is added to the gap)")
    use_ground: BoolProperty(name="Ground", default=False, description="Collide with a horizontal ground plane")
    ground_height: FloatProperty(name="Ground Height", default=0.0, unit="LENGTH", subtype="DISTANCE",
                                 description="World Z of the ground plane in metres")
    collision_thickness: FloatProperty(name="Collision Distance", default=0.005, min=0.0, soft_max=0.1, precision=4,
                                       unit="LENGTH", subtype="DISTANCE",
                                       description="Gap the sheet keeps from colliders and the ground, in metres")
    friction: FloatProperty(name="Friction", default=0.3, min=0.0, soft_max=2.0, precision=3,
                            description="Coulomb friction coefficient at contacts (dimensionless)")
    self_collision: BoolProperty(name="Self Collision", default=False,
                                 description="Keep the sheet from passing through itself (slower)")
    air_damping: FloatProperty(name="Air Damping", default=0.1, min=0.0, soft_max=10.0, precision=3,
                               description="Air drag rate in 1/s: a force −(air damping)·m·v on every vertex; 0: a free "
                                           "sheet falls exactly as z₀ − g t²/2")
    bending_damping: FloatProperty(name="Bending Damping", default=0.0, min=0.0, soft_max=0.01, precision=7,
                                   description="Rayleigh damping of bending in N·m·s per hinge: a force −c·θ̇·∇θ (ch. 4 §4); "
                                               "damps brim and flag vibrations. About the bending rigidity D (N·m) times "
                                               "a relaxation time in seconds")
    use_wind: BoolProperty(name="Wind Fields", default=True, description="The scene's Wind force fields blow on the sheet")
    use_plasticity: BoolProperty(name="Plasticity", default=False,
                                 description="Folds beyond the yield angle become permanent creases (ch. 4 §5)")
    plastic_yield_angle: FloatProperty(name="Yield Angle", default=0.35, min=0.0, max=3.14159, subtype="ANGLE",
                                       unit="ROTATION",
                                       description="A hinge bent further than this from its rest angle starts to yield")
    plastic_rate: FloatProperty(name="Plastic Rate", default=5.0, min=0.0, soft_max=100.0, precision=3,
                                description="How fast the rest angle follows the bent angle beyond the yield angle, in 1/s")
    orthotropy: EnumProperty(name="Orthotropy", default="NONE", items=[
        ("NONE", "Isotropic", "Bending stiffness the same in every direction"),
        ("UV", "UV Map", "The material's first axis is the u direction of a UV map (warp follows the texture)"),
        ("OBJECT", "Object Axis", "The material's first axis is a local axis of an object (this one if none)"),
    ], description="Direction-dependent bending stiffness (ch. 5 §4)")
    uv_map: StringProperty(name="UV Map", default="", description="UV map whose u direction is the material axis (empty: the active one)")
    axis_object: PointerProperty(name="Axis Object", type=bpy.types.Object,
                                 description="Object whose local axis is the material axis (empty: this object)")
    axis: EnumProperty(name="Axis", default="X", items=[("X", "X", "Local X"), ("Y", "Y", "Local Y"), ("Z", "Z", "Local Z")],
                       description="Which local axis of the axis object is the material's first axis")
    young_0: FloatProperty(name="Y0", default=1.0, min=1e-4, soft_max=100.0, precision=3,
                           description="Young's modulus along the material axis, relative to Young's modulus (dimensionless)")
    young_1: FloatProperty(name="Y1", default=1.0, min=1e-4, soft_max=100.0, precision=3,
                           description="Young's modulus across the material axis, relative to Young's modulus (dimensionless)")
    shear_01: FloatProperty(name="G01", default=0.385, min=1e-5, soft_max=100.0, precision=3,
                            description="Shear modulus relative to Young's modulus (dimensionless; isotropic 1/(2(1+ν)) ≈ "
                                        "0.385): low values (cloth ~0.05) make diagonal bending and twisting easy (ch. 5 §4)")
    integrator: EnumProperty(name="Integrator", default="NEWMARK", items=[
        ("NEWMARK", "Newmark", "Newmark β = ¼, γ = ½ (trapezoidal, energy-faithful, implicit): a Newton solve per "
         "substep; a substep where it does not converge (stiff cloth such as cotton in motion) is redone by the "
         "linearly implicit step, damped (a cotton flag: 2–3× slower than Linearly Implicit, which takes every "
         "substep that way)"),
        ("BACKWARD_EULER", "Backward Euler", "Implicit Euler: very stable, damps motion"),
        ("EXPLICIT", "Explicit", "Newmark β = 0 (central differences): cheap steps, needs many substeps for stiff sheets"),
        ("LINEARLY_IMPLICIT", "Linearly Implicit (fast)",
         "Backward Euler with one Newton step per substep on the current Jacobian, contact as velocity "
         "constraints in the solve: one factorisation per substep, fast for stiff cloth in contact; damps motion, "
         "use more substeps for livelier cloth"),
    ], description="Time integrator (ch. 4 §4, ch. 12)")
    jacobian: EnumProperty(name="Jacobian", default="CONSTANT", items=[
        ("CONSTANT", "Constant", "Inexact Newton with the prefactored rest Jacobian (ch. 5 §6): fast"),
        ("EXACT", "Exact", "Newton with the exact Jacobian every iteration: robust for very large deformations "
         "and for stiff cloth hanging in still air (cotton converges in a few iterations per step where the "
         "constant one stalls); in wind it costs 2–4× more per substep"),
    ], description="Jacobian used by the implicit solves")
    strain_limit: FloatProperty(name="Strain Limit", default=STRAIN_LIMITS["COTTON"], min=0.0, max=0.9, soft_max=0.5,
                                precision=3, step=1,
                                description="Linearly implicit substeps (that integrator, and Newmark's redone substeps): "
                                            "no edge ends a substep stretched or shrunk by more than this fraction of its "
                                            "rest length (0.1 = 10 %; 0 = off). A linearised step stretches edges that turn "
                                            "fast (on a cotton drape at 2 substeps up to 80 %); the presets set 0.1, rubber 0")
    adaptive_substeps: BoolProperty(
        name="Adaptive Substeps", default=True,
        description="Linearly Implicit with a strain limit: a substep whose linear step left more than 5 % of the "
                    "edges beyond the limit (a landing or a gust too fast for it, whose stretch friction would then "
                    "hold) is taken again as two of half the length, up to twice (4× finer). A 40 × 40 cotton sheet "
                    "dropped on a sphere at 2 substeps: at most 4.1 J of elastic energy over its first half second instead "
                    "of 27 J, and it drapes further down, towards where 4 substeps put it, for 7 % more time")
    substeps: IntProperty(name="Substeps", default=2, min=1, max=1000,
                          description="Time steps per frame (count); more for stiff materials, fast motion or thin colliders")
    output: EnumProperty(name="Output", items=writers.OUTPUT_ITEMS, default="AUTO", description="Where baked frames go")


# --- reading the scene -------------------------------------------------------------------


def _has_collision(obj) -> bool:
    return obj.type == "MESH" and any(m.type == "COLLISION" for m in obj.modifiers)


def _targets(context):
    """Meshes to bake: the selected and active meshes, except colliders that do not enable DDG Shell."""
    objs = [o for o in context.selected_objects if o.type == "MESH"]
    act = context.active_object
    if act is not None and act.type == "MESH" and act not in objs:
        objs.insert(0, act)
    out, seen = [], set()
    for o in objs:
        if o.name in seen or (_has_collision(o) and not o.ddg_shell.enabled):
            continue
        seen.add(o.name)
        out.append(o)
    return out


def _key_positions(obj, name):
    key = obj.data.shape_keys
    kb = key.key_blocks[name] if name else key.reference_key
    out = np.empty(3 * len(kb.data), np.float32)
    kb.data.foreach_get("co", out)
    return out.reshape(-1, 3).astype(np.float64)


def _start_and_rest(obj, s):
    """Local ``(start, rest)`` positions: start = the Basis, rest = ``rest_shape`` (or the Basis)."""
    key = obj.data.shape_keys
    start = bridge.read_positions(obj.data) if key is None else _key_positions(obj, "")
    if not s.rest_shape:
        return start, start
    if key is None or key.key_blocks.get(s.rest_shape) is None:
        raise BakeError(f"{obj.name}: rest shape key {s.rest_shape!r} not found (pick one of its shape keys or leave "
                        "Rest Shape empty for the Basis)")
    return start, _key_positions(obj, s.rest_shape)


def _frame_times(scene, frames):
    return np.array([writers.frame_time(scene, f) for f in frames], float)


def _sample_per_frame(scene, frames, fn):
    """``[fn() at frame f for f in frames]``, restoring the current frame afterwards."""
    cur, sub = scene.frame_current, scene.frame_subframe
    out = []
    try:
        for f in frames:
            scene.frame_set(f)
            out.append(fn())
    finally:
        scene.frame_set(cur, subframe=sub)
    return out


def _maybe_animated(obj) -> bool:
    """Could ``obj`` move or deform over the frame range (animation, drivers, parents, constraints, modifiers)?"""
    def animated(idb):
        ad = getattr(idb, "animation_data", None)
        return ad is not None and (ad.action is not None or len(ad.drivers) > 0 or len(ad.nla_tracks) > 0)

    o = obj
    while o is not None:
        if animated(o) or len(o.constraints):
            return True
        o = o.parent
    data = getattr(obj, "data", None)
    if data is not None and (animated(data) or (getattr(data, "shape_keys", None) is not None and animated(data.shape_keys))):
        return True
    return any(m.type not in {"COLLISION"} for m in obj.modifiers)


def _collider_objects(context, exclude):
    return [o for o in context.scene.objects if _has_collision(o) and o not in exclude and o.visible_get()]


def _read_colliders(scene, colliders, frames, friction):
    """``(ShellColliders at frame_start, collider_track or None)``; raises BakeError if topology changes."""
    if not colliders:
        return None, None

    def snapshot():
        dg = bpy.context.evaluated_depsgraph_get()
        parts = [bridge.read_mesh(o, space="WORLD", evaluated=True, depsgraph=dg) for o in colliders]
        return parts

    moving = any(_maybe_animated(o) for o in colliders) and len(frames) > 1
    if moving:
        samples = _sample_per_frame(scene, frames, snapshot)
    else:
        cur = scene.frame_current
        samples = _sample_per_frame(scene, [frames[0]], snapshot) if cur != frames[0] else [snapshot()]
    first = samples[0]
    verts, tris, thick, offset = [], [], [], 0
    for o, m in zip(colliders, first):
        if len(m.triangles) == 0:
            continue
        verts.append(m.positions)
        tris.append(m.triangles + offset)
        offset += len(m.positions)
        t = float(getattr(o.collision, "thickness_outer", 0.0)) if o.collision is not None else 0.0
        thick.append(np.full(len(m.triangles), t))
    if not tris:
        return None, None
    V, F, T = np.vstack(verts), np.vstack(tris), np.concatenate(thick)
    try:
        col = shells.ShellColliders(V, F, T, friction)
    except ValueError as exc:
        raise BakeError(f"collision objects: {exc}") from None
    track = None
    if moving:
        pos = []
        for f, parts in zip(frames, samples):
            p = [m.positions for m in parts if len(m.triangles)]
            if sum(len(x) for x in p) != len(V):
                raise BakeError(f"a collider changes its vertex count at frame {f}; colliders must keep their topology")
            pos.append(np.vstack(p))
        pos = np.asarray(pos)
        if np.abs(pos - pos[0]).max() > 0:
            track = (_frame_times(scene, frames), pos)
    return col, track


#: A Wind field whose peak pressure pushes a sheet harder than this many times its weight is reported: strengths
#: tuned for Blender's own cloth (0.3 kg per vertex by default, ~480 kg/m² on a 40 × 40 sheet of 1 m²) reach
#: hundreds to thousands of g on a real-mass sheet, while the flag sample's gusty breeze peaks at ~10 g on cotton.
WIND_WARNING_G = 50.0


def _wind_warnings(obj_name, fields, area_density):
    """Sentences for the fields ``[(name, WindField)]`` whose peak pressure ``|strength| (1 + noise)`` (N/m², face
    on) exceeds :data:`WIND_WARNING_G` times the weight per area ``area_density · 9.81`` (N/m²) of the sheet."""
    weight = float(area_density) * 9.81
    out = []
    for name, w in fields:
        peak = abs(w.strength) * (1.0 + abs(w.noise))
        if peak > WIND_WARNING_G * weight:
            out.append(f"{obj_name}: Wind field {name!r} pushes it at up to {peak / weight:.0f} g ({peak:.4g} N/m² "
                       f"face-on against its {area_density:.4g} kg/m²): a field strength here is a pressure in N/m², "
                       "and strengths tuned for Blender's cloth (0.3 kg per vertex) are far too strong; a breeze on "
                       "cloth is a few N/m²")
    return out


def _wind_fields(scene):
    """Every Wind force field of the scene as ``(object name, WindField)`` pairs (world space, at the current
    frame)."""
    out = []
    for o in scene.objects:
        fld = getattr(o, "field", None)
        if fld is None or fld.type != "WIND" or not o.visible_get():
            continue
        mw = np.array(o.matrix_world)
        d = mw[:3, :3] @ np.array([0.0, 0.0, 1.0])
        norm = np.linalg.norm(d)
        if norm == 0 or fld.strength == 0:
            continue
        # Blender's Wind blows along the field object's local Z for every shape (the shape only sets
        # where its falloff distance is measured from): a uniform direction, not radial from the empty
        w = shells.WindField(strength=float(fld.strength), direction=tuple(d / norm), location=tuple(mw[:3, 3]),
                             shape="PLANE", noise=float(fld.noise), flow=float(fld.flow),
                             seed=int(getattr(fld, "seed", 0)))
        out.append((o.name, w))
    return out


def _uv_axes(obj, mesh, uv_name, world_rest):
    """Per-triangle world direction ``(m, 3)`` of increasing u of a UV map (falls back to the object's X axis)."""
    name = uv_name or (obj.data.uv_layers.active.name if obj.data.uv_layers.active is not None else "")
    if not name or obj.data.uv_layers.get(name) is None:
        raise BakeError(f"{obj.name}: UV map {uv_name or '(active)'!r} not found; add one or pick an object axis")
    uv, _ = bridge.read_uv(obj.data, name)
    tri_uv = uv[mesh.triangle_loops]  # (m, 3, 2)
    p = world_rest[mesh.triangles]
    dp1, dp2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    du1, du2 = tri_uv[:, 1] - tri_uv[:, 0], tri_uv[:, 2] - tri_uv[:, 0]
    det = du1[:, 0] * du2[:, 1] - du2[:, 0] * du1[:, 1]
    good = np.abs(det) > 1e-14
    safe = np.where(good, det, 1.0)
    # ∂x/∂u = (dp1·dv2 − dp2·dv1)/det
    dxdu = (dp1 * du2[:, 1:2] - dp2 * du1[:, 1:2]) / safe[:, None]
    length = np.linalg.norm(dxdu, axis=1)
    good &= length > 1e-14
    fallback = np.array(obj.matrix_world)[:3, 0]
    fallback = fallback / max(np.linalg.norm(fallback), 1e-30)
    out = np.where(good[:, None], dxdu / np.where(good, length, 1.0)[:, None], fallback)
    return out


def _coincident_vertices(points, scale):
    """Indices of vertices that coincide with another (within 1e-6 of the mean edge length)."""
    from scipy.spatial import cKDTree

    pairs = cKDTree(points).query_pairs(r=1e-6 * scale, output_type="ndarray")
    return np.unique(pairs) if len(pairs) else np.zeros(0, int)


def _split_nonmanifold(faces, n):
    """Give every face beyond the first two at a non-manifold edge its own copies of that edge's vertices.

    Returns ``(faces, source (n',), n_split_edges)``: ``source`` maps each vertex
    of the new mesh to the vertex it copies (the first ``n`` map to themselves).
    """
    from ..solvers.mesh_checks import edge_face_incidence

    faces = np.array(faces, np.int64)
    source = list(range(n))
    total_split = 0
    for _ in range(4):  # a split can only remove faces from an edge; a few passes settle every edge
        edges, he_edge, counts = edge_face_incidence(faces)
        bad = np.flatnonzero(counts > 2)
        if not len(bad):
            break
        total_split += len(bad) if _ == 0 else 0
        he_face = np.repeat(np.arange(len(faces)), 3)
        for e in bad:  # few: a non-manifold edge is a modelling accident
            hes = np.flatnonzero(he_edge == e)
            for h in hes[2:]:
                f = he_face[h]
                k = h % 3  # half-edge 3f+k runs from corner k+1 to corner k+2
                for c in ((k + 1) % 3, (k + 2) % 3):
                    v = faces[f, c]
                    source.append(source[v])
                    faces[f, c] = len(source) - 1
    return faces, np.asarray(source, np.int64), total_split


class _ShellSetup:
    """Everything one object's bake needs: the solver, the vertex map and the output transform."""

    def __init__(self, obj, sim, source, n_kept, start_world, inverse, warnings):
        self.obj, self.sim, self.source, self.n_kept = obj, sim, source, n_kept
        self.start_world, self.inverse, self.warnings = start_world, inverse, warnings

    def to_local(self, x):
        """Solver positions ``(n', 3)`` world → ``(n, 3)`` local positions of the object's own vertices."""
        out = self.start_world.copy()
        out[self.source[: self.n_kept]] = x[: self.n_kept]
        return out @ self.inverse[:3, :3].T + self.inverse[:3, 3]


def build_simulation(context, obj, frames=None, exclude=()):
    """Read ``obj`` and the scene into a :class:`solvers.shells.ShellSimulation` (nothing in Blender changes).

    Returns a :class:`_ShellSetup`. Raises :class:`BakeError` with a sentence
    for the user on bad input. The benchmark calls this too, so it times the
    same set-up the operator bakes.
    """
    from ..solvers.mesh_checks import validate_triangle_mesh

    scene = context.scene
    s = obj.ddg_shell
    frames = scene_frames(scene) if frames is None else list(frames)
    warnings = []
    mesh = bridge.read_mesh(obj, space="OBJECT")
    if len(mesh.triangles) == 0:
        raise BakeError(f"{obj.name} has no faces to simulate")
    start_local, rest_local = _start_and_rest(obj, s)
    if len(start_local) != mesh.n_vertices or len(rest_local) != mesh.n_vertices:
        raise BakeError(f"{obj.name}: its shape keys do not match its vertices")
    mw = np.array(obj.matrix_world)
    if abs(np.linalg.det(mw[:3, :3])) < 1e-18:
        raise BakeError(f"{obj.name} has a zero scale; apply or fix its transform")
    start_world = bridge.to_world(start_local, mw)
    rest_world = bridge.to_world(rest_local, mw)
    for name, pts in (("", start_world), ("rest shape ", rest_world)):
        if not np.isfinite(pts).all():
            raise BakeError(f"{obj.name}: its {name}vertices have NaN or infinite coordinates")
    warn = bridge.nonuniform_scale_warning(obj)
    if warn:
        warnings.append(warn)

    faces = mesh.triangles
    n = mesh.n_vertices
    used = np.zeros(n, bool)
    used[faces.ravel()] = True
    keep = np.flatnonzero(used)
    if len(keep) < n:
        warnings.append(f"{obj.name}: {n - len(keep)} loose vertices (in no face) are not simulated and stay in place")
    remap = np.full(n, -1, np.int64)
    remap[keep] = np.arange(len(keep))
    faces = remap[faces]
    # ---- bad input: report and change nothing
    for label, pts in (("", start_world[keep]), ("rest shape: ", rest_world[keep])):
        report = validate_triangle_mesh(pts, faces, raise_on_error=False)
        if len(report.degenerate_faces) or len(report.repeated_index_faces):
            k = len(report.degenerate_faces) + len(report.repeated_index_faces)
            raise BakeError(f"{obj.name}: {label}{k} faces have zero area; merge by distance or dissolve them first")
        if len(report.duplicate_faces):
            raise BakeError(f"{obj.name}: {len(report.duplicate_faces)} faces are duplicates of other faces; delete them first")
        if len(report.misoriented_edges) and not label:
            raise BakeError(f"{obj.name}: {len(report.misoriented_edges)} edges join faces of opposite winding; "
                            "recalculate normals (Mesh › Normals › Recalculate Outside) first")
    edge_len = np.linalg.norm(start_world[mesh.edges[:, 0]] - start_world[mesh.edges[:, 1]], axis=1) if len(mesh.edges) else np.ones(1)
    dups = _coincident_vertices(start_world[keep], float(edge_len.mean()))
    if len(dups):
        raise BakeError(f"{obj.name}: {len(dups)} vertices lie on top of others (duplicate vertices); "
                        "use Mesh › Clean Up › Merge by Distance first")
    faces, source_kept, n_split = _split_nonmanifold(faces, len(keep))
    if n_split:
        warnings.append(f"{obj.name}: {n_split} non-manifold edges (more than two faces) are treated as boundaries: "
                        "the extra faces are split off there")
    source = keep[source_kept]  # sim vertex → original vertex
    x_rest = rest_world[source]
    x_start = start_world[source]

    # ---- pins
    pinned = None
    pin_track = None
    if s.pin_group:
        if obj.vertex_groups.get(s.pin_group) is None:
            raise BakeError(f"{obj.name}: pin group {s.pin_group!r} not found")
        pinned = bridge.vertex_group_weights(obj, s.pin_group)[source] > 0.5
        if not pinned.any():
            warnings.append(f"{obj.name}: pin group {s.pin_group!r} has no vertex with weight > 0.5; nothing is pinned")
            pinned = None
    if s.pin_target is not None:
        if pinned is None:
            raise BakeError(f"{obj.name}: a pin target moves the pinned vertices; set a pin group too")
        if s.pin_target == obj:
            raise BakeError(f"{obj.name}: the pin target must be another object")
        target = s.pin_target
        mats = np.asarray(_sample_per_frame(scene, frames, lambda: np.array(target.matrix_world)))
        inv0 = np.linalg.inv(mats[0])
        rel = mats @ inv0  # (F, 4, 4): motion of the target since frame_start
        p0 = x_start[pinned]
        pos = np.einsum("fij,kj->fki", rel[:, :3, :3], p0) + rel[:, None, :3, 3]
        pin_track = (_frame_times(scene, frames), pos)

    # ---- material
    mat_kwargs = dict(area_density=s.area_density, thickness=s.thickness, youngs_modulus=s.youngs_modulus,
                      poisson_ratio=s.poisson_ratio)
    material_axis = None
    if s.orthotropy != "NONE":
        E = s.youngs_modulus
        y0, y1 = s.young_0 * E, s.young_1 * E
        # Y01 = ν01·Y1 = ν10·Y0: the geometric mean keeps Y01² = ν²·Y0·Y1 < Y0·Y1 (isotropic limit ν·E)
        mat_kwargs.update(Y0=y0, Y1=y1, G01=s.shear_01 * E, Y01=s.poisson_ratio * float(np.sqrt(y0 * y1)))
        if s.orthotropy == "UV":
            axes = _uv_axes(obj, mesh, s.uv_map, rest_world)
            material_axis = axes
        else:
            src = s.axis_object or obj
            m = np.array(src.matrix_world)[:3, :3]
            a = m[:, "XYZ".index(s.axis)]
            if np.linalg.norm(a) == 0:
                raise BakeError(f"{src.name} has a zero scale along its {s.axis} axis")
            material_axis = a / np.linalg.norm(a)
    material = shells.ShellMaterial(**mat_kwargs)

    # ---- environment
    gravity = tuple(scene.gravity) if scene.use_gravity else (0.0, 0.0, 0.0)
    named_winds = _wind_fields(scene) if s.use_wind else []
    wind = tuple(w for _, w in named_winds)
    warnings.extend(_wind_warnings(obj.name, named_winds, s.area_density))
    colliders, collider_track = (None, None)
    if s.use_collisions:
        colliders, collider_track = _read_colliders(scene, _collider_objects(context, set(exclude) | {obj}), frames,
                                                    None)  # None: the colliders use the sheet's friction
    fps = scene.render.fps / scene.render.fps_base
    try:
        sim = shells.ShellSimulation(
            x_rest, faces, initial_vertices=None if s.rest_shape == "" else x_start,
            model=s.model, material=material, membrane=s.membrane, material_axis=material_axis,
            pinned=pinned, pin_track=pin_track, gravity=gravity, air_damping=s.air_damping,
            bending_damping=s.bending_damping, wind=wind, colliders=colliders, collider_track=collider_track,
            ground_height=s.ground_height if s.use_ground else None, collision_thickness=s.collision_thickness,
            friction=s.friction, self_collision=s.self_collision,
            plastic_yield_angle=s.plastic_yield_angle if s.use_plasticity else None,
            plastic_rate=s.plastic_rate if s.use_plasticity else 0.0,
            integrator=s.integrator, jacobian=s.jacobian, frame_dt=1.0 / fps, substeps=s.substeps,
            strain_limit=s.strain_limit, substep_halvings=2 if s.adaptive_substeps else 0)
    except ValueError as exc:  # ShellInputError, MeshError: a sentence for the user
        raise BakeError(f"{obj.name}: {exc}") from None
    for w in getattr(sim, "warnings", ()) or ():
        warnings.append(f"{obj.name}: {w}")
    return _ShellSetup(obj, sim, source, len(keep), start_world, np.linalg.inv(mw), warnings)


# --- baking ------------------------------------------------------------------------------


def _package():
    return __package__.rsplit(".", 1)[0]


def remove_shell_bake(obj, keep_basis: bool = False) -> int:
    """Delete this solver's ``ddg_shell_`` keys and its cache modifier from ``obj``; returns items removed.

    A ``Basis`` left alone is removed too unless ``keep_basis``; the user's keys are never touched.
    """
    removed = 0
    mod = obj.modifiers.get(CACHE_MODIFIER)
    if mod is not None:
        obj.modifiers.remove(mod)
        removed += 1
    return removed + writers.remove_shape_keys(obj, PREFIX, drop_lone_basis=not keep_basis)


class _MultiWriter:
    """Dispatch each frame's tuple of per-object positions to one writer per object."""

    def __init__(self, writers_):
        self.writers = writers_

    def write(self, frame, data):
        for w, x in zip(self.writers, data):
            w.write(frame, x)

    def finish(self):
        frames = []
        for w in self.writers:
            frames = w.finish()
        return frames

    def abort(self):
        for w in self.writers:
            if hasattr(w, "abort"):
                w.abort()


def _frames(setups, frames):
    """Yield a tuple of local positions per object for every frame after the first; NaN stops with a message."""
    for f in frames[1:]:
        out = []
        for su in setups:
            x = np.asarray(su.sim.step())
            if not np.isfinite(x).all() or np.abs(x).max() > 1e7:  # 10,000 km: blown up (and not float32-safe)
                raise FloatingPointError(f"{su.obj.name}: the simulation became unstable (NaN) at frame {f}; "
                                         "try more substeps, the Backward Euler integrator or a softer material")
            out.append(su.to_local(x))
        yield tuple(out)


class OBJECT_OT_ddg_shell_bake(BakeOperatorMixin, bpy.types.Operator):
    """Bake discrete / cubic shells (cloth, paper, hats, cans) for the selected meshes over the scene's frame range; Esc cancels and keeps the finished frames"""

    bl_idname = "object.ddg_shell_bake"
    bl_label = "Bake DDG Shell"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return active_object_poll(cls, context, {"MESH"}, "a mesh object")

    def build_job(self, context):
        scene = context.scene
        frames = scene_frames(scene)
        targets = _targets(context)
        if not targets:
            act = context.active_object
            raise BakeError(f"{act.name} has a Collision modifier, so it is a collider; enable DDG Shell on it to bake "
                            "it as a shell" if act is not None else "Select a mesh object")
        # ---- read and validate everything before changing anything
        setups = [build_simulation(context, obj, frames, exclude=targets) for obj in targets]
        for su in setups:
            for w in su.warnings:
                self.extra_reports.append(("WARNING", w))
        # ---- all input is valid: the writers remove the previous bake when their first frame arrives
        parts = []
        for su in setups:
            obj = su.obj
            mode = writers.choose_output(obj.ddg_shell.output, len(frames), len(obj.data.vertices))
            if mode == "PC2":
                w = writers.PC2CacheWriter(obj, SOLVER, len(obj.data.vertices), frames[0], package=_package(),
                                           cleanup=lambda o=obj: remove_shell_bake(o))
                if w.warning:
                    self.extra_reports.append(("WARNING", w.warning))
            else:
                w = writers.ShapeKeyWriter(obj, PREFIX, cleanup=lambda o=obj: remove_shell_bake(o, keep_basis=True))
            parts.append(w)
        initial = tuple(su.to_local(su.sim.x) for su in setups)
        label = "Shell" if len(targets) == 1 else "Shells"
        label = f"{label} {', '.join(o.name for o in targets[:3])}{'…' if len(targets) > 3 else ''}"
        # names taken now: the objects may be renamed or deleted while a modal bake runs
        named = [(su.obj.name, su.sim) for su in setups]
        return BakeJob(label, frames, initial, _frames(setups, frames), _MultiWriter(parts),
                       closing_reports=lambda: convergence_reports(named, first_frame=frames[0]))


def convergence_reports(named_sims, first_frame=None) -> list[tuple[str, str]]:
    """A report per ``(object name, simulation)`` whose implicit steps fell short of Newton's solution.

    ``stats['linear_fallback_steps']``: substeps redone by the linearly implicit step because the Newton
    solve did not converge (complete steps, but first order and damped: a warning when more than a tenth of
    the substeps, else for information); ``stats['unconverged_steps']``: substeps kept at Newton's last
    iterate (a warning: those frames are not the solution of the step); ``stats['strain_limited_edges']``:
    edges the strain limit pulled back (a warning above 1 % of the edges per substep on average, or above
    5 % in the worst frame, ``stats['peak_frame_strain_limited_edges']``, named as a scene frame when
    ``first_frame`` — the frame of the initial state — is given)."""
    out = []
    for name, sim in named_sims:
        stats = getattr(sim, "stats", None) or {}
        steps = int(stats.get("steps", 0))
        bad, redone = int(stats.get("unconverged_steps", 0)), int(stats.get("linear_fallback_steps", 0))
        integrator = sim.integrator  # the one that ran, not the panel's current setting
        title = integrator.replace("_", " ").title()
        calm = not getattr(sim, "wind", ()) and not stats.get("contacts_in_solve", 0)
        exact = ("Jacobian › Exact (full Newton: cloth hanging in still air converges in a few iterations)"
                 if getattr(sim, "jacobian", "EXACT") == "CONSTANT" and calm else None)
        if redone:
            # measured (40 × 40 cotton flag in wind, Newmark at 2 substeps): 45 of 46 substeps redone, 67 ms per
            # frame against 25–32 ms with Integrator › Linearly Implicit, which takes every substep that way
            tries = ["more substeps", "a softer material"] + ([exact] if exact else [])
            out.append(("WARNING" if redone > 0.1 * steps else "INFO",
                        f"{name}: {redone} of {steps} substeps were redone by the linearly implicit step (first "
                        f"order, damped) where Newton did not converge ({title}); Integrator › Linearly Implicit "
                        f"takes every substep that way, faster — or, for more of the {title} motion, try "
                        + ", ".join(tries[:-1]) + " or " + tries[-1]))
        if bad:
            if integrator == "LINEARLY_IMPLICIT":
                hint = "more substeps"
            else:
                tries = ["Integrator › Linearly Implicit (one linear solve per substep, made for stiff cloth)",
                         "more substeps", "a softer material"]
                if exact:
                    # measured (cotton, pinned along one edge, Newmark at 2 substeps, 24 steps): hanging in still air
                    # 16 × 16, the constant Jacobian 27 Newton iterations per step and 3 unconverged, the exact
                    # one 3 and none, 2.4× faster; in a gusty wind it does not pay (12 × 12: 1.7× slower, 2 → 1
                    # unconverged; 30 × 30: 4.4× slower, 22 → 5), nor in contact (a cotton drape, 11 vs 9 of 32)
                    tries.append(exact)
                hint = ", ".join(tries[:-1]) + ", or " + tries[-1]
            out.append(("WARNING", f"{name}: {bad} of {steps} substeps stopped before Newton converged "
                                   f"({title}); those frames may be inaccurate — try {hint}"))
        halved = int(stats.get("halved_substeps", 0))
        if halved:
            out.append(("INFO", f"{name}: {halved} substeps were taken again as two of half the length (Adaptive "
                                f"Substeps: a landing or a gust too fast for them)"))
        limited = int(stats.get("strain_limited_edges", 0))
        faces = getattr(sim, "faces", None)
        if limited and steps and faces is not None:
            # measured (cotton draped on a sphere, Linearly Implicit, 48 frames): 80 × 80 vertices at 2 substeps,
            # 3 % of the edges per substep pulled back and a 99th-percentile strain of 10 % at the end; at 4
            # substeps 0.27 % and 1.6 %; 40 × 40 at 2: 0.43 % and 1.9 %; the benchmark's flags 0.19–0.28 %
            n_edges = len(geometry.unique_edges(np.asarray(faces))[0])
            per_substep = limited / steps
            frames_done = max(1, int(stats.get("frames", 1)))
            peak = int(stats.get("peak_frame_strain_limited_edges", 0)) / max(1, steps // frames_done)  # per substep
            if per_substep > 0.01 * n_edges:
                out.append(("WARNING", f"{name}: on average {per_substep:.3g} of its {n_edges} edges per substep came "
                                       f"out of the linear step stretched or shrunk beyond the strain limit "
                                       f"({sim.strain_limit:g}) and were pulled back: the substeps are long for "
                                       f"this mesh (fine cloth in contact) — try more substeps"))
            elif peak > 0.05 * n_edges:
                # measured (40 × 40 cotton sheet dropped on a sphere, Linearly Implicit, 2 substeps): its landing frame
                # pulls back 565 of its 4,641 edges per substep (12 %; under 1 % on average over the bake); static
                # friction then holds the stretch (99th-percentile strain 5–9 % for the next 10 frames) and its
                # lowest point stays 0.13–0.17 m above that of 4 or 8 substeps (3 % in that frame at 4, and 0.8 %
                # strain two frames later)
                k = int(stats.get("peak_strain_limited_frame", -1))
                where = f"frame {first_frame + 1 + k}" if first_frame is not None and k >= 0 else "one frame"
                out.append(("WARNING", f"{name}: in {where} the strain limit ({sim.strain_limit:g}) pulled back "
                                       f"{peak:.3g} of its {n_edges} edges per substep (a landing or a gust too fast "
                                       f"for the substeps: where friction holds it, the cloth keeps that stretch) — "
                                       f"try more substeps"))
    return out


class OBJECT_OT_ddg_shell_clear(bpy.types.Operator):
    """Delete the baked shell (its ddg_shell_ shape keys or its DDG Cache shell modifier); your own shape keys stay"""

    bl_idname = "object.ddg_shell_clear"
    bl_label = "Clear DDG Shell Bake"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return active_object_poll(cls, context, {"MESH"}, "a mesh object")

    def execute(self, context):
        objs = [o for o in context.selected_objects if o.type == "MESH"]
        if context.active_object not in objs:
            objs.insert(0, context.active_object)
        n = sum(remove_shell_bake(o) for o in objs)
        self.report({"INFO"}, f"removed {n} baked items" if n else "nothing was baked")
        return {"FINISHED"}


class DDG_PT_shell_physics(DDGPhysicsPanel, bpy.types.Panel):
    bl_label = "DDG Shell"
    settings = "ddg_shell"

    def draw_header_preset(self, context):
        self.layout.menu("DDG_MT_shell_presets", text="", icon="PRESET")

    def draw(self, context):
        obj = context.object
        s = obj.ddg_shell
        layout = self.layout
        layout.use_property_split = True
        layout.active = s.enabled
        row = layout.row(align=True)
        row.menu("DDG_MT_shell_presets", text=bpy.types.DDG_MT_shell_presets.bl_label)
        row.operator("object.ddg_shell_preset_add", text="", icon="ADD")
        row.operator("object.ddg_shell_preset_add", text="", icon="REMOVE").remove_active = True
        col = layout.column()
        col.prop(s, "model")
        col.prop(s, "membrane")
        col.separator()
        col.prop(s, "material")
        col.prop(s, "area_density")
        col.prop(s, "thickness")
        col.prop(s, "youngs_modulus")
        col.prop(s, "poisson_ratio")
        key = obj.data.shape_keys
        if key is not None:
            col.prop_search(s, "rest_shape", key, "key_blocks")
        else:
            col.prop(s, "rest_shape")
        col.separator()
        col.prop_search(s, "pin_group", obj, "vertex_groups")
        sub = col.column()
        sub.active = bool(s.pin_group)
        sub.prop(s, "pin_target")

        box = layout.box()
        box.label(text="Collisions", icon="MOD_PHYSICS")
        c = box.column()
        c.prop(s, "use_collisions")
        c.prop(s, "use_ground")
        sub = c.column()
        sub.active = s.use_ground
        sub.prop(s, "ground_height")
        c.prop(s, "collision_thickness")
        c.prop(s, "friction")
        c.prop(s, "self_collision")

        box = layout.box()
        box.label(text="Forces and Damping", icon="FORCE_WIND")
        c = box.column()
        c.prop(s, "use_wind")
        c.prop(s, "air_damping")
        c.prop(s, "bending_damping")

        box = layout.box()
        box.label(text="Plasticity", icon="MOD_SIMPLEDEFORM")
        c = box.column()
        c.prop(s, "use_plasticity")
        sub = c.column()
        sub.active = s.use_plasticity
        sub.prop(s, "plastic_yield_angle")
        sub.prop(s, "plastic_rate")

        box = layout.box()
        box.label(text="Orthotropy", icon="ORIENTATION_GLOBAL")
        c = box.column()
        c.prop(s, "orthotropy")
        if s.orthotropy == "UV":
            c.prop_search(s, "uv_map", obj.data, "uv_layers")
        elif s.orthotropy == "OBJECT":
            c.prop(s, "axis_object")
            c.prop(s, "axis")
        if s.orthotropy != "NONE":
            c.prop(s, "young_0")
            c.prop(s, "young_1")
            c.prop(s, "shear_01")

        col = layout.column()
        col.prop(s, "integrator")
        if s.integrator in ("NEWMARK", "BACKWARD_EULER") and (s.use_ground or (
                s.use_collisions and any(m.type == "COLLISION" for o in context.scene.objects if o is not obj
                                         for m in o.modifiers))):
            # measured: cotton draped on a sphere, 1,600 vertices, 2.4 s vs 0.10 s per frame
            col.label(text="In contact, Linearly Implicit bakes far faster", icon="INFO")
        if s.integrator != "LINEARLY_IMPLICIT":
            col.prop(s, "jacobian")
        if default_backend() != "CHOLMOD":  # cvxopt not shipped here, or its wheel needs a newer macOS
            col.label(text="Sparse solver: SuperLU (no CHOLMOD here), bakes are slower", icon="INFO")
        col.prop(s, "substeps")
        col.prop(s, "strain_limit")
        if s.integrator == "LINEARLY_IMPLICIT":
            sub = col.column()
            sub.active = s.strain_limit > 0
            sub.prop(s, "adaptive_substeps")
        col.prop(s, "output")
        col.label(text=f"Frames {context.scene.frame_start}–{context.scene.frame_end} (scene range)")
        row = layout.row(align=True)
        row.operator("object.ddg_shell_bake", icon="PHYSICS")
        row.operator("object.ddg_shell_clear", text="", icon="TRASH")


CLASSES = (DDG_PG_shell, OBJECT_OT_ddg_shell_bake, OBJECT_OT_ddg_shell_clear, DDG_PT_shell_physics)


def register():
    bpy.types.Object.ddg_shell = PointerProperty(type=DDG_PG_shell)
    register_bake(BakeEntry("shells", "DDG Shell", "object.ddg_shell_bake",
                            lambda obj: obj.type == "MESH" and obj.ddg_shell.enabled))


def unregister():
    unregister_bake("shells")
    if hasattr(bpy.types.Object, "ddg_shell"):
        del bpy.types.Object.ddg_shell
