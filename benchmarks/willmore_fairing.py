"""Willmore fairing against Blender's smoothers and implicit cotan-Laplacian smoothing (ch. 5 §7).

    .venv/bin/python benchmarks/willmore_fairing.py [--quick] [--only operator,hole,…]

Everything runs in one process, so every ratio compares numbers measured on
the same machine at the same time (timings: best of three runs, wall clock
and the CPU time of this process summed over its threads; the machine has 2
shared cores, so wall time includes other users' load — the load average is
recorded before and after). Bars of issue 5:

* ``icosphere`` — a 4×-subdivided icosahedron (2,562 vertices) with noise
  along the normals (0.2 mean edge lengths): W after 10 steps, time per step,
  one-time setup and factorisation;
* ``scaling`` — a noisy 45,000-triangle torus (16 steps), a 81,920-triangle
  icosphere (time per step) and the 99,938-face Nefertiti scan (10 steps
  including everything in the solver);
* ``operator`` — the same Nefertiti scan through the add-on,
  ``bpy.ops.object.ddg_willmore_fair(steps=10)``, wall time of the whole
  operator (the issue's bar: < 3 s; needs ``make build``);
* ``vs_laplacian`` — 10 fairing steps including setup and factorisation
  against 10 implicit cotan-Laplacian smoothing steps ``(M + hL) x' = M x``
  that reassemble and refactorise every step, same h (bar: ratio ≤ 3);
* ``smoothers`` — on the cow (spot, 5,856 faces): fair, then run Blender's
  Smooth Vertices, Laplacian Smooth (Edit Mode), the Smooth and Corrective
  Smooth modifiers and implicit cotan-Laplacian smoothing until they reach
  the same Willmore energy W, and report their volume change there (bars:
  fairing ≤ 0.1 %, Smooth Vertices ≥ 5 %, Corrective Smooth ≥ 4 % lost);
* ``hole`` — a unit sphere with its 30° cap flattened onto the plane of the
  rim (the cap's own triangulation) and, separately, replaced by a polar fan
  (rings of a fan around a centre vertex); two rings (in fact all of the
  rest) fixed; max radius error of the patch against a linear biharmonic fill
  (bar ≤ 0.002);
* ``hole`` also fills the same hole as a Blender user would (Fill + Poke Faces: a one-vertex fan,
  with the best error any cone over the rim can reach; and Fill + Poke + Subdivide + Beautify
  Faces; and Grid Fill of a UV sphere's hole), each with the default tangential regulariser and
  without it (RELAX), and with the patch retriangulated first (``remeshed``:
  :class:`solvers.patch_remesh.RemeshedPatchFairing`, what the operator does in Edit Mode);
* ``sphere`` — a clean icosphere over 10 steps (radial motion, bar 1e-4·R) and perturbed
  icospheres run to convergence (radius std about the least-squares centre, bar 1e-3·R), with and
  without the tangential regulariser;
* ``drift`` — volume drift without the size constraint and behaviour
  without the line search, for context.

W is :func:`solvers.willmore.willmore_functional` (``∫H² dA − Σ K_i A_i``);
the hinge energy the solver minimises is never reported as W.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import scipy
import scipy.sparse as sp
import scipy.sparse.linalg as spla

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

import blender_session  # noqa: E402

blender_session.isolate(Path(tempfile.mkdtemp(prefix="ddg_bench_willmore_")))

import bpy  # noqa: E402
import trimesh  # noqa: E402

from solvers import geometry as geo  # noqa: E402
from solvers import measures  # noqa: E402
from solvers.mesh_checks import edge_face_incidence, validate_triangle_mesh  # noqa: E402
from solvers import patch_remesh as pr  # noqa: E402
from solvers import willmore as wm  # noqa: E402

MESHES = Path(os.environ.get("DDG_MESHES", "/work/shared/meshes"))


# --- meshes ------------------------------------------------------------------------------


def load_obj(path):
    """Positions and triangles of an OBJ (vertex indices only; polygons fanned)."""
    verts, faces = [], []
    with open(path) as fh:
        for line in fh:
            if line.startswith("v "):
                verts.append([float(t) for t in line.split()[1:4]])
            elif line.startswith("f "):
                idx = [int(t.split("/")[0]) - 1 for t in line.split()[1:]]
                faces.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
    return np.array(verts, float), np.array(faces, np.int64)


def icosphere(level):
    m = trimesh.creation.icosphere(subdivisions=level, radius=1.0)
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def normal_noise(v, f, amp, seed=0):
    rng = np.random.default_rng(seed)
    n = geo.vertex_normals(v, f)
    return v + amp * geo.mean_edge_length(v, f) * rng.standard_normal(len(v))[:, None] * n


def torus(n_major, n_minor, major=1.0, minor=0.4):
    u = 2 * np.pi * np.arange(n_major) / n_major
    w = 2 * np.pi * np.arange(n_minor) / n_minor
    uu, ww = np.meshgrid(u, w, indexing="ij")
    r = major + minor * np.cos(ww)
    v = np.stack([r * np.cos(uu), r * np.sin(uu), minor * np.sin(ww)], -1).reshape(-1, 3)
    i = np.arange(n_major * n_minor).reshape(n_major, n_minor)
    a, b = i, np.roll(i, -1, 0)
    c, d = np.roll(b, -1, 1), np.roll(i, -1, 1)
    f = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return v, f


# --- helpers -----------------------------------------------------------------------------


def best_of(fn, repeats=3):
    """Run ``fn`` ``repeats`` times; returns (result of the last run, min wall s, min cpu s, median wall s)."""
    walls, cpus, out = [], [], None
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return out, min(walls), min(cpus), float(np.median(walls))


def fair_timed(v, f, steps, step_size=1.0, **kw):
    """Construct, set up, factorise and take ``steps`` steps; returns the solver."""
    s = wm.WillmoreFairing(v, f, step_size=step_size, tolerance=0, **kw)
    s.prepare()
    for _ in range(steps):
        s.step()
    return s


def laplacian_smoothing(v, f, steps, step_size=1.0):
    """Implicit cotan-Laplacian (mean-curvature) smoothing, (M + hL) x' = M x, reassembled and
    refactorised every step; ``h = step_size · h̄²`` as for the fairing. Uses the faster of scipy's
    COLAMD and symmetric minimum-degree orderings (measured on the first step)."""
    h = step_size * geo.mean_edge_length(v, f) ** 2
    x = v.copy()
    spec = None
    for k in range(steps):
        m = geo.mixed_voronoi_areas(x, f)
        a = (sp.diags(m) + h * geo.cotan_laplacian(x, f)).tocsc()
        if spec is None:
            timings = {}
            for s, opts in (("COLAMD", {}), ("MMD_AT_PLUS_A", {"SymmetricMode": True})):
                t = time.perf_counter()
                lu = spla.splu(a, permc_spec=s, options=opts)
                timings[s] = (time.perf_counter() - t, lu, opts)
            spec = min(timings, key=lambda s: timings[s][0])
            lu = timings[spec][1]
        else:
            lu = spla.splu(a, permc_spec=spec, options=timings[spec][2])
        x = lu.solve(m[:, None] * x)
    return x


def radius_error(x, mask):
    return float(np.abs(np.linalg.norm(x[mask], axis=1) - 1).max())


def biharmonic_fill(x, f, free):
    """Linear biharmonic fill: L M⁻¹ L y = 0 on the free vertices, cotan L and mixed areas of ``x``."""
    lap = geo.cotan_laplacian(x, f)
    bilap = (lap @ sp.diags(1 / geo.mixed_voronoi_areas(x, f)) @ lap).tocsr()
    fi, fx = np.flatnonzero(free), np.flatnonzero(~free)
    y = x.copy()
    y[fi] = spla.spsolve(bilap[fi][:, fi].tocsc(), -bilap[fi][:, fx] @ x[fx])
    return y


def flat_cap(level=4, cap_degrees=30.0):
    v, f = icosphere(level)
    cap = v[:, 2] > np.cos(np.radians(cap_degrees))
    rim = np.zeros(len(v), bool)
    rim[f[cap[f].any(axis=1)].ravel()] = True
    rim &= ~cap
    x = v.copy()
    x[cap, 2] = v[rim, 2].mean()
    return x, f, cap


def fan_cap(level=4, cap_degrees=30.0):
    """Remove the cap's faces and fill the rim loop with a flat polar fan: rings of the rim's vertex
    count shrinking to a centre vertex (about one ring per edge length)."""
    v, f = icosphere(level)
    cap = v[:, 2] > np.cos(np.radians(cap_degrees))
    keep = f[~cap[f].any(axis=1)]
    _, he_edge, counts = edge_face_incidence(keep)
    heads, tails = keep[:, [1, 2, 0]].ravel(), keep[:, [2, 0, 1]].ravel()
    boundary = counts[he_edge] == 1
    nxt = dict(zip(heads[boundary].tolist(), tails[boundary].tolist()))
    loop = [next(iter(nxt))]
    while nxt[loop[-1]] != loop[0]:
        loop.append(nxt[loop[-1]])
    loop = np.array(loop)
    centre = v[loop].mean(axis=0)
    n_rings = max(2, int(round(np.linalg.norm(v[loop] - centre, axis=1).mean() / geo.mean_edge_length(v, f))))
    x, faces, free = pr.fill_hole_with_rings(v, keep, loop, n_rings)
    validate_triangle_mesh(x, faces)
    return x, faces, free


# --- Blender smoothers -------------------------------------------------------------------


def blender_object(name, v, f):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(v.tolist(), [], f.tolist())
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    return obj


def evaluated_positions(obj):
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    me = ev.to_mesh()
    out = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", out)
    ev.to_mesh_clear()
    return out.reshape(-1, 3).astype(float)


SCHEDULE = [1, 2, 3, 5, 8, 12, 18, 27, 40, 60, 90, 135, 200, 300, 450, 700, 1000]


def sweep_edit_operator(v, f, op, **kwargs):
    """Apply an Edit-Mode smoothing operator with growing repeat counts; yields (iterations, positions)."""
    obj = blender_object("sweep", v, f)
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    done = 0
    for k in SCHEDULE:
        op(repeat=k - done, **kwargs)
        done = k
        obj.update_from_editmode()
        co = np.empty(3 * len(obj.data.vertices), np.float32)
        obj.data.vertices.foreach_get("co", co)
        yield k, co.reshape(-1, 3).astype(float)
    bpy.ops.object.mode_set(mode="OBJECT")
    bpy.data.objects.remove(obj)


def sweep_modifier(v, f, kind, **settings):
    obj = blender_object("sweep", v, f)
    mod = obj.modifiers.new("smooth", kind)
    for key, value in settings.items():
        setattr(mod, key, value)
    for k in SCHEDULE:
        mod.iterations = k
        yield k, evaluated_positions(obj)
    bpy.data.objects.remove(obj)


def sweep_implicit_laplacian(v, f, step_size=1.0):
    """Implicit mean-curvature flow; stops when the mesh has collapsed (non-finite or singular)."""
    x = v.copy()
    h = step_size * geo.mean_edge_length(v, f) ** 2
    for k in range(1, 201):
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = geo.mixed_voronoi_areas(x, f)
            x = spla.spsolve((sp.diags(m) + h * geo.cotan_laplacian(x, f)).tocsc(), m[:, None] * x)
        if not np.isfinite(x).all():
            yield k, x
            return
        if k in SCHEDULE or k % 25 == 0:
            yield k, x


def energy_trace(samples, f, volume0):
    """``[(iterations, W, relative volume change), ...]`` of a smoother's sweep (stops at non-finite W)."""
    trace = []
    for k, x in samples:
        with np.errstate(all="ignore"):
            w = wm.willmore_functional(x, f) if np.isfinite(x).all() else float("nan")
        trace.append((k, w, (measures.enclosed_volume(x, f) - volume0) / volume0))
        if not np.isfinite(w):
            break
    return trace


def at_level(trace, target):
    """The smoother at W = ``target``: first sample with W ≤ target, volume change interpolated in log W."""
    prev = None
    for k, w, dv in trace:
        if np.isfinite(w) and w <= target:
            out = {"reached": True, "iterations": k, "W": w, "volume_change": dv}
            if prev is not None and prev[1] > target > 0 and w > 0:
                t = (np.log(prev[1]) - np.log(target)) / (np.log(prev[1]) - np.log(w))
                out["volume_change_interpolated"] = prev[2] + t * (dv - prev[2])
            else:
                out["volume_change_interpolated"] = dv
            return out
        prev = (k, w, dv)
    finite = [t for t in trace if np.isfinite(t[1])]
    best = min(finite, key=lambda t: t[1]) if finite else (None, None, None)
    return {"reached": False, "lowest_W": best[1], "at_iterations": best[0], "volume_change_there": best[2]}


# --- the benchmarks ----------------------------------------------------------------------


def bench_icosphere():
    v, f = icosphere(4)
    x0 = normal_noise(v, f, 0.2)
    s, wall, cpu, med = best_of(lambda: fair_timed(x0, f, 10))
    s_time = wm.WillmoreFairing(x0, f)
    s_time.prepare()
    t = time.perf_counter()
    for _ in range(10):
        s_time.step()
    per_step = (time.perf_counter() - t) / 10
    return {
        "vertices": len(v), "noise": "0.2 mean edge lengths along the normals", "step_size": 1.0,
        "W_before": s.willmore_before, "W_after_10": s.willmore,
        "setup_ms": 1e3 * s_time.setup_time, "factorization_ms": 1e3 * s_time.factor_time,
        "ms_per_step": 1e3 * per_step,
        "total_10_steps_s": {"wall_best": wall, "cpu_best": cpu, "wall_median": med},
        "reference_prototype": "W ≈ 0.08 in 10 steps, 5–7 ms per step after a 14–19 ms factorisation",
    }


def bench_scaling(quick):
    out = {}
    vt, ft = torus(150, 150)
    xt = normal_noise(vt, ft, 0.2)
    s, wall, cpu, med = best_of(lambda: fair_timed(xt, ft, 16), 1 if quick else 3)
    out["torus_45k"] = {"faces": len(ft), "steps": 16, "wall_best": wall, "cpu_best": cpu, "wall_median": med,
                        "setup_s": s.setup_time, "factorization_s": s.factor_time, "steps_s": s.step_time,
                        "W_before": s.willmore_before, "W_after": s.willmore,
                        "reference": "prototype 0.7–0.9 s for 16 steps + 0.2 s factorisation; course 7.47 s + 8.77 s"}
    vi, fi = icosphere(6)
    xi = normal_noise(vi, fi, 0.2)
    si = wm.WillmoreFairing(xi, fi)
    si.prepare()
    t = time.perf_counter()
    for _ in range(5):
        si.step()
    out["icosphere_82k"] = {"faces": len(fi), "ms_per_step": 1e3 * (time.perf_counter() - t) / 5,
                            "setup_s": si.setup_time, "factorization_s": si.factor_time,
                            "reference": "prototype 95–122 ms per step"}
    path = MESHES / "nefertiti.obj"
    if path.exists():
        vn, fn = load_obj(path)
        s, wall, cpu, med = best_of(lambda: fair_timed(vn, fn, 10), 1 if quick else 3)
        out["nefertiti_100k"] = {"faces": len(fn), "steps": 10, "wall_best": wall, "cpu_best": cpu,
                                 "wall_median": med, "setup_s": s.setup_time, "factorization_s": s.factor_time,
                                 "steps_s": s.step_time, "bar_s": 3.0, "W_before": s.willmore_before,
                                 "W_after": s.willmore,
                                 "reference": "prototype: 82k faces, ~2.2 s"}
    return out


def bench_operator(quick):
    """The issue's 100k-face bar through the add-on: ``object.ddg_willmore_fair(steps=10)`` on Nefertiti.

    Installs the built extension (``make build``; ``$DDG_DIST`` honoured) and times the whole operator —
    reading the mesh, the checks, W before and after, the solve, writing the shape key — wall time,
    best and median of 3 (1 with ``--quick``).
    """
    path = MESHES / "nefertiti.obj"
    if not path.exists():
        return {"skipped": f"{path} not found"}
    blender_session.install_and_enable()
    v, f = load_obj(path)
    bpy.ops.wm.read_homefile(use_empty=True)
    me = bpy.data.meshes.new("nefertiti")
    me.vertices.add(len(v))
    me.vertices.foreach_set("co", v.astype(np.float32).ravel())
    me.loops.add(3 * len(f))
    me.loops.foreach_set("vertex_index", f.astype(np.int32).ravel())
    me.polygons.add(len(f))
    me.polygons.foreach_set("loop_start", np.arange(0, 3 * len(f), 3, dtype=np.int32))
    me.update()
    obj = bpy.data.objects.new("nefertiti", me)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    walls = []
    for _ in range(1 if quick else 3):
        t = time.perf_counter()
        result = bpy.ops.object.ddg_willmore_fair(steps=10)
        walls.append(time.perf_counter() - t)
        if result != {"FINISHED"}:
            raise SystemExit(f"ddg_willmore_fair returned {result}")
    key = me.shape_keys.key_blocks["ddg_willmore"]
    moved = np.empty(3 * len(v), np.float32)
    key.data.foreach_get("co", moved)
    return {"faces": len(f), "steps": 10, "wall_best": min(walls), "wall_median": float(np.median(walls)),
            "moved_max": float(np.abs(moved.reshape(-1, 3) - v).max()), "bar_s": 3.0,
            "load_average": os.getloadavg()}


def bench_vs_laplacian(quick):
    out = {}
    cases = [("spot", MESHES / "spot.obj"), ("nefertiti", MESHES / "nefertiti.obj")]
    for name, path in cases:
        if not path.exists() or (quick and name == "nefertiti"):
            continue
        v, f = load_obj(path)
        repeats = 1 if name == "nefertiti" else 3
        _, fair_wall, fair_cpu, _ = best_of(lambda: fair_timed(v, f, 10), repeats)
        _, lap_wall, lap_cpu, _ = best_of(lambda: laplacian_smoothing(v, f, 10), repeats)
        out[name] = {"faces": len(f), "fairing_10_steps_s": {"wall": fair_wall, "cpu": fair_cpu},
                     "laplacian_10_steps_s": {"wall": lap_wall, "cpu": lap_cpu},
                     "ratio_wall": fair_wall / lap_wall, "ratio_cpu": fair_cpu / lap_cpu, "bar": 3.0}
    return out


def bench_smoothers(quick):
    """Volume change of each smoother when it reaches the W of k fairing steps (k = 1, 2, 3, 5, 10, 20)."""
    path = MESHES / "spot.obj"
    if not path.exists():
        return {"skipped": "spot.obj not found"}
    v, f = load_obj(path)
    vol0 = measures.enclosed_volume(v, f)
    solver = wm.WillmoreFairing(v, f, step_size=1.0, tolerance=0)
    free = wm.WillmoreFairing(v, f, step_size=1.0, tolerance=0, preserve="NONE")
    levels = {}
    for k in range(1, 21):
        x = solver.step()
        y = free.step()
        if k in (1, 2, 3, 5, 10, 20):
            levels[k] = {"W": wm.willmore_functional(x, f),
                         "volume_change": (measures.enclosed_volume(x, f) - vol0) / vol0,
                         "volume_change_without_constraint": (measures.enclosed_volume(y, f) - vol0) / vol0}
    sweeps = {
        "blender_smooth_vertices": lambda: sweep_edit_operator(v, f, bpy.ops.mesh.vertices_smooth, factor=0.5),
        "blender_laplacian_smooth_edit": lambda: sweep_edit_operator(v, f, bpy.ops.mesh.vertices_smooth_laplacian),
        "blender_smooth_modifier": lambda: sweep_modifier(v, f, "SMOOTH", factor=0.5),
        "blender_corrective_smooth_modifier": lambda: sweep_modifier(
            v, f, "CORRECTIVE_SMOOTH", factor=0.5, smooth_type="SIMPLE", use_only_smooth=True),
        "implicit_cotan_laplacian": lambda: sweep_implicit_laplacian(v, f),
    }
    traces = {name: energy_trace(make(), f, vol0) for name, make in sweeps.items()}
    table = {}
    for k, level in levels.items():
        row = {"willmore_fairing": level}
        for name, trace in traces.items():
            row[name] = at_level(trace, level["W"])
        table[f"W_of_{k}_fairing_steps"] = row
    return {
        "mesh": "spot (cow), 5,856 faces, closed genus 0", "W_input": solver.willmore_before,
        "fairing": "step size 1, Preserve Volume; the other smoothers' settings are Blender's defaults "
                   "(factor 0.5 where there is one; Corrective Smooth with Only Smooth)",
        "at_equal_W": table,
        "W_traces": {name: [[k, round(w, 3), round(dv, 5)] for k, w, dv in trace] for name, trace in traces.items()},
        "bars": {"fairing_volume_change_max": 1e-3, "smooth_vertices_loss_min": 0.05, "corrective_smooth_loss_min": 0.04},
    }


def _take_filled(obj, n_before):
    """Positions ``(n, 3)``, triangles ``(m, 3)`` and the free mask of a triangulated, hole-filled Blender
    object (the vertices from index ``n_before`` on are the fill's), then delete the object."""
    me = obj.data
    co = np.empty(3 * len(me.vertices))
    me.vertices.foreach_get("co", co)
    tri = np.empty(3 * len(me.polygons), np.int64)
    me.polygons.foreach_get("vertices", tri)
    bpy.data.objects.remove(obj)
    free = np.zeros(len(me.vertices), bool)
    free[n_before:] = True
    return co.reshape(-1, 3), tri.reshape(-1, 3), free


def blender_fan(level=4, cuts=0, beautify=False, cap_degrees=30.0):
    """The hole filled as a Blender user would: delete the cap, select the open boundary, Face › Fill
    (one n-gon), Poke Faces (a fan around one centre vertex), then optionally Subdivide (``cuts``) and
    Beautify Faces, all in Edit Mode; triangulated. Returns (positions, triangles, free): the free
    vertices are the ones the fill created (the rim and everything outside stay fixed)."""
    v, f = icosphere(level)
    cap = v[:, 2] > np.cos(np.radians(cap_degrees))
    kept = np.flatnonzero(~cap)
    remap = -np.ones(len(v), np.int64)
    remap[kept] = np.arange(len(kept))
    faces = remap[f[~cap[f].any(axis=1)]]
    obj = blender_object("holed", v[kept], faces)
    n0 = len(obj.data.vertices)
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_mode(type="EDGE")
    bpy.ops.mesh.select_all(action="DESELECT")
    bpy.ops.mesh.select_non_manifold()
    bpy.ops.mesh.edge_face_add()
    bpy.ops.mesh.poke()
    if cuts:
        bpy.ops.mesh.subdivide(number_cuts=cuts)
    if beautify:
        bpy.ops.mesh.beautify_fill()
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.mesh.quads_convert_to_tris()
    bpy.ops.object.mode_set(mode="OBJECT")
    return _take_filled(obj, n0)


def blender_grid_fill(segments=32, rings=16, cap_degrees=33.75):
    """A UV sphere (``segments`` × ``rings``) with the cap above ``cap_degrees`` deleted and the hole
    Grid-Filled in Edit Mode, triangulated (beauty). Returns (positions, triangles, free): the free
    vertices are the grid's interior (the rim and everything outside stay fixed)."""
    bpy.ops.mesh.primitive_uv_sphere_add(segments=segments, ring_count=rings, radius=1.0)
    obj = bpy.context.object
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_mode(type="VERT")
    bpy.ops.mesh.select_all(action="DESELECT")
    bpy.ops.object.mode_set(mode="OBJECT")
    me = obj.data
    for v in me.vertices:
        v.select = bool(v.co.z > np.cos(np.radians(cap_degrees)) + 1e-4)
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.delete(type="VERT")
    bpy.ops.mesh.select_mode(type="EDGE")
    bpy.ops.mesh.select_all(action="DESELECT")
    bpy.ops.mesh.select_non_manifold()
    bpy.ops.object.mode_set(mode="OBJECT")
    n0 = len(obj.data.vertices)
    rim = np.array([v.select for v in obj.data.vertices])
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.fill_grid()
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.mesh.quads_convert_to_tris(quad_method="BEAUTY", ngon_method="BEAUTY")
    bpy.ops.object.mode_set(mode="OBJECT")
    co, tri, free = _take_filled(obj, n0)
    assert not rim[free[:n0]].any()
    return co, tri, free


def best_cone_error(x, f, centre):
    """Least max surface distance |‖p‖ − 1| over the triangles of a one-vertex fan, over the apex
    height on the axis (the apex itself can sit on the sphere: its vertex error can be 0)."""
    spokes = f[(f == centre).any(axis=1)]
    others = np.array([[u for u in t if u != centre] for t in spokes])
    g = np.linspace(0, 1, 41)
    uu, ww = np.meshgrid(g, g)
    keep = uu + ww <= 1
    uu, ww = uu[keep], ww[keep]

    def error(z):
        apex = np.array([0.0, 0.0, z])
        a, b = x[others[:, 0]] - apex, x[others[:, 1]] - apex
        p = apex + uu[None, :, None] * a[:, None] + ww[None, :, None] * b[:, None]
        return float(np.abs(np.linalg.norm(p, axis=2) - 1).max())

    heights = np.linspace(0.95, 1.1, 301)
    errors = [error(z) for z in heights]
    k = int(np.argmin(errors))
    return {"apex_at_pole": error(1.0), "best_apex_z": float(heights[k]), "best": errors[k]}


def bench_hole():
    out = {}
    x, f, cap = flat_cap(4)
    entry = {"fill": "the cap's own triangulation flattened onto the rim plane", "free_vertices": int(cap.sum()),
             "initial_error": radius_error(x, cap), "biharmonic_error": radius_error(biharmonic_fill(x, f, cap), cap)}
    for mode in ("REGULARIZE", "RELAX"):
        for c in (1.0, 3.0, 10.0):
            t = time.perf_counter()
            r = wm.willmore_fair(x, f, steps=300, step_size=c, fixed=~cap, tangential=mode)
            key = f"c={c:g}" if mode == "REGULARIZE" else f"RELAX c={c:g}"
            entry[key] = {"error": radius_error(r.positions, cap), "steps": r.steps, "converged": r.converged,
                          "seconds": time.perf_counter() - t}
    entry["bar"] = 0.002
    out["flat_fill"] = entry
    fills = {
        "polar_fan_fill": ("polar fan: rings of the rim's vertex count around a centre vertex (Fill, Inset "
                           "repeatedly, Poke)", fan_cap(4)),
        "one_vertex_fan": ("Blender: Fill + Poke Faces (one centre vertex)", blender_fan(4)),
        "fan_subdivided_beautified": ("Blender: Fill + Poke + Subdivide (4 cuts) + Beautify Faces",
                                      blender_fan(4, cuts=4, beautify=True)),
        "grid_fill_uv_sphere": ("Blender: UV sphere 32 × 16, cap above 33.75° deleted, Grid Fill",
                                blender_grid_fill()),
        "grid_fill_uv_sphere_64x32": ("Blender: UV sphere 64 × 32, cap above 33.75° deleted, Grid Fill",
                                      blender_grid_fill(64, 32)),
    }
    for name, (what, (x, f, free)) in fills.items():
        entry = {"fill": what, "free_vertices": int(free.sum()), "initial_error": radius_error(x, free),
                 "biharmonic_error": radius_error(biharmonic_fill(x, f, free), free)}
        for mode in ("REGULARIZE", "RELAX"):
            for c in (1.0, 3.0):
                r = wm.willmore_fair(x, f, steps=300, step_size=c, fixed=~free, tangential=mode)
                key = f"c={c:g}" if mode == "REGULARIZE" else f"RELAX c={c:g}"
                entry[key] = {"error": radius_error(r.positions, free), "steps": r.steps, "converged": r.converged}
        # the patch retriangulated (solvers.patch_remesh, the operator's default in Edit Mode)
        for c in (1.0, 3.0):
            t = time.perf_counter()
            solver = pr.RemeshedPatchFairing(x, f, free, step_size=c)
            remesh_seconds = time.perf_counter() - t
            r = solver.run(300)
            entry[f"remeshed c={c:g}"] = {
                "error": radius_error(r.positions, solver.free), "steps": r.steps, "converged": r.converged,
                "flips_during_fairing": solver.flips, "remesh_seconds": remesh_seconds,
                "seconds": time.perf_counter() - t}
        st = solver.remesh.stats
        entry["remesh"] = {k: st[k] for k in ("target_length", "min_angle_before", "min_angle_after",
                                              "patch_faces_before", "patch_faces_after", "splits", "collapses",
                                              "flips")}
        entry["remesh"]["free_vertices_after"] = int(solver.free.sum())
        entry["remesh"]["operator_retriangulates"] = bool(pr.patch_needs_remesh(x, f, free))
        if name == "one_vertex_fan":
            entry["geometric_bound"] = {
                "vertex_error_possible": 0.0,
                "surface_error_best_cone": best_cone_error(x, f, int(np.flatnonzero(free)[0])),
                "note": "the centre can sit on the sphere, but no cone over the rim is within 0.002 of it",
            }
        entry["bar"] = 0.002
        out[name] = entry
    return out


def bench_sphere():
    """Bars (1)–(2) of the tests: a clean icosphere over 10 steps (no size constraint) and perturbed
    icospheres run to convergence (radius std about the least-squares centre)."""
    v, f = icosphere(4)
    valence = np.bincount(f.ravel())
    out = {"vertices": len(v)}
    for mode in ("REGULARIZE", "RELAX"):
        s = wm.WillmoreFairing(v, f, step_size=1.0, preserve="NONE", tolerance=0, tangential=mode)
        for _ in range(10):
            x = s.step()
        radial = np.linalg.norm(x, axis=1) - 1
        out[f"clean_10_steps_{mode}"] = {"radial_mean": float(radial.mean()), "radial_max": float(np.abs(radial).max()),
                                         "valence5_radial": float(radial[valence == 5].mean())}
    hbar = geo.mean_edge_length(v, f)

    def spread(x):
        a = np.column_stack([2 * x, np.ones(len(x))])
        centre = np.linalg.lstsq(a, np.einsum("ij,ij->i", x, x), rcond=None)[0][:3]
        r = np.linalg.norm(x - centre, axis=1)
        return float(r.std() / r.mean())

    for amp, seed in ((0.1, 1), (0.1, 2), (0.2, 0), (0.2, 3)):
        x0 = v + amp * hbar * np.random.default_rng(seed).standard_normal(len(v))[:, None] * v
        row = {"initial_spread": spread(x0)}
        for mode in ("REGULARIZE", "RELAX"):
            r = wm.willmore_fair(x0, f, steps=200, tangential=mode)
            row[mode] = {"steps": r.steps, "spread": spread(r.positions), "W": r.willmore_after}
        r = wm.willmore_fair(x0, f, steps=20)
        row["REGULARIZE_20_steps"] = {"spread": spread(r.positions), "W": r.willmore_after}
        r = wm.willmore_fair(x0, f, steps=200, tolerance=1e-7)
        row["REGULARIZE_tolerance_1e-7"] = {"steps": r.steps, "spread": spread(r.positions)}
        r = wm.willmore_fair(x0, f, steps=200, adaptive_step=True)
        row["REGULARIZE_adaptive_step"] = {"steps": r.steps, "spread": spread(r.positions), "W": r.willmore_after}
        out[f"perturbed_amp{amp}_seed{seed}"] = row
    out["bars"] = {"radius_std": 1e-3, "W_abs": 0.05, "normal_move": 1e-4}
    return out


def bench_drift():
    path = MESHES / "spot.obj"
    if not path.exists():
        return {"skipped": "spot.obj not found"}
    v, f = load_obj(path)
    x0 = normal_noise(v, f, 0.3)
    out = {"mesh": "spot with 0.3 mean edge lengths of normal noise, 20 steps"}
    for c in (0.2, 100.0):
        r = wm.willmore_fair(x0, f, steps=20, step_size=c, preserve="NONE", tolerance=0)
        k = wm.willmore_fair(x0, f, steps=20, step_size=c, tolerance=0)
        out[f"c={c:g}"] = {"volume_change_without_constraint": r.volume_change,
                           "volume_change_with_constraint": k.volume_change, "W_with_constraint": k.willmore_after}
    try:
        r = wm.willmore_fair(x0, f, steps=20, step_size=5.0, preserve="NONE", tolerance=0, line_search=False,
                             max_move=0)
        out["c=5_without_line_search"] = {"volume_change": r.volume_change, "W": r.willmore_after,
                                          "hinge_energy_before": r.hinge_energy_before,
                                          "hinge_energy_after": r.hinge_energy_after}
    except FloatingPointError as exc:
        out["c=5_without_line_search"] = {"failed": str(exc)}
    r = wm.willmore_fair(x0, f, steps=20, step_size=5.0, preserve="NONE", tolerance=0)
    out["c=5_with_line_search"] = {"volume_change": r.volume_change, "W": r.willmore_after,
                                   "hinge_energy_before": r.hinge_energy_before,
                                   "hinge_energy_after": r.hinge_energy_after}
    return out


def summary(r):
    """The issue's bars next to what this run measured (``pass`` per bar)."""
    out = {}
    ico = r["icosphere"]
    out["icosphere_10_steps"] = {"W": ico["W_after_10"], "reference_W": 0.08, "ms_per_step": ico["ms_per_step"],
                                 "factorization_ms": ico["factorization_ms"], "pass": ico["W_after_10"] <= 0.08}
    ratios = {k: v["ratio_wall"] for k, v in r["vs_laplacian"].items()}
    if ratios:
        out["fairing_over_laplacian_10_steps"] = {"ratios_wall": ratios, "bar": 3.0, "pass": max(ratios.values()) <= 3.0}
    table = r["smoothers"].get("at_equal_W", {})
    level = table.get("W_of_2_fairing_steps")
    if level:
        sv = level["blender_smooth_vertices"]
        cs = level["blender_corrective_smooth_modifier"]
        fair = level["willmore_fairing"]["volume_change"]
        out["equal_W_volume_change"] = {
            "W": level["willmore_fairing"]["W"], "willmore_fairing": fair,
            "smooth_vertices": sv.get("volume_change_interpolated"), "corrective_smooth": cs.get("volume_change_interpolated"),
            "pass": bool(abs(fair) <= 1e-3 and sv.get("reached") and -sv["volume_change_interpolated"] >= 0.05
                         and cs.get("reached") and -cs["volume_change_interpolated"] >= 0.04),
        }
    hole = r["hole"]["flat_fill"]
    out["hole_fill_radius_error"] = {"c=1": hole["c=1"]["error"], "c=3": hole["c=3"]["error"],
                                     "c=10": hole["c=10"]["error"], "linear_biharmonic": hole["biharmonic_error"],
                                     "bar": 0.002, "pass": min(hole["c=1"]["error"], hole["c=3"]["error"]) <= 0.002}
    for name in ("polar_fan_fill", "one_vertex_fan", "fan_subdivided_beautified", "grid_fill_uv_sphere",
                 "grid_fill_uv_sphere_64x32"):
        e = r["hole"][name]
        best = min(e["c=1"]["error"], e["c=3"]["error"])
        remeshed = min(e["remeshed c=1"]["error"], e["remeshed c=3"]["error"])
        out[f"hole_{name}_radius_error"] = {"best_of_c=1,3": best, "remeshed_best_of_c=1,3": remeshed,
                                            "remeshed_c=3": e["remeshed c=3"]["error"], "bar": 0.002,
                                            "pass": best <= 0.002, "pass_remeshed": remeshed <= 0.002}
    sph = r["sphere"]
    clean = sph["clean_10_steps_REGULARIZE"]
    out["icosphere_10_steps_normal_move"] = {"mean": clean["radial_mean"], "max": clean["radial_max"], "bar": 1e-4,
                                             "pass_mean": abs(clean["radial_mean"]) < 1e-4,
                                             "pass_max": clean["radial_max"] < 1e-4}
    spreads = {k: v["REGULARIZE"]["spread"] for k, v in sph.items() if k.startswith("perturbed")}
    adaptive = {k: v["REGULARIZE_adaptive_step"]["spread"] for k, v in sph.items() if k.startswith("perturbed")}
    out["perturbed_icosphere_radius_std"] = {"converged": spreads, "bar": 1e-3,
                                             "pass": {k: s < 1e-3 for k, s in spreads.items()},
                                             "converged_adaptive_step": adaptive,
                                             "pass_adaptive_step": {k: s < 1e-3 for k, s in adaptive.items()}}
    nef = r["scaling"].get("nefertiti_100k")
    if nef:
        # CPU time sums all threads (numpy's BLAS may use both cores), so the bar is on wall time
        out["100k_faces_10_steps"] = {"wall_best_s": nef["wall_best"], "wall_median_s": nef["wall_median"],
                                      "process_cpu_s": nef["cpu_best"], "bar_s": 3.0, "pass": nef["wall_best"] < 3.0}
    op = r.get("operator", {})
    if "wall_best" in op:
        # the bar covers the whole operator
        out["100k_faces_10_steps_operator"] = {"wall_best_s": op["wall_best"], "wall_median_s": op["wall_median"],
                                               "bar_s": 3.0, "pass": op["wall_best"] < 3.0}
    return out


def machine():
    cpu = "unknown"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "load_average": os.getloadavg(), "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__, "blender": bpy.app.version_string}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one repetition, skip the largest baseline")
    ap.add_argument("--only", default="", help="comma-separated sections to run (e.g. hole); no summary")
    args = ap.parse_args()
    if args.only:
        result = {"benchmark": "willmore_fairing", "machine_before": machine()}
        for name in args.only.split(","):
            result[name] = {"hole": bench_hole, "sphere": bench_sphere, "drift": bench_drift,
                            "icosphere": bench_icosphere, "operator": lambda: bench_operator(False)}[name]()
        result["machine_after"] = {"load_average": os.getloadavg()}
        print(json.dumps(result, default=float))
        return
    t0 = time.perf_counter()
    result = {"benchmark": "willmore_fairing", "machine_before": machine()}
    for name, fn in (("icosphere", bench_icosphere), ("scaling", lambda: bench_scaling(args.quick)),
                     ("operator", lambda: bench_operator(args.quick)),
                     ("vs_laplacian", lambda: bench_vs_laplacian(args.quick)),
                     ("smoothers", lambda: bench_smoothers(args.quick)), ("hole", bench_hole),
                     ("sphere", bench_sphere), ("drift", bench_drift)):
        t = time.perf_counter()
        result[name] = fn()
        print(f"{name}: {time.perf_counter() - t:.1f} s", file=sys.stderr, flush=True)
    result["bars"] = summary(result)
    result["machine_after"] = {"load_average": os.getloadavg()}
    result["total_seconds"] = time.perf_counter() - t0
    print(json.dumps(result, default=float))


if __name__ == "__main__":
    main()
