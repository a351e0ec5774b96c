"""Willmore fairing operator: scale-invariant smoothing and G1 hole filling (course notes ch. 5 §7).

``object.ddg_willmore_fair`` works in

* Object Mode on the active mesh and every selected mesh;
* Edit Mode on the selected vertices of every mesh in Edit Mode, with the
  rest fixed — hole filling: fill the hole (Face › Fill, Poke, Grid Fill),
  select the new patch, run; the unselected rings around it give the G1
  boundary conditions of ch. 5 §7. With ``remesh_patch`` (default on in Edit
  Mode) the selected patch is first retriangulated towards the surrounding
  edge length (:func:`solvers.patch_remesh.remesh_patch`: splits, collapses,
  Delaunay flips, tangential relaxation; the fairing then alternates Delaunay
  flips with its steps): a fan's one high-valence vertex and slivers fair to
  the wrong shape otherwise. This changes the patch's topology in the mesh
  (new vertices get every shape key, UV map and vertex-group weight interpolated from the old ones; the
  faces outside the patch and the unselected vertices are untouched); Object
  Mode never changes topology.

The result is the shape key ``ddg_willmore`` (value 1, relative to the Basis);
the Basis keeps the original, a re-run starts again from the Basis and
replaces ``ddg_willmore``, and the user's own shape keys stay. Options apply
the result to the mesh instead, or record the flow as a shape-key sequence
``ddg_willmore_<frame>`` keyed one step per frame from the scene start.
Progress and Esc-cancel come from :class:`ddg_addon.bake.BakeOperatorMixin`
(modal in the UI, synchronous in ``blender -b``); a cancelled run keeps the
steps finished so far. The report gives the Willmore energy W before and
after, the volume (or area) change, the steps and the time.
"""

from __future__ import annotations

import time

import bmesh
import bpy
import numpy as np
import scipy.sparse as sp
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

from ..ddg_addon import bake as bake_runner
from ..ddg_addon import bridge, writers
from ..ddg_addon.polls import active_object_poll
from ..ddg_addon.bake import BakeError, BakeJob, BakeOperatorMixin
from ..solvers.mesh_checks import MeshError
from ..solvers.patch_remesh import PatchRemesh, RemeshedPatchFairing, patch_needs_remesh
from ..solvers.willmore import WillmoreFairing

KEY_NAME = "ddg_willmore"
SEQUENCE_PREFIX = "ddg_willmore_"


def _basis_positions(obj) -> np.ndarray:
    """``(n, 3)`` float64 object-space positions of the Basis (the mesh itself when it has no keys)."""
    mesh = obj.data
    key = mesh.shape_keys
    if key is None:
        return bridge.read_positions(mesh)
    out = np.empty(3 * len(key.reference_key.data), np.float32)
    key.reference_key.data.foreach_get("co", out)
    return out.reshape(-1, 3).astype(np.float64)


def remove_willmore_keys(obj) -> int:
    """Delete ``ddg_willmore`` and the ``ddg_willmore_<frame>`` sequence; returns how many keys went.

    When only a ``Basis`` is left after that, it is removed too (the add-on
    created it); the user's keys are never touched.
    """
    removed = writers.remove_shape_keys(obj, KEY_NAME)  # the prefix covers the sequence too
    key = obj.data.shape_keys
    if removed and key is not None and len(key.key_blocks) == 1 and key.key_blocks[0].name == "Basis":
        obj.shape_key_remove(key.key_blocks[0])
    return removed


def _apply_to_mesh(obj, positions: np.ndarray, rest: np.ndarray) -> None:
    """Make ``positions`` the mesh (and its Basis); the user's keys move along so their offsets stay."""
    remove_willmore_keys(obj)
    mesh = obj.data
    flat = np.ascontiguousarray(positions, np.float32).ravel()
    key = mesh.shape_keys
    if key is not None:
        delta = (positions - rest).astype(np.float32)
        buffer = np.empty(3 * len(mesh.vertices), np.float32)
        for kb in key.key_blocks:
            if kb == key.reference_key:
                kb.data.foreach_set("co", flat)
            else:
                kb.data.foreach_get("co", buffer)
                kb.data.foreach_set("co", buffer + delta.ravel())
    mesh.vertices.foreach_set("co", flat)
    mesh.update()


def _read_co(data, n):
    out = np.empty(3 * n, np.float32)
    data.foreach_get("co", out)
    return out.reshape(-1, 3).astype(np.float64)


def _patch_vertex_uvs(bm, patch_faces, remesh: PatchRemesh, n_old: int) -> list:
    """Per UV layer ``(layer, (n', 2) UVs)`` for the vertices of the retriangulated patch.

    Each input vertex of the patch takes the mean UV of its corners in the old
    patch polygons (one value where the patch has no seam through it); the
    output vertices get those interpolated with the remesh's barycentric
    weights, so the new faces continue the map the old patch had.
    """
    out = []
    for layer in bm.loops.layers.uv.values():
        total = np.zeros((n_old, 2))
        count = np.zeros(n_old)
        for face in patch_faces:
            for loop in face.loops:
                i = loop.vert.index
                total[i] += loop[layer].uv
                count[i] += 1
        mean = np.divide(total, count[:, None], out=np.zeros_like(total), where=count[:, None] > 0)
        out.append((layer, remesh.interpolate(mean)))
    return out


def _interpolate_vertex_groups(bm, old_verts, out_verts, remesh: PatchRemesh) -> None:
    """Give the patch vertices the vertex-group weights interpolated from the old patch (barycentric).

    Every output vertex that the remesh placed anew (new vertices, and kept
    patch vertices it moved) gets each group's weight interpolated from the
    old vertices with the remesh's weights; a group the corners do not belong
    to counts as 0, and a vertex is in a group only where its weight is
    positive. Vertices the remesh left in place keep theirs.
    """
    deform = bm.verts.layers.deform.active
    if deform is None:
        return
    weights = sp.csr_matrix(remesh.weights)
    n_kept = len(remesh.kept)
    # the rows that are not an identity row onto their own kept vertex (vectorised: meshes are large,
    # the patch is small)
    counts = np.diff(weights.indptr)
    first = weights.indptr[:-1]
    same = np.zeros(len(counts), bool)
    one = np.flatnonzero(counts[:n_kept] == 1)
    same[one] = (weights.indices[first[one]] == remesh.kept[one]) & (weights.data[first[one]] == 1.0)
    updates = []
    for row in np.flatnonzero(~same):
        lo, hi = weights.indptr[row], weights.indptr[row + 1]
        cols, data = weights.indices[lo:hi], weights.data[lo:hi]
        acc: dict[int, float] = {}
        for j, w in zip(cols, data):
            for group, value in old_verts[int(j)][deform].items():
                acc[group] = acc.get(group, 0.0) + float(w) * value
        updates.append((row, acc))
    for row, acc in updates:  # after reading: kept vertices are sources too
        target = out_verts[row][deform]
        for group in [g for g in target.keys() if acc.get(g, 0.0) <= 0.0]:
            del target[group]
        for group, value in acc.items():
            if value > 0.0:
                target[group] = min(1.0, value)


def _rebuild_patch(obj, remesh: PatchRemesh, patch_polygons: np.ndarray) -> None:
    """Replace the polygons ``patch_polygons`` of ``obj`` (Object Mode) by the retriangulated patch.

    The new vertices are appended (before anything is deleted, so BMesh
    keeps them in order at the end), the input vertices ``remesh.removed``
    deleted, so mesh vertex ``i`` is output vertex ``i`` of ``remesh`` (checked); the
    patch triangles are created (material and smooth flag of the first patch
    polygon, selected) and the patch's edges left without faces removed; then
    the mesh positions and every shape key are set to ``remesh.interpolate``
    of their old values (barycentric weights: new vertices get every key
    interpolated; the vertices outside the patch keep theirs exactly). The new
    faces get every UV map and the new vertices every vertex-group weight
    interpolated the same way (:func:`_patch_vertex_uvs`, :func:`_interpolate_vertex_groups`).
    """
    mesh = obj.data
    n_old = len(mesh.vertices)
    old_co = _read_co(mesh.vertices, n_old)
    key = mesh.shape_keys
    old_keys = {kb.name: _read_co(kb.data, n_old) for kb in key.key_blocks} if key is not None else {}
    bm = bmesh.new()
    try:
        bm.from_mesh(mesh)
        bm.verts.ensure_lookup_table()
        bm.faces.ensure_lookup_table()
        verts = list(bm.verts)
        out = [verts[int(i)] for i in remesh.kept]
        for p in remesh.vertices[len(remesh.kept):]:
            v = bm.verts.new(tuple(float(c) for c in p))
            v.select = True
            out.append(v)
        doomed = [bm.faces[int(i)] for i in patch_polygons]
        patch_uvs = _patch_vertex_uvs(bm, doomed, remesh, n_old)
        _interpolate_vertex_groups(bm, verts, out, remesh)
        material, smooth = doomed[0].material_index, doomed[0].smooth
        patch_edges = {e for f in doomed for e in f.edges}
        bmesh.ops.delete(bm, geom=doomed, context="FACES_ONLY")
        removed = [verts[int(i)] for i in np.flatnonzero(remesh.removed)]
        if removed:
            bmesh.ops.delete(bm, geom=removed, context="VERTS")
        for tri in remesh.faces[remesh.patch_faces]:
            f = bm.faces.new([out[int(i)] for i in tri])
            f.material_index = material
            f.smooth = smooth
            f.select = True
            for layer, uv in patch_uvs:
                for loop, i in zip(f.loops, tri):
                    loop[layer].uv = uv[int(i)]
        for e in patch_edges:
            if e.is_valid and not e.link_faces:
                bm.edges.remove(e)
        bm.to_mesh(mesh)
    finally:
        bm.free()
    kept_co = _read_co(mesh.vertices, len(mesh.vertices))[: len(remesh.kept)]
    if len(mesh.vertices) != len(remesh.vertices) or not np.array_equal(
            kept_co.astype(np.float32), old_co[remesh.kept].astype(np.float32)):
        raise RuntimeError("the retriangulated patch could not be written in order (please report)")
    mesh.vertices.foreach_set("co", remesh.interpolate(old_co).astype(np.float32).ravel())
    key = mesh.shape_keys
    for name, co in old_keys.items():
        key.key_blocks[name].data.foreach_set("co", remesh.interpolate(co).astype(np.float32).ravel())
    mesh.update()


def _patch_polygon_indices(obj, patch_triangles: np.ndarray) -> np.ndarray:
    """Indices of the triangle polygons of ``obj`` whose vertices are the rows of ``patch_triangles``."""
    arrays = bridge.read_mesh(obj, space="OBJECT")
    n = arrays.n_vertices
    tri = arrays.triangles
    single = arrays.polygon_sizes[arrays.triangle_polygons] == 3

    def keys(t):
        t = np.sort(t, axis=1)
        return (t[:, 0] * n + t[:, 1]) * n + t[:, 2]

    hit = single & np.isin(keys(tri), keys(patch_triangles))
    return arrays.triangle_polygons[hit]


class _Task:
    """One mesh to fair: the object, its Basis positions, the solver and (animation) the writer."""

    def __init__(self, obj, rest, solver, steps):
        self.obj = obj
        self.name = obj.name
        self.rest = rest
        self.solver = solver
        self.steps = int(steps)
        self.prepared = False
        self.writer = None
        self.frames: list[int] = []
        self.result = None  # solvers.willmore.WillmoreResult once written
        self.patch_polygons = None  # remesh_patch: the polygons the retriangulated patch replaces
        self.patch_faces_written = None  # the patch triangles written into the mesh

    @property
    def units(self) -> int:
        return 1 + self.steps


class FairingJob(BakeJob):
    """The fairing of one or more meshes as a bake job: one progress unit for the setup and
    factorisation of each mesh, one per step; results are written when the job finishes."""

    def __init__(self, tasks, *, apply: bool, animate: bool, frame_start: int, edit_mode: bool, started: float):
        super().__init__("Willmore Fairing", [], None, iter(()), None)
        self.tasks = tasks
        self.apply = apply
        self.animate = animate
        self.frame_start = int(frame_start)
        self.edit_mode = edit_mode
        self.started = started
        self._current = 0
        self._object_mode = False  # switched out of Edit Mode to write keys

    @property
    def total(self) -> int:
        return sum(t.units for t in self.tasks)

    def _to_object_mode(self):
        if self.edit_mode and not self._object_mode:
            bpy.ops.object.mode_set(mode="OBJECT")
            self._object_mode = True

    def _notify(self, frame):
        bake_runner.notify_frame_listeners(self, frame)

    def step(self) -> bool:
        if self._cancel_requested:
            self.cancelled = True
            return False
        while self._current < len(self.tasks):
            task = self.tasks[self._current]
            solver = task.solver
            try:
                if not task.prepared:
                    if task.patch_polygons is not None:  # retriangulated patch: change the topology first
                        self._to_object_mode()
                        _rebuild_patch(task.obj, solver.remesh, task.patch_polygons)
                        task.rest = solver.rest_positions
                        task.patch_faces_written = solver.faces[solver.patch_faces].copy()
                    solver.prepare()
                    task.prepared = True
                    if self.animate and not self.apply:
                        self._to_object_mode()
                        remove_willmore_keys(task.obj)
                        task.writer = writers.ShapeKeyWriter(task.obj, SEQUENCE_PREFIX)
                        task.writer.write(self.frame_start, task.rest)
                        task.frames.append(self.frame_start)
                    self.done += 1
                    return self._after_unit(0)
                if solver.steps_done < task.steps and not solver.converged:
                    before = solver.steps_done
                    x = solver.step()
                    if solver.steps_done > before and task.writer is not None:
                        frame = self.frame_start + solver.steps_done
                        task.writer.write(frame, x)
                        task.frames.append(frame)
                    self.done += 1
                    if solver.converged:  # early stop: skip the remaining units of this mesh
                        self.done += task.steps - solver.steps_done - (0 if solver.steps_done > before else 1)
                    return self._after_unit(solver.steps_done)
            except (FloatingPointError, ValueError, np.linalg.LinAlgError, MemoryError, RuntimeError) as exc:
                self.error = f"{task.name}: {type(exc).__name__}: {exc}"
                return False
            self._current += 1
        return False

    def _after_unit(self, frame) -> bool:
        self._notify(frame)
        if self._cancel_requested:
            self.cancelled = True
            return False
        return self.done < self.total

    def finish(self) -> list[int]:
        """Write every mesh that took at least one step; returns the step counts written (empty: nothing)."""
        written = []
        try:
            if any(t.solver.steps_done for t in self.tasks) or any(t.writer for t in self.tasks):
                self._to_object_mode()
            for task in self.tasks:
                solver = task.solver
                if task.writer is not None:
                    task.writer.finish()
                if solver.steps_done == 0:
                    continue
                task.result = solver.result()
                positions = task.result.positions
                if task.patch_faces_written is not None:
                    final = solver.faces[solver.patch_faces]
                    if not np.array_equal(final, task.patch_faces_written):  # flips during the fairing
                        n = len(task.obj.data.vertices)
                        polygons = _patch_polygon_indices(task.obj, task.patch_faces_written)
                        same = PatchRemesh(
                            vertices=solver.rest_positions, faces=solver.faces, patch_faces=solver.patch_faces,
                            free=solver.free, weights=sp.identity(n, format="csr"), kept=np.arange(n),
                            removed=np.zeros(n, bool), target_length=solver.remesh.target_length)
                        _rebuild_patch(task.obj, same, polygons)
                        task.patch_faces_written = final.copy()
                if self.apply:
                    _apply_to_mesh(task.obj, positions, task.rest)
                elif task.writer is None:
                    writers.remove_shape_keys(task.obj, SEQUENCE_PREFIX)
                    writers.write_shape_key(task.obj, KEY_NAME, positions, 1.0)
                written.append(solver.steps_done)
        finally:
            if self._object_mode:
                if self.edit_mode and not self.apply:
                    for task in self.tasks:  # show the faired shape while editing
                        key = task.obj.data.shape_keys
                        if key is not None and KEY_NAME in key.key_blocks:
                            task.obj.active_shape_key_index = key.key_blocks.find(KEY_NAME)
                bpy.ops.object.mode_set(mode="EDIT")
        return written

    def summary(self, written) -> tuple[str, str]:
        seconds = time.perf_counter() - self.started
        parts = []
        for task in self.tasks:
            res = task.result
            if res is None:
                parts.append(f"{task.name}: unchanged")
                continue
            if res.volume_change is not None:
                size = f"volume {100 * res.volume_change:+.4f} %"
            else:
                size = f"area {100 * res.area_change:+.4f} %"
            stop = " (converged)" if res.converged else ""
            parts.append(f"{task.name}: W {res.willmore_before:.4g} → {res.willmore_after:.4g}, {size}, "
                         f"{res.steps} steps{stop}")
        where = "applied to the mesh" if self.apply else (
            f"shape keys {SEQUENCE_PREFIX}####" if self.animate else f"shape key {KEY_NAME}")
        body = "; ".join(parts) + f"; {seconds:.2f} s, {where}"
        if self.error:
            return "ERROR", f"Willmore fairing stopped by an error (finished steps kept): {self.error}; {body}"
        if self.cancelled:
            return "WARNING", f"Willmore fairing cancelled, kept the steps finished so far: {body}"
        return "INFO", f"Willmore fairing: {body}"


def _patch_polygons(arrays, free):
    """The polygons to retriangulate: every polygon with a free vertex (all of its triangles).

    Returns ``(polygon indices (q,), triangle mask (t,) bool)``.
    """
    poly = np.zeros(len(arrays.polygon_sizes), bool)
    np.logical_or.at(poly, arrays.triangle_polygons, free[arrays.triangles].any(axis=1))
    return np.flatnonzero(poly), poly[arrays.triangle_polygons]


def _mesh_poll(cls, context):
    return active_object_poll(cls, context, {"MESH"}, "a mesh object", modes=("OBJECT", "EDIT"),
                              mode_message="Switch to Object Mode or Edit Mode")


class OBJECT_OT_ddg_willmore_fair(BakeOperatorMixin, bpy.types.Operator):
    """Fair the mesh with Willmore flow: smooths without shrinking (scale invariant) and fills holes smoothly. In Edit Mode only the selection moves. The result is the shape key ddg_willmore (Esc cancels and keeps the steps done)"""

    bl_idname = "object.ddg_willmore_fair"
    bl_label = "Willmore Fairing"
    bl_options = {"REGISTER", "UNDO"}

    steps: IntProperty(
        name="Steps", default=20, min=1, soft_max=500, max=100000,
        description="Most implicit steps to take (count); the flow stops earlier once the energy stops changing",
    )
    step_size: FloatProperty(
        name="Step Size", default=1.0, min=1e-4, soft_max=20.0, max=1e4, precision=3,
        description=(
            "Time step, dimensionless and mesh-relative: h = step size × (mean edge length)², so a value means "
            "the same on any mesh and at any scale. 0.05 gentle denoising, 1 smoothing, 2–10 strong fairing and "
            "hole filling (a line search keeps large steps stable)"
        ),
    )
    preserve: EnumProperty(
        name="Preserve", default="VOLUME",
        items=[
            ("VOLUME", "Volume", "Keep the enclosed volume (closed meshes; open meshes keep their area instead)"),
            ("AREA", "Area", "Keep the total surface area"),
            ("NONE", "None", "No size constraint (the flow is scale invariant and may drift in size)"),
        ],
        description=(
            "Size constraint. Not applied when fixed vertices surround the moving part (Edit Mode selections, "
            "filled holes, open meshes with their boundary fixed): they hold the size"
        ),
    )
    fixed_group: StringProperty(
        name="Fixed Group", default="",
        description="Vertex group whose vertices (weight > 0.5) do not move; on open meshes without one the boundary is fixed",
    )
    apply: BoolProperty(
        name="Apply", default=False,
        description="Write the result into the mesh itself instead of the ddg_willmore shape key (your shape keys keep their offsets)",
    )
    animate: BoolProperty(
        name="Animate", default=False,
        description=(
            "Record the flow as shape keys ddg_willmore_<frame>, one step per frame from the scene's start frame, "
            "keyframed so the fairing plays back (instead of the single ddg_willmore key)"
        ),
    )
    newton_iterations: IntProperty(
        name="Newton Iterations", default=1, min=1, max=20,
        description="Inexact Newton iterations per implicit step (count); 1 is the course's semi-implicit scheme",
    )
    tolerance: FloatProperty(
        name="Stop Tolerance", default=1e-6, min=0.0, max=0.1, precision=7, step=0.0001,
        description="Stop once a step lowers the bending energy by less than this fraction of it (dimensionless; 0: always take every step)",
    )
    refactor_every: IntProperty(
        name="Refactor Every", default=0, min=0, soft_max=100,
        description="Rebuild and refactorise the implicit matrix at the current shape every this many steps (count; 0: once). Helps very large deformations",
    )
    tangential: EnumProperty(
        name="Tangential", default="REGULARIZE",
        items=[
            ("REGULARIZE", "Regularize", "Vertices slide freely while that lowers the energy much, then move along their normals while a tangential regulariser evens out the triangles in the surface (the bending measure is then the same everywhere, so a sphere comes out round); the flow settles"),
            ("RELAX", "Relax, Then Settle", "Vertices slide freely while that lowers the energy much (irregular triangles relax), then move only along their normals so the flow settles"),
            ("NORMAL", "Normals Only", "Vertices move only along their normals: the triangulation's layout is kept"),
            ("FREE", "Free", "Vertices may always slide along the surface (the flow may not settle)"),
        ],
        description="How vertices may move along the surface",
    )

    adaptive_step: BoolProperty(
        name="Adaptive Step", default=False, options={"SKIP_SAVE"},
        description=(
            "Double the step after every step the line search takes in full (halve it after a much shortened "
            "one), up to 1000 × Step Size, so the fairing reaches its minimiser within Steps. On by default in "
            "Edit Mode when unselected vertices hold the shape (hole filling: the G1 fill is the minimiser); "
            "off in Object Mode, with Animate or with everything selected, where Steps × Step Size is how far "
            "the flow goes"
        ),
    )
    remesh_patch: BoolProperty(
        name="Retriangulate Patch", default=True,
        description=(
            "Edit Mode: retriangulate the free patch (the selected faces with a free vertex) before and while fairing: "
            "split its edges longer than 4/3 of the surrounding mean edge length (the fixed ring's), collapse "
            "those shorter than 4/5 of it, flip edges towards Delaunay and relax its vertices in the surface. "
            "Needed for holes filled by a fan (Fill + Poke, Subdivide): the bending energy depends on the "
            "triangulation. Changes the patch's topology (new vertices get every shape key, UV map and vertex-group weight interpolated); faces "
            "and vertices outside the patch are never touched. Object Mode never changes topology"
        ),
    )

    @classmethod
    def poll(cls, context):
        return _mesh_poll(cls, context)

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        col = layout.column()
        col.prop(self, "steps")
        col.prop(self, "step_size")
        col.prop(self, "preserve")
        obj = context.active_object
        if obj is not None and obj.type == "MESH":
            col.prop_search(self, "fixed_group", obj, "vertex_groups")
        else:
            col.prop(self, "fixed_group")
        col.prop(self, "apply")
        sub = col.column()
        sub.active = not self.apply
        sub.prop(self, "animate")
        if context.mode == "EDIT_MESH":
            col.prop(self, "remesh_patch")
        col.separator()
        col.prop(self, "adaptive_step")
        col.prop(self, "tangential")
        col.prop(self, "newton_iterations")
        col.prop(self, "tolerance")
        col.prop(self, "refactor_every")

    def _targets(self, context, edit_mode):
        if edit_mode:
            objs = [o for o in context.objects_in_mode_unique_data if o.type == "MESH"]
        else:
            objs = [o for o in context.selected_objects if o.type == "MESH"]
            active = context.active_object
            if active is not None and active.type == "MESH" and active not in objs:
                objs.insert(0, active)
        seen, out = set(), []
        for o in objs:
            if o.data.name not in seen:  # linked duplicates share one mesh: fair it once
                seen.add(o.data.name)
                out.append(o)
        return out

    def build_job(self, context):
        started = time.perf_counter()
        edit_mode = context.mode == "EDIT_MESH"
        tasks = []
        for obj in self._targets(context, edit_mode):
            arrays = bridge.read_mesh(obj, space="OBJECT")  # flushes Edit Mode first
            if len(arrays.triangles) == 0:
                raise BakeError(f"{obj.name} has no faces to fair")
            key = obj.data.shape_keys
            if key is not None and not key.use_relative and not self.apply:
                raise BakeError(f"{obj.name} uses absolute shape keys; switch them to relative or use Apply")
            fixed = np.zeros(arrays.n_vertices, bool)
            if self.fixed_group:
                if obj.vertex_groups.get(self.fixed_group) is None:
                    raise BakeError(f"vertex group {self.fixed_group!r} not found on {obj.name}")
                fixed |= bridge.vertex_group_weights(obj, self.fixed_group) > 0.5
            if edit_mode:
                if not arrays.selected_vertices.any():
                    self.extra_reports.append(("INFO", f"{obj.name}: nothing selected, left as it is"))
                    continue
                fixed |= ~arrays.selected_vertices
            rest = _basis_positions(obj)
            if len(rest) != arrays.n_vertices:
                raise BakeError(f"{obj.name}: its shape keys do not match its vertices")
            if not self.properties.is_property_set("adaptive_step"):
                # its default: on for an Edit-Mode selection held by unselected vertices (a hole fill), off
                # otherwise (Object Mode, Animate, everything selected: Steps × Step Size is how far to go)
                self.adaptive_step = edit_mode and not self.animate and bool(fixed.any())
            adaptive = self.adaptive_step
            options = dict(step_size=self.step_size, preserve=self.preserve,
                           newton_iterations=self.newton_iterations, tolerance=self.tolerance,
                           refactor_every=self.refactor_every, tangential=self.tangential, adaptive_step=adaptive)
            patch_polygons = None
            try:
                if edit_mode and self.remesh_patch:
                    patch_polygons, patch_triangles = _patch_polygons(arrays, ~fixed)
                    if not patch_needs_remesh(rest, arrays.triangles, ~fixed, patch_triangles):
                        patch_polygons = None  # already like its surroundings: keep the topology
                        self.extra_reports.append(
                            ("INFO", f"{obj.name}: the patch is already even (valence ≤ 8, no long edges): "
                                     "not retriangulated"))
                if patch_polygons is not None:
                    solver = RemeshedPatchFairing(rest, arrays.triangles, ~fixed, patch_triangles, **options)
                else:
                    solver = WillmoreFairing(rest, arrays.triangles, fixed=fixed, **options)
            except (MeshError, ValueError) as exc:
                raise BakeError(f"{obj.name}: {exc}") from None
            for w in solver.warnings:
                self.extra_reports.append(("WARNING", f"{obj.name}: {w}"))
            for note in solver.notes:
                self.extra_reports.append(("INFO", f"{obj.name}: {note}"))
            warn = bridge.nonuniform_scale_warning(obj)
            if warn:
                self.extra_reports.append(("WARNING", warn))
            if key is not None and any(not kb.name.startswith(KEY_NAME) for kb in key.key_blocks[1:]):
                self.extra_reports.append(("INFO", f"{obj.name}: the fairing starts from the Basis; your shape keys are kept"))
            task = _Task(obj, rest, solver, self.steps)
            task.patch_polygons = patch_polygons
            tasks.append(task)
        if not tasks:
            if edit_mode:
                raise BakeError("Select the vertices to fair (the unselected part stays fixed)")
            raise BakeError("Select a mesh object")
        if self.apply and self.animate:
            self.extra_reports.append(("WARNING", "Apply writes the final shape into the mesh; Animate is ignored"))
        return FairingJob(tasks, apply=self.apply, animate=self.animate and not self.apply,
                          frame_start=context.scene.frame_start, edit_mode=edit_mode, started=started)


class OBJECT_OT_ddg_willmore_clear(bpy.types.Operator):
    """Delete the Willmore fairing result (the ddg_willmore shape key and the ddg_willmore_#### sequence); your shape keys stay"""

    bl_idname = "object.ddg_willmore_clear"
    bl_label = "Clear Willmore Fairing"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if obj is None or obj.type != "MESH":
            cls.poll_message_set("Select a mesh object")
            return False
        if obj.mode != "OBJECT":
            cls.poll_message_set("Switch to Object Mode")
            return False
        return True

    def execute(self, context):
        objs = {o for o in context.selected_objects if o.type == "MESH"} | {context.active_object}
        removed = sum(remove_willmore_keys(o) for o in objs)
        self.report({"INFO"}, f"removed {removed} Willmore shape keys" if removed else "nothing to clear")
        return {"FINISHED"}


CLASSES = (OBJECT_OT_ddg_willmore_fair, OBJECT_OT_ddg_willmore_clear)


@bpy.app.handlers.persistent
def _drop_keys_undone_in_edit_mode(*_args):
    """Edit-Mode undo restores the edit mesh with the shape layers it had, but keeps key blocks added since:
    a ``ddg_willmore`` key written by a fairing that was undone would stay at value 1 and show the faired shape
    again on leaving Edit Mode. Remove the add-on's Willmore key blocks that the restored edit mesh has no
    layer for (when it has none at all, Blender drops every key itself). Redo then brings the key back from its
    layer at value 0 (Blender re-creates a key block for it on leaving Edit Mode)."""
    for obj in bpy.data.objects:
        if obj.type != "MESH" or obj.mode != "EDIT" or obj.data.shape_keys is None:
            continue
        if not obj.data.is_editmode:
            continue
        layers = set(bmesh.from_edit_mesh(obj.data).verts.layers.shape.keys())
        if not layers:
            continue
        for kb in list(obj.data.shape_keys.key_blocks):
            if (kb.name == KEY_NAME or kb.name.startswith(SEQUENCE_PREFIX)) and kb.name not in layers:
                obj.shape_key_remove(kb)


def register():
    if _drop_keys_undone_in_edit_mode not in bpy.app.handlers.undo_post:
        bpy.app.handlers.undo_post.append(_drop_keys_undone_in_edit_mode)


def unregister():
    if _drop_keys_undone_in_edit_mode in bpy.app.handlers.undo_post:
        bpy.app.handlers.undo_post.remove(_drop_keys_undone_in_edit_mode)
