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

``ddg_rod.attached_object`` welds a mesh to the first spline's start or end as
a rigid body (ch. 6 §8; mass from a density or given, centre and inertia from
the closed mesh or a box/sphere of its bounds). The solver integrates it and
the bake keys its location and rotation in a new action ``<body>_ddg_rod_body``
(the body's own action is kept aside and put back, with its transform, by
``object.ddg_rod_clear``). ``twist_turns_start`` turns the start clamp on its
own schedule; ``use_point_radius`` varies the section with the spline points'
radius (stiffness ∝ r⁴, mass and stretch stiffness ∝ r², contact radius ∝ r).
``pull_distance`` moves the end clamp along the rod's first → last chord (ramped or keyframed);
``contact_iterations`` sets the contact projection's passes (knots pulled tight need ~16);
``rest_shape = 'OBJECT'`` takes the stress-free shape from ``rest_object``'s splines (the drawn curve
is the starting state).
"""

from __future__ import annotations

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty

from ..ddg_addon import bridge, writers
from ..ddg_addon.panels import DDGPhysicsPanel
from ..ddg_addon.polls import active_object_poll
from ..ddg_addon.bake import BakeError, BakeJob, BakeOperatorMixin, scene_frames
from ..ddg_addon.registry import BakeEntry, register_bake, unregister_bake
from ..solvers.rods import (MeshColliders, RodModel, RodSimulation, RodTopology, resample_polyline, resample_values,
                            rod_stiffness, section_properties)
from ..solvers.rods.rigid import RigidBody, box_inertia, mesh_mass_properties, sphere_inertia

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
    rest_shape: EnumProperty(name="Rest Shape", default="DRAWN", items=[
        ("DRAWN", "Drawn", "The curve as drawn is the start; its stress-free shape is straight or as drawn (Naturally Straight)"),
        ("OBJECT", "Curve Object", "Another curve's splines are the stress-free shape (e.g. a helix for a rod drawn "
                                   "straight: a tendril that coils up); this curve is the starting state"),
    ], description="Where the rod's stress-free (rest) shape comes from")
    rest_object: PointerProperty(name="Rest Curve", type=bpy.types.Object,
                                 poll=lambda self, obj: obj.type == "CURVE",
                                 description=("Curve whose splines (one per spline of this curve, same order and cyclic "
                                              "flags, about the same length) give the rest shape, resampled to Vertices"))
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
    twist_turns_start: FloatProperty(name="Start Twist Turns", default=0.0, soft_min=-50.0, soft_max=50.0,
                                     description=("Turns the start clamp rotates about its edge, in addition to Twist Turns "
                                                  "when only the start is clamped; with both ends clamped the start follows "
                                                  "this value and the end follows Twist Turns. Ramped over the frame range, "
                                                  "or keyframe it (turns, 1 = 360°)"))
    pull_distance: FloatProperty(name="Pull", default=0.0, soft_min=-2.0, soft_max=2.0, unit="LENGTH", subtype="DISTANCE",
                                 description=("Distance in metres the end clamp moves away from the start (along the "
                                              "line from the rod's first to its last point; negative: towards it), "
                                              "ramped linearly over the frame range, or keyframe this value. Needs Clamp "
                                              "End; an inextensible rod must have the slack (e.g. pull a knot tight)"))
    use_point_radius: BoolProperty(name="Radius per Point", default=False,
                                   description=("Vary the cross-section along the rod with the spline points' Radius "
                                                "(× Bevel Depth when Radius from Bevel is on, else × Radius): stiffness, "
                                                "mass and collision radius follow it"))
    attached_object: PointerProperty(name="Attached Body", type=bpy.types.Object,
                                     poll=lambda self, obj: obj.type == "MESH",
                                     description=("A mesh welded to a rod end as a rigid body (e.g. the bob of a spring): the "
                                                  "solver moves it and keys its location and rotation; the rod end should "
                                                  "touch it. Attaches to the first spline"))
    attach_end: EnumProperty(name="Attach To", default="END", items=[
        ("END", "End", "Weld the body to the last edge of the first spline"),
        ("START", "Start", "Weld the body to the first edge of the first spline"),
    ], description="Which rod end carries the attached body (that end must not be clamped)")
    body_mass_mode: EnumProperty(name="Body Mass", default="DENSITY", items=[
        ("DENSITY", "Density", "Mass = density × the body's volume"),
        ("MASS", "Mass", "Give the body's mass directly"),
    ], description="How the attached body's mass is given")
    body_density: FloatProperty(name="Body Density", default=7850.0, min=1e-3, soft_max=20000.0,
                                description="Density of the attached body in kg/m³ (steel 7850, wood 600)")
    body_mass: FloatProperty(name="Body Mass", default=0.5, min=1e-6, soft_max=100.0, unit="MASS",
                             description="Mass of the attached body in kg")
    body_inertia: EnumProperty(name="Inertia From", default="MESH", items=[
        ("MESH", "Mesh", "Mass, centre and inertia tensor of the closed mesh (uniform density)"),
        ("BOX", "Box", "A solid box of the object's bounding box"),
        ("SPHERE", "Sphere", "A solid ball of the bounding box's mean radius"),
    ], description="How the attached body's centre of mass and moment of inertia are computed")
    body_drag: FloatProperty(name="Body Drag", default=0.0, min=0.0, soft_max=10.0,
                             description="Viscous drag on the attached body: force −drag·v (N·s/m) and torque −drag·r²·ω with r its bounding radius")
    use_gravity: BoolProperty(name="Gravity", default=True, description="Apply the scene's gravity (m/s²)")
    use_collision_objects: BoolProperty(name="Collision Objects", default=True,
                                        description="Bounce off meshes with a Collision modifier (animated ones follow their animation, sampled per frame; the gap is the rod radius plus the collider's outer thickness, m)")
    self_collision: BoolProperty(name="Collisions", default=False,
                                 description="Rods of this bake collide with themselves and each other (frictionless capsules of the rod radius)")
    contact_iterations: IntProperty(name="Contact Passes", default=4, min=1, soft_max=32, max=200,
                                    description=("Jacobi passes of the collision projection per contact round (two rounds "
                                                 "per substep, count). More passes keep tight contact (knots pulled tight, "
                                                 "plectonemes) from letting strands slip through each other, at a cost "
                                                 "proportional to the passes; 4 suffices for loose contact, knots need ~16"))
    inextensible: BoolProperty(name="Inextensible", default=True,
                               description="Edges keep their length exactly (fast projection); off: stretching with stiffness E·A")
    substeps: IntProperty(name="Substeps", default=10, min=1, max=1000,
                          description="Time steps per frame (count); more for stiff or fast rods")
    integrator: EnumProperty(name="Integrator", default="IMPLICIT", items=[
        ("IMPLICIT", "Implicit", "Linearly implicit Euler: stable at large steps, slightly damped"),
        ("SYMPLECTIC", "Symplectic", "Symplectic Euler (explicit): energy-faithful but needs small steps for stiff rods"),
    ], description="Time integrator of the centerline")
    implicit_stiffness: EnumProperty(name="Implicit Stiffness", default="AUTO", items=[
        ("AUTO", "Auto", "Current State with an attached body (a spring with a weight keeps its twisting motion), "
                         "else Straight"),
        ("STRAIGHT", "Straight", "Constant straight-rod stencil: factorised once, cheapest; damps the rigid rotation of "
                                 "curved rods (a helical spring turning about its axis)"),
        ("CURRENT", "Current State", "Gauss–Newton stiffness about the current shape, refactorised every step: curved "
                                     "rods and springs move without that damping (slower per step)"),
    ], description="Stiffness used by the implicit integrator's step")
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


def _attach_rest_shapes(obj, rods, settings):
    """Set ``rod.rest_shape`` of ``obj``'s rods from ``settings.rest_object`` (Rest Shape: Curve Object).

    Raises :class:`BakeError` when the rest curve is missing, has fewer splines, other cyclic flags, or a
    spline whose length differs from the drawn one by more than 5 % (an inextensible rod keeps the rest lengths).
    """
    rest_obj = settings.rest_object
    if rest_obj is None:
        raise BakeError(f"{obj.name}: Rest Shape is a curve object but no Rest Curve is set")
    if rest_obj is obj:
        raise BakeError(f"{obj.name}: the Rest Curve must be another curve (the drawn one is the starting state)")
    shapes = _read_splines(rest_obj, settings.vertex_count)
    if len(shapes) < len(rods):
        raise BakeError(f"{obj.name}: its Rest Curve {rest_obj.name} has {len(shapes)} splines for {len(rods)} rods")
    for rod, (pts, closed, _) in zip(rods, shapes):
        if closed != rod.closed:
            raise BakeError(f"{obj.name}: spline {rod.index} is {'cyclic' if rod.closed else 'open'} but its rest "
                            f"spline in {rest_obj.name} is not")
        try:
            shape = resample_polyline(pts, settings.vertex_count, closed)
        except ValueError as exc:
            raise BakeError(f"{rest_obj.name}: spline {rod.index}: {exc}") from None

        def length(p):
            q = np.vstack([p, p[:1]]) if closed else p
            return float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum())

        drawn, rest = length(rod.rest), length(shape)
        if abs(rest - drawn) > 0.05 * drawn:
            raise BakeError(f"{obj.name}: spline {rod.index} is {drawn:.3f} m long but its rest shape in {rest_obj.name} "
                            f"is {rest:.3f} m; draw them within 5 % of each other")
        rod.rest_shape = shape


def _collision_objects(context, exclude):
    return [o for o in context.scene.objects
            if o.type == "MESH" and o not in exclude and any(m.type == "COLLISION" for m in o.modifiers)]


def _collision_meshes(context, exclude):
    """``(MeshColliders, objects)`` for every mesh with a Collision modifier (world space, evaluated), or ``(None, [])``."""
    verts, tris, thick, objs = [], [], [], []
    offset = 0
    for o in _collision_objects(context, exclude):
        mesh = bridge.read_mesh(o, space="WORLD", evaluated=True)
        if len(mesh.triangles) == 0:
            continue
        verts.append(mesh.positions)
        tris.append(mesh.triangles + offset)
        offset += len(mesh.positions)
        t = getattr(o.collision, "thickness_outer", 0.0) if o.collision is not None else 0.0
        thick.append(np.full(len(mesh.triangles), float(t)))
        objs.append(o)
    if not tris:
        return None, []
    try:
        return MeshColliders(np.vstack(verts), np.vstack(tris), np.concatenate(thick)), objs
    except ValueError as exc:
        raise BakeError(f"collision objects: {exc}") from None


def _is_animated(obj):
    while obj is not None:
        ad = obj.animation_data
        if ad is not None and (ad.action is not None or len(ad.drivers) or len(ad.nla_tracks)):
            return True
        obj = obj.parent
    return False


def _collider_frames(context, objects, frames):
    """World vertices ``(F, V, 3)`` of the (animated) collider objects at every frame, evaluated; the scene's
    current frame is restored. Raises :class:`BakeError` when a collider's vertex count changes."""
    scene = context.scene
    current = scene.frame_current
    out = []
    try:
        for f in frames:
            scene.frame_set(int(f))
            dg = context.evaluated_depsgraph_get()
            out.append(np.vstack([bridge.read_mesh(o, space="WORLD", evaluated=True, depsgraph=dg).positions for o in objects]))
            if len(out[-1]) != len(out[0]):
                raise BakeError(f"a collision object changes its vertex count at frame {f}; animated colliders must keep their topology")
    finally:
        scene.frame_set(current)
    return np.array(out)


def _twist_turns_per_frame(obj, frames, prop="twist_turns"):
    """Clamp rotation in turns at each frame: the keyframed ``ddg_rod.<prop>`` if animated, else a linear ramp."""
    fcurves = writers._key_fcurves(obj)  # generic: the F-curves of any ID's action (slotted actions included)
    fc = fcurves.find(f"ddg_rod.{prop}") if fcurves is not None else None
    if fc is not None:
        return np.array([fc.evaluate(f) for f in frames], float)
    f0, f1 = frames[0], frames[-1]
    ramp = np.zeros(len(frames)) if f1 == f0 else (np.asarray(frames, float) - f0) / (f1 - f0)
    return getattr(obj.ddg_rod, prop) * ramp


def _point_radii(obj):
    """Per-spline control-point radii: list of ``(radii (k,), aligned)``; ``aligned`` when they match the
    points :func:`_read_splines` returns (POLY splines); otherwise they are spread uniformly along the spline."""
    if obj.type == "CURVES":
        attr = obj.data.attributes.get("radius")
        n_pts = len(obj.data.points)
        r = np.ones(n_pts, np.float32)
        if attr is not None and attr.domain == "POINT" and len(attr.data) == n_pts:
            attr.data.foreach_get("value", r)
        offsets = np.empty(len(obj.data.curves) + 1, np.int32)
        obj.data.curve_offset_data.foreach_get("value", offsets)
        return [(r[offsets[i]:offsets[i + 1]].astype(float), True) for i in range(len(offsets) - 1)]
    out = []
    for sp in obj.data.splines:
        pts = sp.points if sp.type in {"POLY", "NURBS"} else sp.bezier_points
        r = np.empty(len(pts), np.float32)
        pts.foreach_get("radius", r)
        out.append((r.astype(float), sp.type == "POLY"))
    return out


def _vertex_radius_scale(rest, closed, radii, aligned, source_points):
    """Per-vertex radius factors ``(len(rest),)`` resampled like the positions."""
    if aligned and len(radii) == len(source_points):
        return resample_values(source_points, radii, len(rest), closed)
    k = len(radii)
    if k == 1:
        return np.full(len(rest), radii[0])
    q = np.vstack([rest, rest[:1]]) if closed else rest
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    s = s[: len(rest)] / s[-1]
    knots = np.linspace(0.0, 1.0, k + 1 if closed else k)
    vals = np.concatenate([radii, radii[:1]]) if closed else radii
    return np.interp(s, knots, vals)


BODY_REST_PROP = "ddg_rod_body_rest"  # on the body object: its world matrix before the bake
BODY_PREV_ACTION_PROP = "ddg_rod_body_prev_action"
BODY_ACTION_PROP = "ddg_rod_body_of"  # on the action the bake creates: the body's name
BODY_LINK_PROP = "ddg_rod_body"  # on the curve: the name of the body it animated


def _body_from_object(obj, body, s, rod_index, rest_end):
    """A :class:`RigidBody` for the mesh ``body`` welded to rod ``rod_index`` (settings ``s`` of curve ``obj``)."""
    if body.type != "MESH":
        raise BakeError(f"{obj.name}: the attached body {body.name} is not a mesh")
    mesh = bridge.read_mesh(body, space="WORLD", evaluated=True)
    if len(mesh.triangles) == 0:
        raise BakeError(f"{obj.name}: the attached body {body.name} has no faces")
    if not np.isfinite(mesh.positions).all():
        raise BakeError(f"{obj.name}: the attached body {body.name} has NaN coordinates")
    mw = np.array(body.matrix_world)
    if s.body_inertia == "MESH":
        try:
            m_unit, center, inertia_unit = mesh_mass_properties(mesh.positions, mesh.triangles, 1.0)
        except ValueError as exc:
            raise BakeError(f"{obj.name}: attached body {body.name}: {exc}; use Inertia From Box or Sphere") from None
        volume = m_unit
    else:
        local = bridge.read_mesh(body, space="OBJECT", evaluated=True).positions
        lo, hi = local.min(axis=0), local.max(axis=0)
        scale = np.linalg.norm(mw[:3, :3], axis=0)
        size = (hi - lo) * scale
        if np.any(size <= 0):
            raise BakeError(f"{obj.name}: the attached body {body.name} is flat (zero size along an axis)")
        center = bridge.to_world(((lo + hi) / 2)[None], mw)[0]
        rot = mw[:3, :3] / scale
        if s.body_inertia == "BOX":
            volume = float(np.prod(size))
            inertia_unit = rot @ box_inertia(volume, size) @ rot.T
        else:
            radius = float(np.mean(size)) / 2
            volume = 4.0 / 3.0 * np.pi * radius**3
            inertia_unit = sphere_inertia(volume, radius)
    mass = s.body_density * volume if s.body_mass_mode == "DENSITY" else s.body_mass
    if not (np.isfinite(mass) and mass > 0):
        raise BakeError(f"{obj.name}: the attached body {body.name} has no mass (zero volume?)")
    inertia = inertia_unit * (mass / volume)
    reach = float(np.linalg.norm(mesh.positions - center, axis=1).max())
    if np.linalg.norm(rest_end - center) > 10 * max(reach, 1e-9):
        raise BakeError(f"{obj.name}: the attached body {body.name} is far from the rod's {s.attach_end.lower()}; "
                        "move it to the end of the curve")
    return RigidBody(rod_index, "start" if s.attach_end == "START" else "end", mass=mass, inertia=inertia,
                     center=center, drag=s.body_drag, angular_drag=s.body_drag * reach**2)


def _remove_body_animation(body) -> int:
    """Remove the animation a rod bake wrote on ``body`` and put it back where it was; returns 1 if there was one."""
    if body is None or BODY_REST_PROP not in body:
        return 0
    import mathutils

    ad = body.animation_data
    act = ad.action if ad is not None else None
    if act is not None and act.get(BODY_ACTION_PROP) == body.name:
        ad.action = None
        bpy.data.actions.remove(act)
    prev = body.get(BODY_PREV_ACTION_PROP)
    if prev and ad is not None and bpy.data.actions.get(prev) is not None:
        ad.action = bpy.data.actions[prev]
    rest = np.array(body[BODY_REST_PROP], float).reshape(4, 4)
    body.matrix_world = mathutils.Matrix(rest.tolist())
    for k in (BODY_REST_PROP, BODY_PREV_ACTION_PROP):
        if k in body:
            del body[k]
    return 1


def _write_body_animation(body, frames, matrices):
    """Key ``body``'s location and rotation at ``frames`` from world matrices ``(F, 4, 4)`` in a new action
    (the user's action is kept and put back by ``object.ddg_rod_clear``)."""
    import mathutils

    _remove_body_animation(body)
    body[BODY_REST_PROP] = [float(v) for v in np.array(body.matrix_world).ravel()]
    ad = body.animation_data or body.animation_data_create()
    if ad.action is not None:
        body[BODY_PREV_ACTION_PROP] = ad.action.name
        ad.action = None
    action = bpy.data.actions.new(f"{body.name}_ddg_rod_body")
    action[BODY_ACTION_PROP] = body.name
    ad.action = action
    if body.parent is not None:
        to_basis = (np.array(body.parent.matrix_world) @ np.array(body.matrix_parent_inverse))
        to_basis = np.linalg.inv(to_basis)
    else:
        to_basis = np.eye(4)
    mode = body.rotation_mode
    locs, rots = [], []
    prev_q, prev_e = None, None
    for M in matrices:
        loc, q, _ = mathutils.Matrix((to_basis @ M).tolist()).decompose()
        if prev_q is not None and q.dot(prev_q) < 0:
            q.negate()
        prev_q = q.copy()
        locs.append(tuple(loc))
        if mode == "QUATERNION":
            rots.append(tuple(q))
        elif mode == "AXIS_ANGLE":
            axis, angle = q.to_axis_angle()
            rots.append((angle, *axis))
        else:
            e = q.to_euler(mode, prev_e) if prev_e is not None else q.to_euler(mode)
            prev_e = e.copy()
            rots.append(tuple(e))
    rot_path = {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(mode, "rotation_euler")
    body.location = locs[0]
    setattr(body, rot_path, rots[0])
    body.keyframe_insert("location", frame=frames[0])  # creates the slot and F-curves on every version
    body.keyframe_insert(rot_path, frame=frames[0])
    fcurves = writers._key_fcurves(body)
    interp = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value
    for path, values in (("location", np.array(locs)), (rot_path, np.array(rots))):
        for i in range(values.shape[1]):
            fc = fcurves.find(path, index=i)
            fc.keyframe_points.clear()
            fc.keyframe_points.add(len(frames))
            fc.keyframe_points.foreach_set("co", np.column_stack([frames, values[:, i]]).astype(np.float32).ravel())
            fc.keyframe_points.foreach_set("interpolation", np.full(len(frames), interp, np.int32))
            fc.update()


class _Rod:
    """One spline of one object, as read for a bake."""

    def __init__(self, obj, index, rest, closed, local_points):
        self.obj, self.index, self.rest, self.closed, self.local_points = obj, index, rest, closed, local_points
        self.rest_shape = rest  # the stress-free shape: the drawn curve unless Rest Shape names another curve


class _RodWriter:
    """Dispatch each frame's ``(positions, tilt, body poses)`` of the whole batch to per-object curve shape-key
    writers, and the rigid bodies' poses to object keyframes (written when the bake finishes)."""

    def __init__(self):
        self.parts = []  # (CurveShapeKeyWriter, vertex slice, inverse world matrix or None)
        self.bodies = []  # (curve object, body object, body index, world matrix at t = 0, centre at t = 0)
        self.body_frames = []
        self.body_matrices = []

    def add(self, writer, sl, inverse):
        self.parts.append((writer, sl, inverse))

    def add_body(self, curve, body, index, matrix0, center0):
        self.bodies.append((curve, body, index, matrix0, center0))

    def write(self, frame, data):
        positions, tilt, poses = data
        for w, sl, inv in self.parts:
            p = positions[sl]
            if inv is not None:
                p = p @ inv[:3, :3].T + inv[:3, 3]
            w.write(frame, p, tilt[sl])
        if self.bodies:
            centers, rotations = poses
            mats = []
            for _, _, i, M0, c0 in self.bodies:
                T = np.eye(4)  # rigid motion: rotate about the initial centre, then move it to the new centre
                T[:3, :3] = rotations[i]
                T[:3, 3] = centers[i] - rotations[i] @ c0
                mats.append(T @ M0)
            self.body_frames.append(int(frame))
            self.body_matrices.append(mats)

    def finish(self):
        frames = []
        for w, _, _ in self.parts:
            frames = w.finish()
        if self.bodies and self.body_frames:
            for k, (curve, body, _, _, _) in enumerate(self.bodies):
                _write_body_animation(body, np.array(self.body_frames, float), np.array([m[k] for m in self.body_matrices]))
                curve[BODY_LINK_PROP] = body.name
        return frames


def _frames_generator(sim, n):
    for _ in range(n):
        x = sim.step()
        yield x, sim.vertex_angles(), sim.body_poses()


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
            radii = _point_radii(obj) if s.use_point_radius else None
            for i, (pts, closed, local) in enumerate(_read_splines(obj, s.vertex_count)):
                try:
                    rest = resample_polyline(pts, s.vertex_count, closed)
                except ValueError as exc:
                    raise BakeError(f"{obj.name}: spline {i}: {exc}") from None
                rod = _Rod(obj, i, rest, closed, local)
                rod.radius_scale = np.ones(len(rest))
                if radii is not None and i < len(radii):
                    scale = _vertex_radius_scale(rest, closed, radii[i][0], radii[i][1], pts)
                    if not (np.isfinite(scale).all() and np.all(scale > 0)):
                        raise BakeError(f"{obj.name}: spline {i} has a point radius of zero; Radius per Point needs positive radii")
                    rod.radius_scale = scale
                rods.append(rod)
            if s.rest_shape == "OBJECT":
                _attach_rest_shapes(obj, [r for r in rods if r.obj is obj], s)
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

        # per-edge section scale (radius per point): I, J ∝ r⁴, A ∝ r² at a fixed section shape
        edge_scale = np.concatenate([0.5 * (r.radius_scale + np.roll(r.radius_scale, -1)) if r.closed
                                     else 0.5 * (r.radius_scale[1:] + r.radius_scale[:-1]) for r in rods])
        varying = not np.allclose(edge_scale, 1.0)

        def per(key, power=0):
            base = np.array([params[r.obj.name][key] for r in rods])
            if not varying or power == 0:
                return base
            return base[topo.edge_rod] * (edge_scale**power).reshape((-1,) + (1,) * (base.ndim - 1))

        inextensible = lead.inextensible
        twist = per("twist_stiffness")
        if varying:  # joints take the mean of their two edges' r⁴
            s4 = edge_scale**4
            twist = twist[topo.joint_rod] * 0.5 * (s4[topo.joint_prev_edge] + s4[topo.joint_next_edge])
        model = RodModel(topo, np.vstack([r.rest_shape for r in rods]), bending_stiffness=per("bending_stiffness", 4),
                         twist_stiffness=twist, linear_density=per("linear_density", 2),
                         stretch_stiffness=None if inextensible else per("stretch_stiffness", 2),
                         naturally_straight=np.array([r.obj.ddg_rod.naturally_straight and r.obj.ddg_rod.rest_shape == "DRAWN"
                                                      for r in rods]))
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
        per_object_start = {obj.name: _twist_turns_per_frame(obj, frames, "twist_turns_start") for obj in targets}
        angle = 2 * np.pi * np.array([per_object[r.obj.name] for r in rods])  # (R, F) clamp rotation, rad
        angle_start = 2 * np.pi * np.array([per_object_start[r.obj.name] for r in rods])  # (R, F)
        # the end clamp follows twist_turns; the start clamp twist_turns_start, plus twist_turns when it is the only clamp
        start_angle = np.where(clamp_start[:, None], angle_start + np.where(clamp_end[:, None], 0.0, angle), 0.0)
        end_angle = np.where(clamp_end[:, None], angle, 0.0)

        def twist_schedule(t):
            if len(times) == 1:
                return start_angle[:, 0], end_angle[:, 0]
            # linear in time between frames, all rods at once
            i = int(np.clip(np.searchsorted(times, t), 1, len(times) - 1))
            w = float(np.clip((t - times[i - 1]) / (times[i] - times[i - 1]), 0.0, 1.0))
            return ((1.0 - w) * start_angle[:, i - 1] + w * start_angle[:, i],
                    (1.0 - w) * end_angle[:, i - 1] + w * end_angle[:, i])

        # the end clamp's pull: along the rest rod's first → last point, keyframed or ramped like the twist
        pull = np.array([_twist_turns_per_frame(r.obj, frames, "pull_distance") for r in rods])  # (R, F) m
        pull = np.where(clamp_end[:, None], pull, 0.0)
        translation_schedule = None
        if np.any(pull != 0.0):
            chord = np.array([r.rest[-1] - r.rest[0] for r in rods])
            chord_len = np.linalg.norm(chord, axis=1)
            if np.any((chord_len < 1e-9) & np.any(pull != 0.0, axis=1)):
                raise BakeError("Pull needs a rod whose ends are apart (the first and last point coincide)")
            pull_dir = chord / np.maximum(chord_len, 1e-300)[:, None]  # (R, 3)

            def translation_schedule(t):
                if len(times) == 1:
                    d = pull[:, 0]
                else:
                    i = int(np.clip(np.searchsorted(times, t), 1, len(times) - 1))
                    w = float(np.clip((t - times[i - 1]) / (times[i] - times[i - 1]), 0.0, 1.0))
                    d = (1.0 - w) * pull[:, i - 1] + w * pull[:, i]
                return np.zeros((len(rods), 3)), d[:, None] * pull_dir

        gravity = np.array(scene.gravity) if scene.use_gravity else np.zeros(3)
        use_g = np.array([r.obj.ddg_rod.use_gravity for r in rods])
        if not use_g.all() and use_g.any():
            self.extra_reports.append(("WARNING", "gravity is on for some rods and off for others; using the active curve's setting"))
        if not lead.use_gravity:
            gravity = np.zeros(3)
        drag = np.array([r.obj.ddg_rod.damping for r in rods])
        ring_twist = np.array([2 * np.pi * r.obj.ddg_rod.twist_turns if r.closed else 0.0 for r in rods])
        # rigid bodies welded to the first spline's end (§8)
        bodies, body_links = [], []
        for obj in targets:
            s = obj.ddg_rod
            body = s.attached_object
            if body is None:
                continue
            if body in targets:
                raise BakeError(f"{obj.name}: the attached body {body.name} is itself a rod")
            k = next(i for i, r in enumerate(rods) if r.obj is obj)
            if rods[k].closed:
                raise BakeError(f"{obj.name}: its first spline is cyclic (a ring has no end to attach {body.name} to)")
            at_end = s.attach_end == "END"
            if (at_end and clamp_end[k]) or (not at_end and clamp_start[k]):
                raise BakeError(f"{obj.name}: the {s.attach_end.lower()} is clamped; unclamp it to attach {body.name}")
            if any(b is body for _, b in body_links):
                raise BakeError(f"{body.name} is attached to two rods; a body attaches to one rod end")
            bodies.append(_body_from_object(obj, body, s, k, rods[k].rest[-1 if at_end else 0]))
            body_links.append((obj, body))
            if len([r for r in rods if r.obj is obj]) > 1:
                self.extra_reports.append(("INFO", f"{obj.name}: {body.name} is attached to the first spline only"))
        vertex_radius = np.concatenate([params[r.obj.name]["radius"] * r.radius_scale for r in rods])
        edge_radius = per("radius")[topo.edge_rod] * edge_scale
        colliders, collider_objs, collider_schedule = None, [], None
        if lead.use_collision_objects:
            colliders, collider_objs = _collision_meshes(context, set(targets) | {b for _, b in body_links})
        if colliders is not None and any(_is_animated(o) for o in collider_objs) and len(frames) > 1:
            # animated colliders: sample their evaluated vertices per frame, linear in time in between
            per_frame = _collider_frames(context, collider_objs, frames)

            def collider_schedule(t):
                i = int(np.clip(np.searchsorted(times, t), 1, len(times) - 1))
                w = float(np.clip((t - times[i - 1]) / (times[i] - times[i - 1]), 0.0, 1.0))
                return (1.0 - w) * per_frame[i - 1] + w * per_frame[i]

            colliders.update(per_frame[0])
        try:
            sim = RodSimulation(model, np.vstack([r.rest for r in rods]), clamp_start=clamp_start, clamp_end=clamp_end,
                                twist_schedule=twist_schedule,
                                translation_schedule=translation_schedule,
                                colliders=colliders, collider_radius=vertex_radius,
                                ring_twist=ring_twist,
                                contact_radius=edge_radius if lead.self_collision else None,
                                contact_iterations=lead.contact_iterations,
                                gravity=gravity, drag=drag, dt=dt, substeps=substeps,
                                integrator="implicit" if lead.integrator == "IMPLICIT" else "symplectic",
                                implicit_stiffness=("current" if lead.implicit_stiffness == "CURRENT"
                                                    or (lead.implicit_stiffness == "AUTO" and bodies) else "straight"),
                                projection="shake" if lead.energy_preserving else "fast",
                                bodies=bodies or None, collider_schedule=collider_schedule)
        except ValueError as exc:
            raise BakeError(str(exc)) from None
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
        for i, (obj, body) in enumerate(body_links):
            writer.add_body(obj, body, i, np.array(body.matrix_world), bodies[i].center.copy())
        label = "Elastic Rods" if len(targets) > 1 else f"Elastic Rod {targets[0].name}"
        return BakeJob(label, frames, (sim.x.copy(), sim.vertex_angles(), sim.body_poses()),
                       _frames_generator(sim, len(frames) - 1), writer)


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
    body_name = obj.get(BODY_LINK_PROP)
    if body_name:
        removed += _remove_body_animation(bpy.data.objects.get(body_name))
        del obj[BODY_LINK_PROP]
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


class DDG_PT_rod_physics(DDGPhysicsPanel, bpy.types.Panel):
    bl_label = "DDG Rod"
    settings = "ddg_rod"
    object_types = ROD_TYPES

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
        col.prop(s, "rest_shape")
        if s.rest_shape == "OBJECT":
            col.prop(s, "rest_object")
        else:
            col.prop(s, "naturally_straight")
        col.prop(s, "inextensible")
        col.prop(s, "damping")
        col.separator()
        col.prop(s, "clamp_start")
        col.prop(s, "clamp_end")
        col.prop(s, "twist_turns")
        col.prop(s, "twist_turns_start")
        if s.clamp_end:
            col.prop(s, "pull_distance")
        col.prop(s, "use_point_radius")
        col.separator()
        col.prop(s, "attached_object")
        if s.attached_object is not None:
            col.prop(s, "attach_end")
            col.prop(s, "body_mass_mode")
            col.prop(s, "body_density" if s.body_mass_mode == "DENSITY" else "body_mass")
            col.prop(s, "body_inertia")
            col.prop(s, "body_drag")
        col.separator()
        col.prop(s, "use_gravity")
        col.prop(s, "self_collision")
        if s.self_collision:
            col.prop(s, "contact_iterations")
        col.prop(s, "use_collision_objects")
        col.separator()
        col.prop(s, "substeps")
        col.prop(s, "integrator")
        if s.integrator == "IMPLICIT":
            col.prop(s, "implicit_stiffness")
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
