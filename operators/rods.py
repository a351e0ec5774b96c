"""Discrete elastic rods on Blender curves: settings, bake and clear operators, Physics panel (ch. 6).

Every spline of a Curve object is one rod, resampled uniformly in arc length
to ``vertex_count`` vertices; all selected rod curves bake together in one
vectorised solver state. Frames go to curve shape keys ``ddg_rod_<frame>``
(positions, and tilt = the material frame angle θ so a bevelled ribbon shows
the twist):

* on the object itself when every spline is POLY with exactly
  ``vertex_count`` points (the curve's own points are the rod);
* otherwise on a POLY curve ``<name>_ddg_rod`` that the bake creates (or
  refills) in world coordinates, with the original's bevel and materials; the
  original (Bézier handles, NURBS weights and all) is never edited, only
  hidden while the baked copy exists. ``object.ddg_rod_clear`` deletes the
  keys or the copy and shows the original again.

Curves (hair) objects are rods too, one per strand; they have no shape keys,
so they always bake onto a POLY curve ``<name>_ddg_rod`` (one spline per
strand, bevelled with the rod radius), the hair object itself hidden.
"""

from __future__ import annotations

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty

from ..ddg_addon import bridge, writers
from ..ddg_addon.polls import active_object_poll
from ..ddg_addon.bake import BakeError, BakeJob, BakeOperatorMixin, scene_frames
from ..ddg_addon.registry import BakeEntry, register_bake, unregister_bake
from ..solvers.rods import (MeshColliders, RodModel, RodSimulation, RodTopology, resample_polyline, rod_stiffness,
                            section_properties)

PREFIX = "ddg_rod_"
COPY_SUFFIX = "_ddg_rod"
SOURCE_PROP = "ddg_rod_source"  # custom property on the baked copy: the name of the curve it came from


class DDG_PG_rod(bpy.types.PropertyGroup):
    """Discrete elastic rod settings of one Curve object (Properties › Physics › DDG Rod).

    The defaults describe a soft rope: 5 mm radius, rubber-like E = 1 MPa,
    ρ = 1000 kg/m³, clamped at its first point.
    """

    enabled: BoolProperty(name="Elastic Rod", default=False,
                          description="Include this curve in DDG bakes (Bake All, command-line --bake-all)")
    vertex_count: IntProperty(name="Vertices", default=32, min=3, soft_max=400, max=10000,
                              description="Rod vertices per spline: the spline is resampled uniformly in arc length (count)")
    radius: FloatProperty(name="Radius", default=0.005, min=1e-6, soft_max=0.1, precision=4, unit="LENGTH",
                          subtype="DISTANCE", description="Cross-section radius (half width) in metres")
    use_bevel_radius: BoolProperty(name="Radius from Bevel", default=False,
                                   description="Use the curve's Bevel Depth (times the object scale) as the radius when it is set")
    cross_section: EnumProperty(name="Cross-Section", default="CIRCLE", items=[
        ("CIRCLE", "Circle", "Round rope, hair, wire: isotropic bending"),
        ("ELLIPSE", "Ellipse", "Elliptic section, semi-axes radius and aspect × radius"),
        ("RIBBON", "Ribbon", "Flat strip, width 2 × radius and thickness 2 × radius × aspect"),
    ], description="Shape of the cross-section; ellipses and ribbons bend more easily across their thin side")
    aspect: FloatProperty(name="Aspect", default=0.25, min=0.01, max=1.0,
                          description="Thickness over width of an ellipse or ribbon section (dimensionless)")
    orientation: FloatProperty(name="Orientation", default=0.0, subtype="ANGLE", unit="ROTATION",
                               description="Angle of the section's wide axis from the rod's natural (Bishop) normal, radians")
    density: FloatProperty(name="Density", default=1000.0, min=1e-3, soft_max=20000.0,
                           description="Mass density ρ of the material in kg/m³ (water 1000, steel 7850)")
    stiffness_mode: EnumProperty(name="Stiffness", default="MATERIAL", items=[
        ("MATERIAL", "Material", "Bending and twist stiffness from Young's and shear modulus and the section"),
        ("DIRECT", "Direct", "Give the bending stiffness α = EI and twist stiffness β = GJ directly"),
    ], description="How the rod's stiffness is specified")
    youngs_modulus: FloatProperty(name="Young's Modulus", default=1.0e6, min=1.0, soft_max=3e11,
                                  description="Young's modulus E in Pa (soft rubber 1e6, nylon 3e9, steel 2e11)")
    shear_modulus: FloatProperty(name="Shear Modulus", default=1.0e6 / 3.0, min=1e-3, soft_max=1e11,
                                 description="Shear modulus G in Pa (E/3 for rubber, E/2.6 for metals)")
    bending_stiffness: FloatProperty(name="Bending Stiffness α", default=4.9e-4, min=1e-12, soft_max=10.0, precision=6,
                                     description="Bending stiffness α = E·I in N·m² (Direct mode)")
    twist_stiffness: FloatProperty(name="Twist Stiffness β", default=3.3e-4, min=0.0, soft_max=10.0, precision=6,
                                   description="Twist stiffness β = G·J in N·m² (Direct mode)")
    naturally_straight: BoolProperty(name="Naturally Straight", default=True,
                                     description="The rod is straight when relaxed (rope, hair); off: the curve as drawn is its stress-free shape (springs, curls)")
    damping: FloatProperty(name="Air Drag", default=0.02, min=0.0, soft_max=10.0, precision=3,
                           description="Viscous drag per unit length γ in N·s/m²: a force −γ·v on each metre of rod")
    clamp_start: BoolProperty(name="Clamp Start", default=True,
                              description="Hold the first edge of each spline in place, material frame included")
    clamp_end: BoolProperty(name="Clamp End", default=False,
                            description="Hold the last edge of each spline in place, material frame included")
    twist_turns: FloatProperty(name="Twist Turns", default=0.0, soft_min=-50.0, soft_max=50.0,
                               description=("Turns the end clamp (the start clamp when only the start is clamped) rotates "
                                            "about its edge; ramped linearly over the frame range, or keyframe this value "
                                            "to twist on your own schedule. Cyclic splines: the twist closed into the "
                                            "ring from the first frame (turns, 1 = 360°)"))
    use_gravity: BoolProperty(name="Gravity", default=True, description="Apply the scene's gravity (m/s²)")
    use_collision_objects: BoolProperty(name="Collision Objects", default=True,
                                        description="Bounce off meshes with a Collision modifier (their shape at the first frame; the gap is the rod radius plus the collider's outer thickness, m)")
    self_collision: BoolProperty(name="Collisions", default=False,
                                 description="Rods of this bake collide with themselves and each other (frictionless capsules of the rod radius)")
    inextensible: BoolProperty(name="Inextensible", default=True,
                               description="Edges keep their length exactly (fast projection); off: stretching with stiffness E·A")
    substeps: IntProperty(name="Substeps", default=10, min=1, max=1000,
                          description="Time steps per frame (count); more for stiff or fast rods")
    integrator: EnumProperty(name="Integrator", default="IMPLICIT", items=[
        ("IMPLICIT", "Implicit", "Linearly implicit Euler: stable at large steps, slightly damped"),
        ("SYMPLECTIC", "Symplectic", "Symplectic Euler (explicit): energy-faithful but needs small steps for stiff rods"),
    ], description="Time integrator of the centerline")
    energy_preserving: BoolProperty(name="Energy-Preserving Constraints", default=False,
                                    description="Project constraints along the previous step's edges (SHAKE): conserves energy and momenta; off: fast projection, a little numerical damping")


ROD_TYPES = {"CURVE", "CURVES"}


def _targets(context):
    """The curves to bake: every selected Curve / Curves object and the active one (Bake All passes one at a time)."""
    objs = [o for o in context.selected_objects if o.type in ROD_TYPES]
    act = context.active_object
    if act is not None and act.type in ROD_TYPES and act not in objs:
        objs.insert(0, act)
    return objs


def _copy_of(obj):
    """The baked POLY copy of ``obj`` (created by an earlier bake), or None."""
    cand = bpy.data.objects.get(obj.name + COPY_SUFFIX)
    if cand is not None and cand.type == "CURVE" and cand.get(SOURCE_PROP) == obj.name:
        return cand
    return None


def _read_splines(obj, count):
    """World-space polylines of the object's splines: list of ``(points, closed, poly_points_or_None)``.

    ``poly_points`` are the spline's own points when it is POLY (for baking on
    the object). Raises :class:`BakeError` with the spline that is unusable.
    """
    if obj.type == "CURVES":
        return _read_hair(obj, count)
    curve = obj.data
    splines = list(curve.splines)
    if not splines:
        raise BakeError(f"{obj.name} has no splines to simulate")
    need_eval = any(sp.type != "POLY" for sp in splines)
    for i, sp in enumerate(splines):
        k = len(sp.points) if sp.type in {"POLY", "NURBS"} else len(sp.bezier_points)
        need = 3 if sp.use_cyclic_u else 2
        if k < need:
            raise BakeError(f"{obj.name}: spline {i} has {k} point{'s' if k != 1 else ''}; a "
                            f"{'cyclic ' if sp.use_cyclic_u else ''}rod needs at least {need}")
        if sp.use_cyclic_u and count < 3:
            raise BakeError(f"{obj.name}: a cyclic rod needs at least 3 vertices")
    mw = np.array(obj.matrix_world)
    out = []
    if need_eval:
        chains = bridge.read_curve_polylines(obj, space="WORLD")
        if len(chains) != len(splines):
            raise BakeError(f"{obj.name}: could not evaluate its {len(splines)} splines (got {len(chains)} polylines); "
                            "check for degenerate splines")
        for sp, (pts, closed) in zip(splines, chains):
            out.append((pts, bool(sp.use_cyclic_u), None))
    else:
        for sp in splines:
            co = np.empty(4 * len(sp.points), np.float32)
            sp.points.foreach_get("co", co)
            local = co.reshape(-1, 4)[:, :3].astype(float)
            out.append((bridge.to_world(local, mw), bool(sp.use_cyclic_u), local))
    return out


def _read_hair(obj, count):
    """World-space strands of a Curves (hair) object, as :func:`_read_splines` returns them."""
    data = obj.data
    n_pts, n_curves = len(data.points), len(data.curves)
    if n_curves == 0:
        raise BakeError(f"{obj.name} has no hair strands to simulate")
    pos = np.empty(3 * n_pts, np.float32)
    data.position_data.foreach_get("vector", pos)
    offsets = np.empty(n_curves + 1, np.int32)
    data.curve_offset_data.foreach_get("value", offsets)
    cyclic = np.zeros(n_curves, bool)
    attr = data.attributes.get("cyclic")
    if attr is not None and attr.domain == "CURVE" and len(attr.data) == n_curves:
        attr.data.foreach_get("value", cyclic)
    sizes = np.diff(offsets)
    bad = np.flatnonzero(sizes < np.where(cyclic, 3, 2))
    if len(bad):
        i = int(bad[0])
        raise BakeError(f"{obj.name}: strand {i} has {int(sizes[i])} point{'s' if sizes[i] != 1 else ''}; a rod needs at least {3 if cyclic[i] else 2}")
    world = bridge.to_world(pos.reshape(-1, 3).astype(float), np.array(obj.matrix_world))
    return [(world[offsets[i]:offsets[i + 1]], bool(cyclic[i]), None) for i in range(n_curves)]


def _collision_meshes(context, exclude):
    """One :class:`MeshColliders` for every mesh with a Collision modifier (world space, evaluated), or None."""
    verts, tris, thick = [], [], []
    offset = 0
    for o in context.scene.objects:
        if o.type != "MESH" or o in exclude or not any(m.type == "COLLISION" for m in o.modifiers):
            continue
        mesh = bridge.read_mesh(o, space="WORLD", evaluated=True)
        if len(mesh.triangles) == 0:
            continue
        verts.append(mesh.positions)
        tris.append(mesh.triangles + offset)
        offset += len(mesh.positions)
        t = getattr(o.collision, "thickness_outer", 0.0) if o.collision is not None else 0.0
        thick.append(np.full(len(mesh.triangles), float(t)))
    if not tris:
        return None
    return MeshColliders(np.vstack(verts), np.vstack(tris), np.concatenate(thick))


def _twist_turns_per_frame(obj, frames):
    """Clamp rotation in turns at each frame: the keyframed ``ddg_rod.twist_turns`` if animated, else a linear ramp."""
    fcurves = writers._key_fcurves(obj)  # generic: the F-curves of any ID's action (slotted actions included)
    fc = fcurves.find("ddg_rod.twist_turns") if fcurves is not None else None
    if fc is not None:
        return np.array([fc.evaluate(f) for f in frames], float)
    f0, f1 = frames[0], frames[-1]
    ramp = np.zeros(len(frames)) if f1 == f0 else (np.asarray(frames, float) - f0) / (f1 - f0)
    return obj.ddg_rod.twist_turns * ramp


class _Rod:
    """One spline of one object, as read for a bake."""

    def __init__(self, obj, index, rest, closed, local_points):
        self.obj, self.index, self.rest, self.closed, self.local_points = obj, index, rest, closed, local_points


class _RodWriter:
    """Dispatch each frame's ``(positions, tilt)`` of the whole batch to per-object curve shape-key writers."""

    def __init__(self):
        self.parts = []  # (CurveShapeKeyWriter, vertex slice, inverse world matrix or None)

    def add(self, writer, sl, inverse):
        self.parts.append((writer, sl, inverse))

    def write(self, frame, data):
        positions, tilt = data
        for w, sl, inv in self.parts:
            p = positions[sl]
            if inv is not None:
                p = p @ inv[:3, :3].T + inv[:3, 3]
            w.write(frame, p, tilt[sl])

    def finish(self):
        frames = []
        for w, _, _ in self.parts:
            frames = w.finish()
        return frames


def _frames_generator(sim, n):
    for _ in range(n):
        x = sim.step()
        yield x, sim.vertex_angles()


class OBJECT_OT_ddg_rod_bake(BakeOperatorMixin, bpy.types.Operator):
    """Bake discrete elastic rods (bending and twist) for the selected curves over the scene's frame range; Esc cancels and keeps the finished frames"""

    bl_idname = "object.ddg_rod_bake"
    bl_label = "Bake Elastic Rods"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return active_object_poll(cls, context, ROD_TYPES, "a curve or hair (Curves) object")

    def build_job(self, context):
        scene = context.scene
        frames = scene_frames(scene)
        targets = _targets(context)
        lead = context.active_object.ddg_rod if context.active_object in targets else targets[0].ddg_rod
        # ---- read and validate everything before changing anything
        rods, per_rod = [], []
        for obj in targets:
            s = obj.ddg_rod
            for i, (pts, closed, local) in enumerate(_read_splines(obj, s.vertex_count)):
                try:
                    rest = resample_polyline(pts, s.vertex_count, closed)
                except ValueError as exc:
                    raise BakeError(f"{obj.name}: spline {i}: {exc}") from None
                rods.append(_Rod(obj, i, rest, closed, local))
            radius = s.radius
            if s.use_bevel_radius and obj.type == "CURVE" and obj.data.bevel_depth > 0:
                radius = obj.data.bevel_depth * float(np.mean(np.abs(np.array(obj.matrix_world.to_scale()))))
            if s.stiffness_mode == "MATERIAL":
                p = rod_stiffness(youngs_modulus=s.youngs_modulus, shear_modulus=s.shear_modulus, density=s.density,
                                  radius=radius, shape=s.cross_section, aspect=s.aspect, orientation=s.orientation)
            else:  # α = E·I₁ of the stiffer axis is given: the section fixes the anisotropy and E·A
                p = rod_stiffness(youngs_modulus=1.0, shear_modulus=1.0, density=s.density, radius=radius,
                                  shape=s.cross_section, aspect=s.aspect, orientation=s.orientation)
                implied_E = s.bending_stiffness / section_properties(s.cross_section, radius, s.aspect)["I1"]
                p["bending_stiffness"] = implied_E * p["bending_stiffness"]
                p["stretch_stiffness"] = implied_E * p["stretch_stiffness"]
                p["twist_stiffness"] = s.twist_stiffness
            p["radius"] = radius
            per_rod.append((obj, p))
            if s.clamp_start and s.clamp_end and any(r.closed for r in rods if r.obj is obj):
                self.extra_reports.append(("WARNING", f"{obj.name}: cyclic splines are rings and are not clamped"))
        params = {o.name: p for o, p in per_rod}
        counts = [len(r.rest) for r in rods]
        closed = [r.closed for r in rods]
        topo = RodTopology.from_counts(counts, closed)

        def per(key):
            return np.array([params[r.obj.name][key] for r in rods])

        inextensible = lead.inextensible
        model = RodModel(topo, np.vstack([r.rest for r in rods]), bending_stiffness=per("bending_stiffness"),
                         twist_stiffness=per("twist_stiffness"), linear_density=per("linear_density"),
                         stretch_stiffness=None if inextensible else per("stretch_stiffness"),
                         naturally_straight=np.array([r.obj.ddg_rod.naturally_straight for r in rods]))
        # rings are stress-free as drawn: their rest closing twist is natural twist, spread uniformly
        ring_natural = np.where(topo.closed, model.rest_closing_angle, 0.0)
        lbar = model.rest_joint_lengths
        model.natural_twist = ring_natural[topo.joint_rod] * lbar / topo.sum_per_rod(lbar, "joint")[topo.joint_rod]
        clamp_start = np.array([r.obj.ddg_rod.clamp_start and not r.closed for r in rods])
        clamp_end = np.array([r.obj.ddg_rod.clamp_end and not r.closed for r in rods])
        fps = scene.render.fps / scene.render.fps_base
        substeps = lead.substeps
        dt = 1.0 / (fps * substeps)
        times = np.array([writers.frame_time(scene, f) for f in frames])
        per_object = {obj.name: _twist_turns_per_frame(obj, frames) for obj in targets}
        angle = 2 * np.pi * np.array([per_object[r.obj.name] for r in rods])  # (R, F) clamp rotation, rad
        at_end = clamp_end
        at_start = clamp_start & ~clamp_end

        def twist_schedule(t):
            if len(times) == 1:
                a = angle[:, 0]
            else:  # linear in time between frames, all rods at once
                i = int(np.clip(np.searchsorted(times, t), 1, len(times) - 1))
                w = float(np.clip((t - times[i - 1]) / (times[i] - times[i - 1]), 0.0, 1.0))
                a = (1.0 - w) * angle[:, i - 1] + w * angle[:, i]
            return np.where(at_start, a, 0.0), np.where(at_end, a, 0.0)

        gravity = np.array(scene.gravity) if scene.use_gravity else np.zeros(3)
        use_g = np.array([r.obj.ddg_rod.use_gravity for r in rods])
        if not use_g.all() and use_g.any():
            self.extra_reports.append(("WARNING", "gravity is on for some rods and off for others; using the active curve's setting"))
        if not lead.use_gravity:
            gravity = np.zeros(3)
        drag = np.array([r.obj.ddg_rod.damping for r in rods])
        ring_twist = np.array([2 * np.pi * r.obj.ddg_rod.twist_turns if r.closed else 0.0 for r in rods])
        colliders = _collision_meshes(context, set(targets)) if lead.use_collision_objects else None
        sim = RodSimulation(model, clamp_start=clamp_start, clamp_end=clamp_end, twist_schedule=twist_schedule,
                            colliders=colliders, collider_radius=per("radius"),
                            ring_twist=ring_twist,
                            contact_radius=per("radius") if lead.self_collision else None,
                            gravity=gravity, drag=drag, dt=dt, substeps=substeps,
                            integrator="implicit" if lead.integrator == "IMPLICIT" else "symplectic",
                            projection="shake" if lead.energy_preserving else "fast")
        # ---- all input is valid: now write
        writer = _RodWriter()
        offset = 0
        for obj in targets:
            mine = [r for r in rods if r.obj is obj]
            n = sum(len(r.rest) for r in mine)
            sl = slice(offset, offset + n)
            offset += n
            s = obj.ddg_rod
            on_self = obj.type == "CURVE" and all(r.local_points is not None and len(r.local_points) == s.vertex_count
                                                  for r in mine)
            if on_self:
                _remove_copy(obj)
                inv = np.array(obj.matrix_world.inverted())
                writer.add(writers.CurveShapeKeyWriter(obj, PREFIX), sl, inv)
            else:
                out = _make_copy(obj, [(r.rest, r.closed) for r in mine], params[obj.name]["radius"])
                writer.add(writers.CurveShapeKeyWriter(out, PREFIX), sl, None)
                why = "a hair object" if obj.type == "CURVES" else f"not a POLY curve with {s.vertex_count} points per spline"
                self.extra_reports.append(("INFO", f"{obj.name} is {why}: baked onto {out.name} (the original is hidden, unchanged)"))
        label = "Elastic Rods" if len(targets) > 1 else f"Elastic Rod {targets[0].name}"
        return BakeJob(label, frames, (sim.x.copy(), sim.vertex_angles()), _frames_generator(sim, len(frames) - 1), writer)


def _make_copy(obj, polylines, radius):
    """Create or refill ``<name>_ddg_rod``: a POLY curve in world space with the original's look."""
    existing = _copy_of(obj)
    if existing is not None:
        writers.remove_shape_keys(existing, PREFIX)
        key = existing.data.shape_keys
        if key is not None:
            for kb in list(key.key_blocks)[::-1]:
                existing.shape_key_remove(kb)
    collection = obj.users_collection[0] if obj.users_collection else bpy.context.scene.collection
    out = writers.write_curve_object(obj.name + COPY_SUFFIX, polylines, collection=collection, existing=existing)
    out[SOURCE_PROP] = obj.name
    src, dst = obj.data, out.data
    dst.dimensions = "3D"
    dst.twist_mode = "MINIMUM"
    if obj.type == "CURVE":
        for attr in ("bevel_mode", "bevel_depth", "bevel_resolution", "extrude", "offset", "use_fill_caps", "fill_mode",
                     "resolution_u", "render_resolution_u"):
            try:
                setattr(dst, attr, getattr(src, attr))
            except (AttributeError, TypeError, ValueError):
                pass
        if src.bevel_mode == "OBJECT":
            dst.bevel_object = src.bevel_object
        if src.bevel_depth > 0:  # bevel depth is in the original's local units; the copy is in world units
            dst.bevel_depth = src.bevel_depth * float(np.mean(np.abs(np.array(obj.matrix_world.to_scale()))))
    else:  # hair strands: a round tube of the rod radius
        dst.bevel_mode = "ROUND"
        dst.bevel_depth = radius
        dst.bevel_resolution = 1
    dst.materials.clear()
    for m in src.materials:
        dst.materials.append(m)
    out.matrix_world = ((1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1))
    obj.hide_viewport = True
    obj.hide_render = True
    return out


def _remove_copy(obj) -> int:
    copy = _copy_of(obj)
    if copy is None:
        return 0
    data = copy.data
    bpy.data.objects.remove(copy)
    if data.users == 0:
        bpy.data.curves.remove(data)
    obj.hide_viewport = False
    obj.hide_render = False
    return 1


def remove_rod_bake(obj) -> int:
    """Delete this solver's keys on ``obj`` and its baked copy; returns items removed."""
    removed = 0
    if obj.type == "CURVE":
        removed = writers.remove_shape_keys(obj, PREFIX, drop_lone_basis=True)
    removed += _remove_copy(obj)
    return removed


class OBJECT_OT_ddg_rod_clear(bpy.types.Operator):
    """Delete the baked elastic rod (its ddg_rod_ shape keys, or the baked copy) and show the original curve again; other shape keys stay"""

    bl_idname = "object.ddg_rod_clear"
    bl_label = "Clear Elastic Rod Bake"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return active_object_poll(cls, context, ROD_TYPES, "a curve or hair (Curves) object", modes=None)

    def execute(self, context):
        obj = context.active_object
        source = obj.get(SOURCE_PROP)
        if source and bpy.data.objects.get(source) is not None:
            obj = bpy.data.objects[source]  # the user picked the baked copy
        n = remove_rod_bake(obj)
        self.report({"INFO"}, f"removed {n} baked items" if n else "nothing was baked")
        return {"FINISHED"}


class DDG_PT_rod_physics(bpy.types.Panel):
    bl_label = "DDG Rod"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "physics"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        return context.object is not None and context.object.type in ROD_TYPES

    def draw_header(self, context):
        self.layout.prop(context.object.ddg_rod, "enabled", text="")

    def draw(self, context):
        s = context.object.ddg_rod
        layout = self.layout
        layout.use_property_split = True
        layout.active = s.enabled
        col = layout.column()
        col.prop(s, "vertex_count")
        col.prop(s, "radius")
        col.prop(s, "use_bevel_radius")
        col.prop(s, "cross_section")
        if s.cross_section != "CIRCLE":
            col.prop(s, "aspect")
            col.prop(s, "orientation")
        col.separator()
        col.prop(s, "density")
        col.prop(s, "stiffness_mode")
        if s.stiffness_mode == "MATERIAL":
            col.prop(s, "youngs_modulus")
            col.prop(s, "shear_modulus")
        else:
            col.prop(s, "bending_stiffness")
            col.prop(s, "twist_stiffness")
        col.prop(s, "naturally_straight")
        col.prop(s, "inextensible")
        col.prop(s, "damping")
        col.separator()
        col.prop(s, "clamp_start")
        col.prop(s, "clamp_end")
        col.prop(s, "twist_turns")
        col.prop(s, "use_gravity")
        col.prop(s, "self_collision")
        col.prop(s, "use_collision_objects")
        col.separator()
        col.prop(s, "substeps")
        col.prop(s, "integrator")
        col.prop(s, "energy_preserving")
        col.label(text=f"Frames {context.scene.frame_start}–{context.scene.frame_end} (scene range)")
        row = layout.row(align=True)
        row.operator("object.ddg_rod_bake", icon="PHYSICS")
        row.operator("object.ddg_rod_clear", text="", icon="TRASH")


CLASSES = (DDG_PG_rod, OBJECT_OT_ddg_rod_bake, OBJECT_OT_ddg_rod_clear, DDG_PT_rod_physics)


def register():
    bpy.types.Object.ddg_rod = PointerProperty(type=DDG_PG_rod)
    register_bake(BakeEntry("rods", "Elastic Rods", "object.ddg_rod_bake",
                            lambda obj: obj.type in ROD_TYPES and obj.ddg_rod.enabled))


def unregister():
    unregister_bake("rods")
    if hasattr(bpy.types.Object, "ddg_rod"):
        del bpy.types.Object.ddg_rod
