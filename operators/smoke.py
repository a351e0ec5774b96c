"""Simplicial smoke in Blender: domain and emitter settings, bake and clear operators, Physics panels (ch. 9).

A closed mesh is the container (``Object.ddg_smoke``, Properties › Physics ›
DDG Smoke); mesh objects with ``Object.ddg_smoke_emitter`` enabled emit hot
smoke inside their volume. ``object.ddg_smoke_bake`` tetrahedralises the
container's inside (``solvers.fluid.tetrahedralize``, cached per domain:
re-meshed only when the container, its obstacles or the tet count change),
runs ``solvers.fluid.SmokeSimulation`` over the scene's frame range and
writes ``<domain>_ddg_smoke``: a vertex-only mesh of the tet centroids with
``density_####`` / ``temperature_####`` point attributes per absolute frame
and a Geometry Nodes volume + Principled Volume material
(:mod:`ddg_addon.smoke_output`) — it renders in Cycles with the add-on
disabled, and hot smoke glows, so it shows without lights.

Surface flows (``domain_type = 'SURFACE'``, ch. 9 §5): the domain is a
triangle surface (flat or curved), ``solvers.fluid.SurfaceFlowSimulation``
advects dye with a circulation-preserving flow started from an initial
vorticity (a float point attribute or a vertex group), and the bake writes a
copy ``<domain>_ddg_smoke`` with ``dye_####`` per frame shown by a material
(the domain is hidden while the copy exists).

``object.ddg_smoke_clear`` deletes the output object and restores the
domain's visibility. Nothing changes when a bake is refused (open container,
no emitter, bad settings).
"""

from __future__ import annotations

import re

import bpy
import numpy as np
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty, PointerProperty,
                       StringProperty)

from ..ddg_addon import bridge, smoke_output, writers
from ..ddg_addon.bake import BakeError, BakeJob, BakeOperatorMixin, scene_frames
from ..ddg_addon.panels import DDGPhysicsPanel
from ..ddg_addon.polls import active_object_poll
from ..ddg_addon.registry import BakeEntry, register_bake, unregister_bake


class DDG_PG_smoke(bpy.types.PropertyGroup):
    """Simplicial smoke domain settings of one mesh object (Properties › Physics › DDG Smoke).

    Defaults (those of ``solvers.fluid.SmokeSimulation``): a container
    filled with about 16 000 tets, inviscid air, buoyancy that lifts smoke
    10 K above ambient at ≈ 2 m/s² (β·ΔT·|g| with β = 0.02 1/K, |g| = 9.81) and
    weighs it down a little with its density (α = 0.05), no dissipation, one
    substep per frame.
    """

    enabled: BoolProperty(name="Smoke Domain", default=False,
                          description="Include this domain in DDG bakes (Bake All, command-line --bake-all)")
    domain_type: EnumProperty(name="Type", default="VOLUME", items=[
        ("VOLUME", "Volume", "The inside of this closed mesh is filled with smoke (tetrahedralised)"),
        ("SURFACE", "Surface", "A 2D flow on this triangle surface (flat or curved) that carries dye"),
    ], description="3D smoke inside a container, or a 2D flow on a surface (ch. 9 §5)")
    use_box: BoolProperty(name="Open Air (Bounding Box)", default=False,
                          description="Fill the object's bounding box instead of its shape (any mesh, need not be closed)")
    target_tets: IntProperty(name="Tets", default=16000, min=48, soft_max=200000, max=5_000_000,
                             description="Resolution: about this many tetrahedra fill the domain (count)")
    obstacles: PointerProperty(name="Obstacles", type=bpy.types.Collection,
                               description="Closed meshes in this collection are holes in the domain (smoke flows around them)")
    viscosity: FloatProperty(name="Viscosity", default=0.0, min=0.0, soft_max=0.1, precision=5,
                             description="Kinematic viscosity ν in m²/s (air 1.5e-5; 0 keeps every vortex)")
    buoyancy_density: FloatProperty(name="Density Weight α", default=0.05, min=0.0, soft_max=10.0, precision=3,
                                    description="Sinking per unit smoke density: force −α·density·g (dimensionless)")
    buoyancy_temperature: FloatProperty(name="Heat Lift β", default=0.02, min=0.0, soft_max=1.0, precision=4,
                                        description="Rising per kelvin above ambient: force −β·(T − T_ambient)·g (1/K)")
    ambient_temperature: FloatProperty(name="Ambient Temperature", default=0.0, soft_min=-300.0, soft_max=400.0,
                                       description="Temperature of the surrounding air and the initial temperature (K; only differences matter)")
    dissipation: FloatProperty(name="Dissipation", default=0.0, min=0.0, soft_max=5.0, precision=3,
                               description="Fraction of density and excess temperature lost per second (1/s)")
    substeps: IntProperty(name="Substeps", default=1, min=1, max=100,
                          description="Time steps per frame (count); more when the flow is fast (CFL)")
    # surface flows
    vorticity_source: StringProperty(name="Initial Vorticity", default="ddg_vorticity",
                                     description="Surface flow: a float point attribute, or a vertex group, with the initial vorticity per vertex")
    vorticity_scale: FloatProperty(name="Vorticity Scale", default=1.0, soft_min=-100.0, soft_max=100.0,
                                   description="Surface flow: multiplies the initial vorticity (1/s)")
    dye_attribute: StringProperty(name="Dye", default="",
                                  description="Surface flow: colour attribute with the initial dye (empty: the active colour attribute, else stripes)")
    inflow_speed: FloatProperty(name="Inflow Speed", default=0.0, min=0.0, soft_max=20.0, unit="VELOCITY",
                                description="Surface flow with open ends (ch. 9 §4.5, Fig. 7): fluid enters at this normal speed (m/s) "
                                            "through the boundary edges of the Inflow vertex group and leaves through those of the "
                                            "Outflow group; 0: closed walls. The inlet keeps feeding its initial dye")
    inflow_group: StringProperty(name="Inflow", default="ddg_inflow",
                                 description="Surface flow: vertex group of the inlet's boundary vertices (weight > 0.5)")
    outflow_group: StringProperty(name="Outflow", default="ddg_outflow",
                                  description="Surface flow: vertex group of the outlet's boundary vertices (weight > 0.5)")
    sharp_dye: BoolProperty(name="Sharp Dye", default=False,
                            description="Surface flow: advect the dye with a MacCormack correction (clamped, no new extremes): "
                                        "less smearing, about twice the dye cost")
    no_slip_obstacles: BoolProperty(name="Sticky Obstacles", default=False,
                                    description="Surface flow: holes in the surface are no-slip walls when the viscosity is above 0 "
                                                "(vortices shed from them: a von Kármán street); off: every wall slips")
    # look of the result
    smoke_color: FloatVectorProperty(name="Smoke Color", subtype="COLOR", size=3, min=0.0, max=1.0,
                                     default=(0.8, 0.8, 0.8), description="Scattering colour of the smoke")
    density_scale: FloatProperty(name="Render Density", default=5.0, min=0.0, soft_max=100.0,
                                 description="Extinction per unit smoke density in the material (1/m)")
    emission_strength: FloatProperty(name="Glow", default=4.0, min=0.0, soft_max=100.0,
                                     description="Emission of smoke at the emitters' temperature (fades with heat); lets smoke show without lights")
    voxel_factor: FloatProperty(name="Voxel Size", default=0.75, min=0.1, max=4.0,
                                description="Render voxel size relative to the sample spacing (smaller: finer, slower)")
    hide_domain: BoolProperty(name="Hide Container in Render", default=True,
                              description="While a bake exists the container renders not at all and shows as wire (it would hide the smoke)")


class DDG_PG_smoke_emitter(bpy.types.PropertyGroup):
    """Smoke emitter settings of one mesh object (Properties › Physics › DDG Smoke Emitter).

    Defaults: a hot source (10 K above ambient) adding density 1 per second
    inside its volume, at rest. Rate, temperature and velocity may be
    keyframed (a puff: rate and velocity keyed to 0 after a few frames); the
    bake follows them frame by frame.
    """

    enabled: BoolProperty(name="Smoke Emitter", default=False,
                          description="This mesh emits smoke into every DDG Smoke domain it lies in")
    rate: FloatProperty(name="Rate", default=1.0, min=0.0, soft_max=100.0,
                        description="Density added per second inside the emitter (1/s)")
    temperature: FloatProperty(name="Temperature", default=10.0, soft_min=0.0, soft_max=100.0,
                               description="Kelvin above the domain's ambient temperature held inside the emitter (K)")
    velocity: FloatVectorProperty(name="Velocity", subtype="VELOCITY", size=3, default=(0.0, 0.0, 0.0),
                                  description="Initial velocity of emitted smoke, world space, m/s")


def _domain(context):
    """The domain of a bake/clear: the active object, or the domain an output object came from."""
    obj = context.active_object
    source = obj.get(smoke_output.SOURCE_PROP) if obj is not None else None
    if source and bpy.data.objects.get(source) is not None:
        return bpy.data.objects[source]
    return obj


def _closed_triangles(obj, what):
    """World-space ``(vertices, triangles)`` of a mesh object's evaluated mesh (n-gons triangulated)."""
    mesh = bridge.read_mesh(obj, space="WORLD", evaluated=True)
    if mesh.n_vertices == 0 or len(mesh.triangles) == 0:
        raise BakeError(f"{obj.name}: the {what} mesh has no faces")
    return mesh.positions, mesh.triangles


def _emitters(context, domain):
    return [o for o in context.scene.objects
            if o.type == "MESH" and o is not domain and o.ddg_smoke_emitter.enabled]


def _tet_cache_path(domain):
    """``//ddg_cache/<domain>_tets.npz`` next to a saved .blend (the mesher's key is checked on load), else None."""
    if not bpy.data.filepath:
        return None
    folder, _ = writers.cache_directory(None)
    folder.mkdir(parents=True, exist_ok=True)
    return str(folder / f"{writers._safe(domain.name)}_tets.npz")


EMITTER_CHANNELS = ("rate", "temperature", "velocity")


def _emitter_schedule(obj, frames):
    """Per-frame emitter settings ``{'rate': (F,), 'temperature': (F,), 'velocity': (F, 3)}``, F-curves evaluated.

    Keyframed ``ddg_smoke_emitter`` values (e.g. a rate that drops to 0 after
    a puff) are followed frame by frame; others are constant.
    """
    e = obj.ddg_smoke_emitter
    n = len(frames)
    out = {"rate": np.full(n, e.rate), "temperature": np.full(n, e.temperature),
           "velocity": np.tile(np.array(e.velocity, float), (n, 1))}
    fcurves = writers._key_fcurves(obj)  # the object's action (slotted actions included)
    if fcurves is None:
        return out, False
    animated = False
    for fc in fcurves:
        if not fc.data_path.startswith("ddg_smoke_emitter."):
            continue
        channel = fc.data_path.split(".", 1)[1]
        if channel not in EMITTER_CHANNELS:
            continue
        values = np.array([fc.evaluate(f) for f in frames], float)
        if channel == "velocity":
            out["velocity"][:, fc.array_index] = values
        else:
            out[channel] = values
        animated = True
    return out, animated


def _volume_frames(sim, n, emitters=(), schedules=()):
    """Step ``sim`` ``n`` frames; before the step out of frame i, animated emitters get their frame-i settings."""
    for i in range(int(n)):
        for em, (sched, animated) in zip(emitters, schedules):
            if animated:
                em.rate = float(max(sched["rate"][i], 0.0))
                em.temperature = float(sched["temperature"][i])
                em.velocity[:] = sched["velocity"][i]
        yield sim.step()


def _initial_fields(sim, k, ambient):
    """Density/temperature at frame_start: the solver's current sample values when it exposes them, else rest air."""
    for name in ("sample_fields", "fields", "state"):
        fn = getattr(sim, name, None)
        if callable(fn):
            try:
                data = fn()
                if isinstance(data, dict) and "density" in data and "temperature" in data:
                    return {"density": np.asarray(data["density"], float).copy(),
                            "temperature": np.asarray(data["temperature"], float).copy()}
            except (TypeError, ValueError):
                pass
    return {"density": np.zeros(k), "temperature": np.full(k, float(ambient))}


class OBJECT_OT_ddg_smoke_bake(BakeOperatorMixin, bpy.types.Operator):
    """Bake simplicial smoke (or a surface flow) in the active domain over the scene's frame range; Esc cancels and keeps the finished frames"""

    bl_idname = "object.ddg_smoke_bake"
    bl_label = "Bake Simplicial Smoke"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return active_object_poll(cls, context, {"MESH"}, "a mesh object (the smoke domain)")

    def build_job(self, context):
        from ..solvers import fluid

        scene = context.scene
        frames = scene_frames(scene)
        if frames[0] < 0 or frames[-1] > smoke_output.FRAME_LIMIT:
            raise BakeError(f"smoke frames are named with 4 digits: use a frame range inside 0–{smoke_output.FRAME_LIMIT}")
        domain = _domain(context)
        if domain is None or domain.type != "MESH":
            raise BakeError("select the smoke domain (a mesh object)")
        s = domain.ddg_smoke
        existing = bpy.data.objects.get(domain.name + smoke_output.OUTPUT_SUFFIX)
        if existing is not None and smoke_output.output_object(domain) is None:
            raise BakeError(f"an object named {existing.name!r} exists and was not made by DDG Smoke; rename it")
        frame_dt = scene.render.fps_base / scene.render.fps
        if s.domain_type == "SURFACE":
            return self._surface_job(context, domain, frames, frame_dt, fluid)
        emitters = _emitters(context, domain)
        if not emitters:
            raise BakeError(f"{domain.name}: no smoke emitter — enable DDG Smoke Emitter (Physics tab) on a mesh "
                            "inside the domain")
        # ---- read and validate everything before changing anything
        if s.use_box:
            pos = bridge.read_mesh(domain, space="WORLD", evaluated=True).positions
            if len(pos) == 0:
                raise BakeError(f"{domain.name}: the domain mesh is empty")
            tetmesh = fluid.tetrahedralize_box(pos.min(axis=0), pos.max(axis=0), s.target_tets,
                                               cache_path=_tet_cache_path(domain))
        else:
            V, F = _closed_triangles(domain, "domain")
            obstacles = []
            if s.obstacles is not None:
                for o in s.obstacles.all_objects:
                    if o.type == "MESH" and o is not domain and not o.ddg_smoke_emitter.enabled:
                        obstacles.append(_closed_triangles(o, f"obstacle {o.name}"))
            try:
                tetmesh = fluid.tetrahedralize(V, F, s.target_tets, obstacles=obstacles,
                                               cache_path=_tet_cache_path(domain))
            except fluid.DomainError as exc:
                raise BakeError(f"{domain.name}: {exc}") from None
        emit, schedules = [], []
        for o in emitters:
            ev, ef = _closed_triangles(o, "emitter")
            sched, animated = _emitter_schedule(o, frames)
            emit.append(fluid.Emitter(ev, ef, rate=float(max(sched["rate"][0], 0.0)),
                                      temperature=float(sched["temperature"][0]),
                                      velocity=sched["velocity"][0].copy()))
            schedules.append((sched, animated))
        gravity = np.array(scene.gravity, float) if scene.use_gravity else np.zeros(3)
        sim = fluid.SmokeSimulation(tetmesh, emitters=emit, viscosity=s.viscosity,
                                    buoyancy_density=s.buoyancy_density, buoyancy_temperature=s.buoyancy_temperature,
                                    ambient_temperature=s.ambient_temperature, gravity=gravity,
                                    dissipation=s.dissipation, frame_dt=frame_dt, substeps=s.substeps)
        warnings = [_name_emitter(w, emitters) for w in getattr(sim, "emitter_warnings", ()) or ()]
        if len(warnings) >= len(emit):  # nothing would ever be emitted: refuse, nothing changed
            raise BakeError(f"{domain.name}: no smoke emitter inside the domain (" + "; ".join(warnings) + ")")
        for w in warnings:
            self.extra_reports.append(("WARNING", f"{domain.name}: {w}"))
            if bpy.app.background:
                print(f"DDG Smoke warning: {domain.name}: {w}", flush=True)
        rep = tetmesh.report
        cached = " (cached)" if rep.get("cached") else ""
        fallbacks = rep.get("barycentric_dual_vertices")
        self.extra_reports.append(("INFO", f"{domain.name}: {len(tetmesh.tets)} tets{cached}"
                                   + (f", {fallbacks} barycentric dual vertices" if fallbacks else "")))
        points = np.asarray(sim.sample_points(), float)
        excess = max(float(sc["temperature"].max()) for sc, _ in schedules)  # kelvin above ambient
        writer = smoke_output.SmokeVolumeWriter(
            domain, points, ambient_temperature=s.ambient_temperature,
            heat_scale=1.0 / excess if excess > 1e-9 else 0.0,
            material={"color": tuple(s.smoke_color), "density_scale": s.density_scale,
                      "emission_strength": s.emission_strength},
            hide_domain=s.hide_domain, voxel_factor=s.voxel_factor)
        initial = _initial_fields(sim, len(points), s.ambient_temperature)
        return BakeJob(f"Smoke {domain.name}", frames, initial,
                       _volume_frames(sim, len(frames) - 1, emit, schedules), writer)

    def _surface_job(self, context, domain, frames, frame_dt, fluid):
        s = domain.ddg_smoke
        mesh = bridge.read_mesh(domain, space="WORLD")
        if mesh.n_vertices == 0 or len(mesh.triangles) == 0:
            raise BakeError(f"{domain.name}: the surface has no faces")
        inflow = _surface_inflow(domain, s)
        if inflow and not _has_vorticity_source(domain, s):
            vorticity = np.zeros(mesh.n_vertices)  # a channel flow may start irrotational
        else:
            vorticity = _surface_vorticity(domain, s)
        dye = _surface_dye(domain, mesh)
        flow = getattr(fluid, "SurfaceFlowSimulation", None)
        if flow is None:  # not re-exported by the package (yet)
            from ..solvers.fluid.surface import SurfaceFlowSimulation as flow
        sim = flow(mesh.positions, mesh.triangles, viscosity=s.viscosity, frame_dt=frame_dt,
                                          substeps=s.substeps, initial_vorticity=vorticity, dye=dye,
                                          boundary="NO_SLIP_HOLES" if s.no_slip_obstacles else "FREE_SLIP",
                                          dye_advection="maccormack" if s.sharp_dye else "linear", **inflow)
        writer = smoke_output.SurfaceDyeWriter(domain, mesh.positions, (mesh.polygon_sizes, mesh.loop_vertices))
        self.extra_reports.append(("INFO", f"{domain.name}: surface flow on {len(mesh.triangles)} triangles"))
        return BakeJob(f"Surface Flow {domain.name}", frames, dye.copy(), sim.iter_frames(len(frames) - 1), writer)


def _name_emitter(warning, emitters):
    """The solver's "emitter 2 is outside …" with the emitter object's name instead of its index."""
    m = re.match(r"emitter (\d+)", warning)
    if m and int(m.group(1)) < len(emitters):
        return f"emitter {emitters[int(m.group(1))].name!r}" + warning[m.end():]
    return warning


def _has_vorticity_source(domain, s):
    name = s.vorticity_source.strip()
    return bool(name) and (domain.data.attributes.get(name) is not None or domain.vertex_groups.get(name) is not None)


def _surface_inflow(domain, s):
    """Keyword arguments of an open-ended surface flow (inlet/outlet vertex groups and speed); ``{}`` when closed."""
    if s.inflow_speed <= 0:
        return {}
    masks = []
    for label, name in (("Inflow", s.inflow_group.strip()), ("Outflow", s.outflow_group.strip())):
        if not name or domain.vertex_groups.get(name) is None:
            raise BakeError(f"{domain.name}: Inflow Speed is set but the {label} vertex group {name!r} does not exist "
                            "(assign the boundary vertices of the inlet and of the outlet)")
        masks.append(bridge.vertex_group_weights(domain, name) > 0.5)
    # wall shear layers push |∇u| up without rotating cores: RK4 sub-steps of up to 1 rad (measured at Re 200:
    # the same Strouhal number, 0.235, and probe rms, 0.41, as with 0.25 rad, in 2/3 of the time)
    return {"inflow_vertices": masks[0], "outflow_vertices": masks[1], "inflow_speed": float(s.inflow_speed),
            "max_rotation": 1.0}


def _surface_vorticity(domain, s):
    """``(n,)`` initial vorticity: the float point attribute or vertex group ``vorticity_source`` × scale."""
    name = s.vorticity_source.strip()
    n = len(domain.data.vertices)
    attr = domain.data.attributes.get(name) if name else None
    if attr is not None:
        if attr.data_type != "FLOAT" or attr.domain != "POINT":
            raise BakeError(f"{domain.name}: attribute {name!r} must be a float point attribute (it is "
                            f"{attr.data_type.lower()} on {attr.domain.lower()})")
        values = np.empty(n, np.float32)
        attr.data.foreach_get("value", values)
        out = values.astype(float)
    elif name and domain.vertex_groups.get(name) is not None:
        out = bridge.vertex_group_weights(domain, name)
    else:
        raise BakeError(f"{domain.name}: no initial vorticity — add a float point attribute or vertex group "
                        f"named {name or 'ddg_vorticity'!r} (Initial Vorticity in the DDG Smoke panel)")
    out = s.vorticity_scale * out
    if not np.all(np.isfinite(out)):
        raise BakeError(f"{domain.name}: the initial vorticity has NaN or infinite values")
    return out


def _surface_dye(domain, mesh):
    """``(n, 3)`` initial dye (linear RGB): the chosen/active colour attribute, else stripes by height."""
    me = domain.data
    s = domain.ddg_smoke
    ca = me.color_attributes.get(s.dye_attribute) if s.dye_attribute else me.color_attributes.active_color
    if s.dye_attribute and ca is None:
        raise BakeError(f"{domain.name}: colour attribute {s.dye_attribute!r} not found")
    n = mesh.n_vertices
    if ca is None:  # stripes along the object's local z: something to watch move
        z = bridge.read_positions(me)[:, 2]
        span = max(float(z.max() - z.min()), 1e-12)
        band = np.floor(8 * (z - z.min()) / span).astype(int) % 2
        return np.where(band[:, None] == 1, [0.9, 0.35, 0.05], [0.05, 0.2, 0.7]).astype(float)
    raw = np.empty(4 * len(ca.data), np.float32)
    ca.data.foreach_get("color", raw)  # linear for FLOAT_COLOR and BYTE_COLOR alike
    rgb = raw.reshape(-1, 4)[:, :3].astype(float)
    if ca.domain == "POINT":
        return rgb
    sums = np.zeros((n, 3))
    np.add.at(sums, mesh.loop_vertices, rgb)  # corner colours → vertex averages
    counts = np.bincount(mesh.loop_vertices, minlength=n)[:, None]
    return sums / np.maximum(counts, 1)


class OBJECT_OT_ddg_smoke_clear(bpy.types.Operator):
    """Delete the baked smoke object <domain>_ddg_smoke (and its material) and show the domain as before"""

    bl_idname = "object.ddg_smoke_clear"
    bl_label = "Clear Smoke Bake"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return active_object_poll(cls, context, {"MESH"}, "the smoke domain or its baked object", modes=None)

    def execute(self, context):
        domain = _domain(context)
        n = smoke_output.remove_smoke_output(domain)
        self.report({"INFO"}, f"removed {n} baked items" if n else "nothing was baked")
        return {"FINISHED"}


class _SmokePanel(DDGPhysicsPanel):
    """Not on the baked output object (its panels belong to the domain)."""

    @classmethod
    def poll(cls, context):
        return super().poll(context) and not context.object.get(smoke_output.SOURCE_PROP)


class DDG_PT_smoke(_SmokePanel, bpy.types.Panel):
    bl_label = "DDG Smoke"
    settings = "ddg_smoke"

    def draw(self, context):
        s = context.object.ddg_smoke
        layout = self.layout
        layout.use_property_split = True
        col = layout.column()
        col.prop(s, "domain_type")
        if s.domain_type == "VOLUME":
            col.prop(s, "use_box")
            col.prop(s, "target_tets")
            col.prop(s, "obstacles")
        col.prop(s, "viscosity")
        if s.domain_type == "VOLUME":
            col.prop(s, "buoyancy_density")
            col.prop(s, "buoyancy_temperature")
            col.prop(s, "ambient_temperature")
            col.prop(s, "dissipation")
        else:
            col.prop(s, "vorticity_source")
            col.prop(s, "vorticity_scale")
            col.prop(s, "dye_attribute")
            col.prop(s, "inflow_speed")
            if s.inflow_speed > 0:
                col.prop(s, "inflow_group")
                col.prop(s, "outflow_group")
            col.prop(s, "no_slip_obstacles")
            col.prop(s, "sharp_dye")
        col.prop(s, "substeps")
        col.label(text=f"Frames {context.scene.frame_start}–{context.scene.frame_end} (scene range)")
        if s.domain_type == "VOLUME":
            box = layout.box().column()
            box.label(text="Render")
            box.prop(s, "smoke_color")
            box.prop(s, "density_scale")
            box.prop(s, "emission_strength")
            box.prop(s, "voxel_factor")
            box.prop(s, "hide_domain")
        row = layout.row(align=True)
        row.operator("object.ddg_smoke_bake", icon="PHYSICS")
        row.operator("object.ddg_smoke_clear", text="", icon="TRASH")


class DDG_PT_smoke_emitter(_SmokePanel, bpy.types.Panel):
    bl_label = "DDG Smoke Emitter"
    settings = "ddg_smoke_emitter"

    def draw(self, context):
        e = context.object.ddg_smoke_emitter
        layout = self.layout
        layout.use_property_split = True
        layout.active = e.enabled
        col = layout.column()
        col.prop(e, "rate")
        col.prop(e, "temperature")
        col.prop(e, "velocity")


CLASSES = (DDG_PG_smoke, DDG_PG_smoke_emitter, OBJECT_OT_ddg_smoke_bake, OBJECT_OT_ddg_smoke_clear, DDG_PT_smoke,
           DDG_PT_smoke_emitter)


def register():
    bpy.types.Object.ddg_smoke = PointerProperty(type=DDG_PG_smoke)
    bpy.types.Object.ddg_smoke_emitter = PointerProperty(type=DDG_PG_smoke_emitter)
    register_bake(BakeEntry("smoke", "Simplicial Smoke", "object.ddg_smoke_bake",
                            lambda obj: obj.type == "MESH" and obj.ddg_smoke.enabled))


def unregister():
    unregister_bake("smoke")
    for name in ("ddg_smoke_emitter", "ddg_smoke"):
        if hasattr(bpy.types.Object, name):
            delattr(bpy.types.Object, name)
