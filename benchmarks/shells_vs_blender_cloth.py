"""DDG Shell vs Blender's own Cloth modifier on the same grid, in the same process (course notes ch. 4–5).

    .venv/bin/python benchmarks/shells_vs_blender_cloth.py --grid 40 --frames 48 --scene flag|drape [--substeps K]
        [--integrator NEWMARK|BACKWARD_EULER|EXPLICIT|LINEARLY_IMPLICIT]

Needs the built extension (``make build``; ``$DDG_DIST`` is honoured): it is
installed into ``build/blender_user_bench_shells`` and enabled, so *ours* runs
the add-on exactly as a user has it.

Scenes (a 1 m × 1 m sheet of ``--grid`` × ``--grid`` vertices, quads):

* ``flag`` — hanging in the XZ plane, pinned along its x = 0 edge (a vertex
  group ``pin``), blown by a Wind force field along +X (strength 20, noise 0.5, seed 1 —
  a new field's seed is otherwise taken from the clock, and both cloths' gusts with it);
* ``drape`` — horizontal at z = 0.6, falling onto a UV sphere of radius 0.35
  with a Collision modifier.

Blender: the Cloth modifier at its default settings (quality 5, cotton-like
defaults), its pin group set to ``pin`` for the flag; timed by stepping the
scene with ``frame_set`` from ``frame_start`` to ``frame_end`` (the cloth
cache advances one frame per call), wall time per frame.

Both are timed ``--repeats`` times (default 3), Blender's run and ours
alternating, and ``*_ms_per_frame`` is the fastest run of each (every run is
in ``*_ms_runs``): on a shared machine a spell of load only ever slows a run,
so the minimum is the steadiest estimate of either's cost. Our runs must
agree bit for bit (checked).

Ours: ``operators.shells.build_simulation`` — the very set-up the bake
operator builds from the scene (pins, wind fields, collision objects,
cotton defaults, the scene's gravity) with *Integrator › Linearly Implicit*,
the add-on's fast cloth mode (one sparse Cholesky per substep; the operator's
default, energy-conserving Newmark is timed with ``--integrator NEWMARK`` —
on stiff cotton its Newton solve fails at almost every substep, which the
linearly implicit step then redoes: 31–34 ms per frame on the 1,600-vertex flag
against 21 ms, where the Newton retries cost 0.56 s), with the operator's
*Adaptive Substeps* (on by default: a substep whose linear step left more than 5 %
of the edges beyond the strain limit is taken again as two halves, up to twice;
``--no-adaptive-substeps`` turns it off, ``ours_stats.halved_substeps`` counts
them; ``substeps`` is the base count) — then ``sim.step()`` per
frame, wall time per frame (writing shape keys excluded; Blender's time
excludes drawing too). The JSON's ``integrator`` says which one ran. ``converged_deviation``: max vertex distance at the last frame between
this run and a run with 4× the substeps, over the sheet size (1 m); the
issue's bar is ≤ 0.01. ``perturbation_deviation``: the same measure between this
run and one whose initial vertices were moved by 1e-7 m at random (the same
substeps) — how far the scene itself amplifies a difference far below any
integrator's error by the last frame: where it is above 0.01, any integration
error above 1e-7 m grows at least as far, so no practical substep count makes
the 4×-substep comparison agree within 1 % (measured at 2 substeps: a
1,600-vertex cotton flag 0.035 and drape 0.24 — the flag's sheet buckles into
mesh-scale wrinkles where gravity compresses it, the drape's contacts are
caught a substep apart). ``blender_converged_deviation``: the same
criterion for Blender's cloth, its last frame at quality 5 against quality 20
(4× its steps per frame), and ``blender_fine_converged_deviation`` quality 20
against 80 (16×): whether more steps would ever bring Blender's cloth within 1 %.
``ours_max_strain`` / ``blender_max_strain``: the largest ``| |e|/|ē| − 1 |`` over the
grid's edges at the last frame (how far either cloth stretches or shrinks an edge;
cotton's own strain under these loads is a few tenths of a percent), and
``ours_p99_strain`` / ``blender_p99_strain`` the 99th percentile; ``*_peak_p99_strain`` / ``*_peak_max_strain``
the largest of those over every frame (the landing or a gust, not only the end; ours from the perturbed
run, Blender's from one more untimed run at quality 5).

Prints one JSON object as the last line.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

import blender_session  # noqa: E402

blender_session.isolate(ROOT / "build" / "blender_user_bench_shells")

import bpy  # noqa: E402
import numpy as np  # noqa: E402

SIZE = 1.0  # sheet side, m
PERTURBATION = 1e-7  # m, the initial-state perturbation of ``perturbation_deviation``


def grid(n, plane):
    """``(n², 3)`` vertices and quads of a 1 m square grid in the XY (drape) or XZ (flag) plane."""
    s = np.linspace(0.0, SIZE, n)
    a, b = np.meshgrid(s, s, indexing="ij")  # a: first axis (x), b: second
    if plane == "XZ":
        v = np.c_[a.ravel(), np.zeros(n * n), 1.5 - b.ravel()]
    else:
        v = np.c_[a.ravel() - SIZE / 2, b.ravel() - SIZE / 2, np.full(n * n, 0.6)]
    idx = np.arange(n * n).reshape(n, n)
    quads = np.c_[idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()]
    return v, quads


def mesh_object(name, verts, quads):
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts.tolist(), [], quads.tolist())
    me.update()
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def build_scene(n, frames, scene_kind):
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, frames
    scene.render.fps, scene.render.fps_base = 24, 1.0
    verts, quads = grid(n, "XZ" if scene_kind == "flag" else "XY")
    objs = {}
    for name in ("BlenderCloth", "DDGShell"):
        obj = mesh_object(name, verts, quads)
        if scene_kind == "flag":
            vg = obj.vertex_groups.new(name="pin")
            vg.add([int(i) for i in np.flatnonzero(verts[:, 0] < 1e-9)], 1.0, "REPLACE")
        objs[name] = obj
    if scene_kind == "flag":
        wind = bpy.data.objects.new("Wind", None)
        scene.collection.objects.link(wind)
        wind.empty_display_type = "SINGLE_ARROW"
        bpy.context.view_layer.objects.active = wind
        with bpy.context.temp_override(object=wind, active_object=wind):
            bpy.ops.object.forcefield_toggle()
        wind.field.type = "WIND"
        wind.field.strength = 20.0
        wind.field.noise = 0.5
        wind.field.seed = 1  # Blender seeds a new field from the clock: each run would blow other gusts
        wind.location = (-1.0, 0.0, 1.0)
        # local +Z → world (cos 30°, sin 30°, 0): mostly along the flag, partly across it (edge-on wind
        # alone exerts no pressure on a flat sheet, so neither cloth would move)
        wind.rotation_euler = (0.0, np.pi / 2, np.radians(30.0))
    else:
        bpy.ops.mesh.primitive_uv_sphere_add(radius=0.35, location=(0, 0, 0), segments=32, ring_count=16)
        sphere = bpy.context.object
        sphere.name = "Sphere"
        sphere.modifiers.new("Collision", "COLLISION")
    cloth = objs["BlenderCloth"].modifiers.new("Cloth", "CLOTH")
    cloth.point_cache.frame_start, cloth.point_cache.frame_end = 1, frames
    if scene_kind == "flag":
        cloth.settings.vertex_group_mass = "pin"
    s = objs["DDGShell"].ddg_shell
    s.enabled = True
    if scene_kind == "flag":
        s.pin_group = "pin"
    bpy.context.view_layer.update()
    return scene, objs, cloth


def edge_strains(obj, positions):
    """``| |e|/|ē| − 1 |`` ``(k,)`` of ``obj``'s mesh edges at ``positions`` ``(n, 3)`` (rest: its vertices)."""
    me = obj.data
    ed = np.empty(2 * len(me.edges), np.int64)
    me.edges.foreach_get("vertices", ed)
    ed = ed.reshape(-1, 2)
    rest = np.empty(3 * len(me.vertices))
    me.vertices.foreach_get("co", rest)
    rest = rest.reshape(-1, 3)
    x = np.asarray(positions, float)
    return np.abs(np.linalg.norm(x[ed[:, 1]] - x[ed[:, 0]], axis=1) / np.linalg.norm(rest[ed[:, 1]] - rest[ed[:, 0]], axis=1) - 1.0)


def evaluated_positions(obj) -> np.ndarray:
    """``(n, 3)`` float32 vertex positions of ``obj`` as the depsgraph evaluates it now (its cloth's frame)."""
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    me = ev.to_mesh()
    co = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    return co.reshape(-1, 3)


def time_blender(scene, obj, frames):
    scene.frame_set(1)
    t0 = time.perf_counter()
    for f in range(2, frames + 1):
        scene.frame_set(f)
    elapsed = time.perf_counter() - t0
    co = evaluated_positions(obj)
    scene.frame_set(1)
    return 1000.0 * elapsed / (frames - 1), co


def blender_strain_history(scene, obj, frames):
    """``(p99 (frames − 1,), max (frames − 1,))`` of :func:`edge_strains` of Blender's cloth at every frame after
    the first (an untimed run: reading the evaluated mesh each frame costs time)."""
    scene.frame_set(1)
    p99, peak = [], []
    for f in range(2, frames + 1):
        scene.frame_set(f)
        strain = edge_strains(obj, evaluated_positions(obj))
        p99.append(float(np.percentile(strain, 99)))
        peak.append(float(strain.max()))
    scene.frame_set(1)
    return np.array(p99), np.array(peak)


def time_ours(shells_op, obj, frames, substeps, perturbation=0.0, strain_history=None):
    obj.ddg_shell.substeps = substeps
    t_setup = time.perf_counter()
    setup = shells_op.build_simulation(bpy.context, obj)
    t_setup = time.perf_counter() - t_setup
    sim = setup.sim
    if perturbation:
        # every free vertex moved by a random vector of about `perturbation` m (the same seed each run)
        free = np.ones(sim.n, bool)
        free[sim.pinned_index] = False
        noise = np.random.default_rng(7).standard_normal((sim.n, 3)) / np.sqrt(3.0)
        sim.x = sim.x + perturbation * noise * free[:, None]
    t0 = time.perf_counter()
    x = None
    for _ in range(frames - 1):
        x = sim.step()
        if strain_history is not None:  # (an untimed run: its time is not reported)
            strain = edge_strains(obj, x)
            strain_history.append((float(np.percentile(strain, 99)), float(strain.max())))
    elapsed = time.perf_counter() - t0
    if not np.isfinite(x).all():
        raise SystemExit(f"our simulation produced NaN at {substeps} substeps")
    return 1000.0 * elapsed / (frames - 1), np.asarray(x, float), t_setup, getattr(sim, "stats", None)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grid", type=int, default=40, help="vertices per side (N×N)")
    ap.add_argument("--frames", type=int, default=48)
    ap.add_argument("--scene", choices=("flag", "drape"), default="flag")
    ap.add_argument("--substeps", type=int, default=0, help="our substeps per frame (0: the operator's default)")
    ap.add_argument("--repeats", type=int, default=3,
                    help="timed runs of each cloth, interleaved; the fastest of each is reported")
    ap.add_argument("--skip-blender", action="store_true", help="time only ours (for quick tuning)")
    ap.add_argument("--strain-limit", type=float, default=None,
                    help="our strain limit (default: the operator's, 0.1; 0 = off)")
    ap.add_argument("--no-adaptive-substeps", action="store_true",
                    help="ours without Adaptive Substeps (the operator's default halves a substep whose linear step "
                         "left more than 5 %% of the edges beyond the strain limit)")
    ap.add_argument("--integrator", default="LINEARLY_IMPLICIT",
                    choices=("", "NEWMARK", "BACKWARD_EULER", "EXPLICIT", "LINEARLY_IMPLICIT"),
                    help="our integrator (default: Linearly Implicit, the fast cloth mode; '' = the operator's "
                         "default, Newmark)")
    args = ap.parse_args()
    if args.frames < 2:
        raise SystemExit("--frames must be at least 2")
    if args.repeats < 1:
        raise SystemExit("--repeats must be at least 1")
    module = blender_session.install_and_enable()
    import importlib

    shells_op = importlib.import_module(f"{module}.operators.shells")
    scene, objs, cloth = build_scene(args.grid, args.frames, args.scene)
    if args.integrator:
        objs["DDGShell"].ddg_shell.integrator = args.integrator
    if args.strain_limit is not None:
        objs["DDGShell"].ddg_shell.strain_limit = args.strain_limit
    if args.no_adaptive_substeps:
        objs["DDGShell"].ddg_shell.adaptive_substeps = False
    substeps = args.substeps or objs["DDGShell"].ddg_shell.substeps
    load_before = os.getloadavg()[0]
    blender_deviation = blender_fine_deviation = None
    quality = cloth.settings.quality
    blender_runs, ours_runs = [], []
    x = co_blender = None
    for _ in range(args.repeats):  # interleaved, so that a spell of load on the shared machine hits both
        if not args.skip_blender:
            cloth.settings.quality = quality  # (any cloth setting's update frees its cache: a fresh simulation)
            ms, co = time_blender(scene, objs["BlenderCloth"], args.frames)
            blender_runs.append(ms)
            co_blender = co if co_blender is None else co_blender
        ms, x_run, setup_s, stats = time_ours(shells_op, objs["DDGShell"], args.frames, substeps)
        ours_runs.append(ms)
        if x is not None and not np.array_equal(x, x_run):
            raise SystemExit("our simulation differed between two identical runs")
        x = x_run
    if not args.skip_blender:
        # Blender's cloth under the same criterion: its quality (steps per frame) ×4
        cloth.settings.quality = 4 * quality
        _, co_fine = time_blender(scene, objs["BlenderCloth"], args.frames)
        blender_deviation = float(np.linalg.norm(co_blender - co_fine, axis=1).max() / SIZE)
        # and once more ×4: whether more steps per frame would ever bring Blender's cloth within 1 %
        cloth.settings.quality = 16 * quality
        _, co_finer = time_blender(scene, objs["BlenderCloth"], args.frames)
        cloth.settings.quality = quality
        blender_fine_deviation = float(np.linalg.norm(co_fine - co_finer, axis=1).max() / SIZE)
    blender_ms = min(blender_runs) if blender_runs else None
    ours_ms = min(ours_runs)
    _, x_fine, _, _ = time_ours(shells_op, objs["DDGShell"], args.frames, 4 * substeps)
    deviation = float(np.linalg.norm(x - x_fine, axis=1).max() / SIZE)
    ours_history = []  # per frame, from the perturbed run (1e-7 m changes no strain visibly: it is untimed)
    _, x_perturbed, _, _ = time_ours(shells_op, objs["DDGShell"], args.frames, substeps, PERTURBATION, ours_history)
    blender_history = None if args.skip_blender else blender_strain_history(scene, objs["BlenderCloth"], args.frames)
    perturbation_deviation = float(np.linalg.norm(x - x_perturbed, axis=1).max() / SIZE)
    result = {
        "verts": args.grid * args.grid,
        "scene": args.scene,
        "frames": args.frames,
        "ours_ms_per_frame": round(ours_ms, 2),
        "blender_ms_per_frame": None if blender_ms is None else round(blender_ms, 2),
        "ours_ms_runs": [round(t, 2) for t in ours_runs],
        "blender_ms_runs": [round(t, 2) for t in blender_runs],
        "substeps": substeps,
        "converged_deviation": round(deviation, 5),
        "perturbation_deviation": round(perturbation_deviation, 5),
        "ours_setup_s": round(setup_s, 3),
        "blender_version": bpy.app.version_string,
        "blender_cloth_quality": quality,
        "blender_converged_deviation": None if blender_deviation is None else round(blender_deviation, 5),
        "blender_fine_converged_deviation": None if blender_fine_deviation is None else round(blender_fine_deviation, 5),
        "model": objs["DDGShell"].ddg_shell.model,
        "integrator": objs["DDGShell"].ddg_shell.integrator,
        "loadavg_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
    }
    ours_strain = edge_strains(objs["DDGShell"], x)
    result["ours_max_strain"] = round(float(ours_strain.max()), 5)
    result["ours_p99_strain"] = round(float(np.percentile(ours_strain, 99)), 5)
    if co_blender is not None:
        blender_strain = edge_strains(objs["BlenderCloth"], co_blender)
        result["blender_max_strain"] = round(float(blender_strain.max()), 5)
        result["blender_p99_strain"] = round(float(np.percentile(blender_strain, 99)), 5)
    ours_history = np.array(ours_history)
    result["ours_peak_p99_strain"] = round(float(ours_history[:, 0].max()), 5)
    result["ours_peak_max_strain"] = round(float(ours_history[:, 1].max()), 5)
    if blender_history is not None:
        result["blender_peak_p99_strain"] = round(float(blender_history[0].max()), 5)
        result["blender_peak_max_strain"] = round(float(blender_history[1].max()), 5)
    result["strain_limit"] = objs["DDGShell"].ddg_shell.strain_limit
    result["adaptive_substeps"] = objs["DDGShell"].ddg_shell.adaptive_substeps
    if isinstance(stats, dict):
        result["ours_stats"] = {k: v for k, v in stats.items() if isinstance(v, (int, float, str))}
    print(json.dumps(result))


if __name__ == "__main__":
    main()
