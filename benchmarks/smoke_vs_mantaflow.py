"""Simplicial smoke (ours) vs Blender's Mantaflow gas, in the same run (course notes ch. 9).

    .venv/bin/python benchmarks/smoke_vs_mantaflow.py [--resolution 32] [--frames 48] [--ring-frames 48]
        [--collision-frames 120]

Two scenes, each baked by both solvers:

* **plume** (cost): a box 1 m × 1 m × 1.5 m, a hot sphere (r = 0.1 m) 0.2 m
  above its floor emitting smoke for the whole bake, 24 fps. Mantaflow: a gas
  domain at ``resolution_max = --resolution`` (32 → 21 × 21 × 32 = 14 112
  cells), its defaults otherwise (adaptive steps off, no noise), cache type
  ALL in UNI format in a temporary folder, baked with ``fluid.bake_all``;
  its cost per frame is the *marginal* one, (t(F) − t(F/2)) / (F/2) between
  bakes of F and F/2 frames, so the start-up does not count against it.
  Ours: ``solvers.fluid.tetrahedralize_box`` of the same box with as many
  tets as Mantaflow has cells (``target_tets = cells``; the tet count is
  reported) and ``SmokeSimulation`` with the add-on's default buoyancy
  (α = 0.05, β = 0.02 1/K) and an emitter at +10 K, one substep per frame;
  cost per frame = wall time of ``step()`` (the tet mesh is built once per
  domain and cached, reported separately as ``tet_mesh_seconds``).
* **ring** (vortex decay): no buoyancy; a disc-shaped emitter (r = 0.15 m,
  0.06 m high, 0.3 m above the floor) pushes smoke upward at 1 m/s for the
  first 6 frames, then stops — the puff rolls up into a vortex ring that
  travels up the box. Mantaflow: ``use_initial_velocity`` with
  ``velocity_coord = (0, 0, 1)``, ``use_inflow`` keyed off at frame 7,
  ``alpha = beta = 0``, vorticity confinement 0; ours: the emitter's velocity
  and rate are set to zero after frame 6, ν = 0.

  Measure (identical for both): the velocity on the cell centres of
  Mantaflow's grid (Mantaflow: its MAC ``vel_####.uni`` cache, face values
  averaged to centres; ours: ``VolumeFluid.velocity_at`` at the same
  points), ω = curl u by central differences, ``Z(f) = Σ |ω| ΔV`` over the
  cells at least two cells from the walls. ``vorticity_kept_* = Z(last
  frame) / Z(frame 7)`` (1 = nothing lost after the puff). Diffusion spreads a
  vortex core without changing ``Σ|ω|`` much (circulation is conserved while
  the core widens), so the enstrophy ``Σ|ω|² ΔV`` and the kinetic energy
  ``½ Σ|u|² ΔV`` ratios over the same frames are reported too — those are what
  numerical viscosity removes; ``energy_all`` is the kinetic energy over every cell,
  and ours also reports its own discrete energy ``½ Σ ⋆2 U²`` (the interior-cell
  measures move when the flow moves between the walls and the interior). Every series goes to
  ``out/smoke_vs_mantaflow_vorticity.csv``, the plot (∫|ω| solid, kinetic energy
  dashed, both relative to frame 7) to ``out/smoke_vs_mantaflow_vorticity.svg``
  (and a PNG when matplotlib is installed; docs/images/ holds a copy of the SVG).

* **rings** (head-on collision, ``--collision-frames``, default 120 = 5 s): the same puff from below and,
  at the same time, one blowing down from a disc 1.2 m up: the two rings travel towards each other,
  stretch as they meet at mid-height (both measures rise until about frame 45), then their opposite
  vorticity lies side by side in the mid-plane, where a grid's numerical diffusion cancels it —
  Σ|ω| falls only through such cancellation, so this is the case that shows it. The same measures,
  ``collision_*_kept_*`` (frame 7 → last), ``collision_vorticity_peak_*`` (the largest Σ|ω| over the
  frames relative to frame 7), ``out/smoke_vs_mantaflow_collision.csv`` and ``.svg``.

Mantaflow in the ``bpy`` wheel needs ``/work/shared/tools/manta_bpy_fix.py``
(its types are built before their base classes are registered; see that
file). Each Mantaflow bake runs in a child process of this script (a second
domain in one process aborts in Mantaflow's grid cache clean-up); the JSON
of every child is read back. Prints one JSON object as the last line.
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

BOX_MIN = np.array([-0.5, -0.5, 0.0])
BOX_MAX = np.array([0.5, 0.5, 1.5])
FPS = 24
PUFF_FRAMES = 6
# the puffs of each vortex scene: (height of the disc emitter m, vertical velocity m/s)
PUFFS = {"ring": [(0.3, 1.0)], "rings": [(0.3, 1.0), (1.2, -1.0)]}
MANTA_FIX = Path(os.environ.get("DDG_MANTA_FIX", "/work/shared/tools/manta_bpy_fix.py"))


# --------------------------------------------------------------------------------------------
# Mantaflow's UNI cache


def read_uni(path):
    """A Mantaflow ``.uni`` grid → ``(dims (nx, ny, nz), array (nz, ny, nx, c) float32)``.

    The file is gzip; 4 magic bytes ``MNT3`` then the v4 header (six int32:
    dimX, dimY, dimZ, gridType, elementType, bytesPerElement; 252 bytes of
    build info; int32 dimT; uint64 timestamp = 288 bytes), then the cells,
    x fastest, single precision.
    """
    with gzip.open(path, "rb") as f:
        raw = f.read()
    if raw[:4] != b"MNT3":
        raise ValueError(f"{path}: not a MNT3 uni grid (magic {raw[:4]!r})")
    nx, ny, nz, _grid_type, _element_type, bpe = struct.unpack_from("<6i", raw, 4)
    comps = bpe // 4
    data = np.frombuffer(raw, np.float32, count=nx * ny * nz * comps, offset=4 + 288)
    return (nx, ny, nz), data.reshape(nz, ny, nx, comps)


def mac_to_centres(vel):
    """MAC velocity ``(nz, ny, nx, 3)`` (component i at the lower i-face) → cell-centred ``(nz, ny, nx, 3)``."""
    c = np.array(vel, dtype=float)
    out = c.copy()
    out[:, :, :-1, 0] = 0.5 * (c[:, :, :-1, 0] + c[:, :, 1:, 0])
    out[:, :-1, :, 1] = 0.5 * (c[:, :-1, :, 1] + c[:, 1:, :, 1])
    out[:-1, :, :, 2] = 0.5 * (c[:-1, :, :, 2] + c[1:, :, :, 2])
    return out


def flow_measures(vel, dx, margin=2):
    """Integrals over the cells ≥ ``margin`` from the walls of a cell-centred ``vel`` ``(nz, ny, nx, 3)``.

    ω = curl u by central differences; returns ``{'vorticity': Σ|ω| dx³,
    'enstrophy': Σ|ω|² dx³, 'energy': ½ Σ|u|² dx³, 'energy_all': the same over every
    cell}`` (in ``vel``'s units; only ratios are compared).
    """
    u, v, w = vel[..., 0], vel[..., 1], vel[..., 2]
    d = lambda f, axis: np.gradient(f, dx, axis=axis)  # noqa: E731  (axis 0 = z, 1 = y, 2 = x)
    wx = d(w, 1) - d(v, 0)
    wy = d(u, 0) - d(w, 2)
    wz = d(v, 2) - d(u, 1)
    m = (slice(margin, -margin),) * 3
    mag2 = (wx**2 + wy**2 + wz**2)[m]
    return {"vorticity": float(np.sqrt(mag2).sum() * dx**3), "enstrophy": float(mag2.sum() * dx**3),
            "energy": float(0.5 * (vel[m] ** 2).sum() * dx**3),
            "energy_all": float(0.5 * (vel**2).sum() * dx**3)}


def cell_centres(dims):
    nx, ny, nz = dims
    h = (BOX_MAX - BOX_MIN) / np.array([nx, ny, nz])
    zs, ys, xs = [BOX_MIN[a] + h[a] * (np.arange(n) + 0.5) for a, n in ((2, nz), (1, ny), (0, nx))]
    Z, Y, X = np.meshgrid(zs, ys, xs, indexing="ij")
    return np.stack([X, Y, Z], axis=-1), float(h.max())


# --------------------------------------------------------------------------------------------
# Mantaflow (child process)


def _smoke_inflow(obj, temperature):
    """A Fluid modifier of type FLOW on ``obj``: smoke, inflow behaviour; returns its flow settings."""
    md = obj.modifiers.new("Fluid", "FLUID")
    md.fluid_type = "FLOW"
    fs = md.flow_settings
    fs.flow_type = "SMOKE"
    fs.flow_behavior = "INFLOW"
    fs.temperature = temperature
    return fs


def manta_child(scene, frames, resolution, cache):
    """Bake one Mantaflow scene; print ``MANTA {json}`` and leave without Mantaflow's teardown."""
    sys.path.insert(0, str(MANTA_FIX.parent))
    import bpy
    import manta_bpy_fix

    bpy.ops.wm.read_homefile(use_empty=True)
    sc = bpy.context.scene
    sc.render.fps, sc.render.fps_base = FPS, 1.0
    sc.frame_start, sc.frame_end = 1, frames
    manta_bpy_fix.ensure_manta_inheritance(verbose=False)
    size = BOX_MAX - BOX_MIN
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=tuple((BOX_MIN + BOX_MAX) / 2))
    dom = bpy.context.object
    dom.scale = tuple(size)
    bpy.ops.object.transform_apply(scale=True)
    md = dom.modifiers.new("Fluid", "FLUID")
    md.fluid_type = "DOMAIN"
    ds = md.domain_settings
    ds.domain_type = "GAS"
    ds.resolution_max = resolution
    ds.cache_type = "ALL"
    ds.cache_directory = cache
    ds.cache_data_format = "UNI"
    ds.cache_frame_start, ds.cache_frame_end = 1, frames
    ds.use_adaptive_timesteps = False
    if scene in PUFFS:
        ds.alpha = 0.0
        ds.beta = 0.0
        ds.vorticity = 0.0
        for z, vz in PUFFS[scene]:
            bpy.ops.mesh.primitive_cylinder_add(radius=0.15, depth=0.06, location=(0.0, 0.0, z))
            fs = _smoke_inflow(bpy.context.object, temperature=0.0)
            fs.use_initial_velocity = True
            fs.velocity_coord = (0.0, 0.0, vz)
            fs.use_inflow = True
            fs.keyframe_insert("use_inflow", frame=PUFF_FRAMES)
            fs.use_inflow = False
            fs.keyframe_insert("use_inflow", frame=PUFF_FRAMES + 1)
    else:
        bpy.ops.mesh.primitive_ico_sphere_add(radius=0.1, subdivisions=2, location=(0.0, 0.0, 0.2))
        _smoke_inflow(bpy.context.object, temperature=1.0)
    with bpy.context.temp_override(active_object=dom, object=dom, selected_objects=[dom], scene=sc):
        t0 = time.perf_counter()
        bpy.ops.fluid.bake_all()
        seconds = time.perf_counter() - t0
    files = sorted(Path(cache, "data").glob("vel_*.uni"))
    dims = read_uni(files[0])[0] if files else None
    print("MANTA " + json.dumps({"seconds": seconds, "frames": frames, "vel_files": len(files), "dims": dims}),
          flush=True)
    os._exit(0)  # Mantaflow aborts in its grid-cache clean-up at interpreter exit


def run_manta(scene, frames, resolution, cache):
    shutil.rmtree(cache, ignore_errors=True)
    res = subprocess.run([sys.executable, __file__, "--manta-child", scene, "--frames", str(frames),
                          "--resolution", str(resolution), "--cache", cache],
                         capture_output=True, text=True, timeout=1800)
    line = [l for l in res.stdout.splitlines() if l.startswith("MANTA ")]
    if not line:
        raise RuntimeError(f"Mantaflow {scene} bake failed:\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}")
    out = json.loads(line[0][6:])
    if out["vel_files"] < frames:
        raise RuntimeError(f"Mantaflow {scene} wrote {out['vel_files']} of {frames} velocity frames")
    return out


# --------------------------------------------------------------------------------------------
# ours


def icosphere(radius, centre, subdivisions=2):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions, radius)
    return m.vertices + np.asarray(centre, float), m.faces


def cylinder(radius, height, centre, sections=24):
    import trimesh

    m = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
    return m.vertices + np.asarray(centre, float), m.faces


def ours(scene, frames, cells, dims=None):
    from solvers.fluid import Emitter, SmokeSimulation, tetrahedralize_box

    t0 = time.perf_counter()
    tm = tetrahedralize_box(BOX_MIN, BOX_MAX, cells)
    mesh_seconds = time.perf_counter() - t0
    if scene == "plume":
        emitter = Emitter(*icosphere(0.1, (0.0, 0.0, 0.2)), rate=1.0, temperature=10.0)
        sim = SmokeSimulation(tm, emitters=[emitter], frame_dt=1.0 / FPS, substeps=1)
    else:
        emitters = [Emitter(*cylinder(0.15, 0.06, (0.0, 0.0, z)), rate=1.0, temperature=0.0, velocity=(0.0, 0.0, vz))
                    for z, vz in PUFFS[scene]]
        sim = SmokeSimulation(tm, emitters=emitters, buoyancy_density=0.0, buoyancy_temperature=0.0,
                              frame_dt=1.0 / FPS, substeps=1)
    step_seconds, z, cfl, star2_energy = [], [], [], []
    if dims is not None:
        centres, dx = cell_centres(dims)
        pts = centres.reshape(-1, 3)
    for f in range(2, frames + 1):  # frame 1 is the initial state
        if scene in PUFFS and f == PUFF_FRAMES + 1:
            for emitter in emitters:
                emitter.velocity[:] = 0.0
                emitter.rate = 0.0
        t = time.perf_counter()
        sim.step()
        step_seconds.append(time.perf_counter() - t)
        star2_energy.append(sim.fluid.kinetic_energy())
        cfl.append(float(sim.stats.get("cfl", np.nan)))
        if dims is not None:
            vel = sim.fluid.velocity_at(pts).reshape(centres.shape)
            z.append(flow_measures(vel, dx))
    return {"tets": int(len(tm.tets)), "tet_mesh_seconds": mesh_seconds, "step_seconds": step_seconds,
            "vorticity": z, "max_cfl": float(np.nanmax(cfl)) if cfl else None, "star2_energy": star2_energy}


def manta_measures(cache, frames):
    """:func:`flow_measures` of Mantaflow's cached velocity per frame 2 … ``frames`` (grid units: dx = 1)."""
    return [flow_measures(mac_to_centres(read_uni(Path(cache, "data", f"vel_{f:04d}.uni"))[1]), 1.0)
            for f in range(2, frames + 1)]


def write_svg_plot(path, frames, solid, dashed, title="", marker=None, width=640, height=360):
    """A line plot as SVG text (no matplotlib in the project's environment): ``solid`` and
    ``dashed`` map labels to series ``(len(frames),)``; y from 0 to the largest finite value."""
    colours = ["#1f77b4", "#d62728"]
    left, right, top, bottom = 60, 20, 30, 45
    allv = np.concatenate([np.asarray(v, float) for v in list(solid.values()) + list(dashed.values())])
    allv = allv[np.isfinite(allv)]
    ymax = float(np.ceil(max(1.3 * allv.max(), 1.0) * 5) / 5)  # headroom for the legend
    x0, x1 = min(frames), max(frames)
    X = lambda f: left + (f - x0) / max(x1 - x0, 1) * (width - left - right)  # noqa: E731
    Y = lambda v: top + (1 - v / ymax) * (height - top - bottom)  # noqa: E731
    el = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif" '
          f'font-size="12"><rect width="100%" height="100%" fill="white"/>',
          f'<text x="{width / 2}" y="18" text-anchor="middle">{title}</text>']
    for k in range(6):
        v = ymax * k / 5
        el.append(f'<line x1="{left}" x2="{width - right}" y1="{Y(v):.1f}" y2="{Y(v):.1f}" stroke="#ddd"/>'
                  f'<text x="{left - 6}" y="{Y(v) + 4:.1f}" text-anchor="end">{v:.2f}</text>')
    for f in range(x0, x1 + 1):
        if f % 8 == 0 or f == x0:
            el.append(f'<text x="{X(f):.1f}" y="{height - bottom + 16}" text-anchor="middle">{f}</text>')
    el.append(f'<text x="{width / 2}" y="{height - 8}" text-anchor="middle">frame (24 fps)</text>')
    el.append(f'<text x="14" y="{height / 2}" text-anchor="middle" transform="rotate(-90 14 {height / 2})">'
              f'ratio to frame {marker}</text>')
    if marker is not None:
        el.append(f'<line x1="{X(marker):.1f}" x2="{X(marker):.1f}" y1="{top}" y2="{height - bottom}" stroke="grey"/>')
    el.append(f'<line x1="{left}" x2="{left}" y1="{top}" y2="{height - bottom}" stroke="black"/>'
              f'<line x1="{left}" x2="{width - right}" y1="{height - bottom}" y2="{height - bottom}" stroke="black"/>')
    ly = top + 14
    for dash, series in (("", solid), ("6,4", dashed)):
        for (label, vals), col in zip(series.items(), colours):
            pts = " ".join(f"{X(f):.1f},{Y(v):.1f}" for f, v in zip(frames, vals) if np.isfinite(v))
            el.append(f'<polyline fill="none" stroke="{col}" stroke-width="2" stroke-dasharray="{dash}" points="{pts}"/>')
            el.append(f'<line x1="{width - right - 200}" x2="{width - right - 175}" y1="{ly - 4}" y2="{ly - 4}" '
                      f'stroke="{col}" stroke-width="2" stroke-dasharray="{dash}"/>'
                      f'<text x="{width - right - 170}" y="{ly}">{label} (∫|ω|)</text>' if not dash else
                      f'<line x1="{width - right - 200}" x2="{width - right - 175}" y1="{ly - 4}" y2="{ly - 4}" '
                      f'stroke="{col}" stroke-width="2" stroke-dasharray="{dash}"/>'
                      f'<text x="{width - right - 170}" y="{ly}">{label}</text>')
            ly += 16
    el.append("</svg>")
    Path(path).write_text("\n".join(el))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--resolution", type=int, default=32)
    ap.add_argument("--frames", type=int, default=48)
    ap.add_argument("--ring-frames", type=int, default=48)
    ap.add_argument("--collision-frames", type=int, default=120)
    ap.add_argument("--manta-child")
    ap.add_argument("--cache")
    args = ap.parse_args()
    if args.manta_child:
        manta_child(args.manta_child, args.frames, args.resolution, args.cache)
        return
    tmp = Path(tempfile.mkdtemp(prefix="ddg_manta_"))
    try:
        half = max(args.frames // 2, 1)
        m_full = run_manta("plume", args.frames, args.resolution, str(tmp / "plume_full"))
        m_half = run_manta("plume", half, args.resolution, str(tmp / "plume_half"))
        dims = tuple(m_full["dims"])
        cells = int(np.prod(dims))
        manta_ms = 1000.0 * (m_full["seconds"] - m_half["seconds"]) / (args.frames - half)
        o = ours("plume", args.frames, cells)
        ours_ms = 1000.0 * float(np.mean(o["step_seconds"]))
        print(f"plume: Mantaflow {dims} = {cells} cells, {manta_ms:.1f} ms/frame (marginal; "
              f"{m_full['seconds']:.1f} s for {args.frames} frames); ours {o['tets']} tets, {ours_ms:.1f} ms/frame "
              f"(tet mesh {o['tet_mesh_seconds']:.1f} s once, max CFL {o['max_cfl']:.2f})", flush=True)
        ring_cache = str(tmp / "ring")
        m_ring = run_manta("ring", args.ring_frames, args.resolution, ring_cache)
        m_series = manta_measures(ring_cache, args.ring_frames)
        o_ring = ours("ring", args.ring_frames, cells, dims=tuple(m_ring["dims"]))
        o_series = o_ring["vorticity"]
        i0 = PUFF_FRAMES + 1 - 2  # index of frame 7 in lists that start at frame 2

        def kept(series, key):
            a, b = series[i0][key], series[-1][key]
            return b / a if a > 0 and np.isfinite(b) else float("nan")

        keys = ("vorticity", "enstrophy", "energy", "energy_all")
        kept_ours = {k: kept(o_series, k) for k in keys}
        kept_manta = {k: kept(m_series, k) for k in keys}
        for k in keys:
            print(f"ring: {k} after the puff (frame 7) → frame {args.ring_frames}: ours ×{kept_ours[k]:.3g}, "
                  f"Mantaflow ×{kept_manta[k]:.3g}", flush=True)
        print(f"ring: ours max CFL {o_ring['max_cfl']:.3g}; ours ½Σ⋆2U² frame 7 → {args.ring_frames}: "
              f"×{o_ring['star2_energy'][-1] / o_ring['star2_energy'][i0]:.3g}", flush=True)
        z_ours = [x["vorticity"] for x in o_series]
        z_manta = [x["vorticity"] for x in m_series]
        out = ROOT / "out"
        out.mkdir(exist_ok=True)
        frames = list(range(2, args.ring_frames + 1))
        with open(out / "smoke_vs_mantaflow_vorticity.csv", "w") as f:
            f.write("frame," + ",".join(f"{who}_{k}" for who in ("ours", "mantaflow") for k in keys) + "\n")
            for fr, a, b in zip(frames, o_series, m_series):
                f.write(f"{fr}," + ",".join(f"{x[k]:.6g}" for x in (a, b) for k in keys) + "\n")
        write_svg_plot(out / "smoke_vs_mantaflow_vorticity.svg", frames,
                       {"ours (simplicial, ν = 0)": np.array(z_ours) / z_ours[i0],
                        "Mantaflow": np.array(z_manta) / z_manta[i0]},
                       {"ours: enstrophy": np.array([x["enstrophy"] for x in o_series]) / o_series[i0]["enstrophy"],
                        "Mantaflow: enstrophy": np.array([x["enstrophy"] for x in m_series]) / m_series[i0]["enstrophy"]},
                       title=f"vortex-ring puff, {cells} cells / {o_ring['tets']} tets: kept after frame {PUFF_FRAMES + 1}",
                       marker=PUFF_FRAMES + 1)
        try:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt

            fig, ax = plt.subplots(figsize=(6, 3.5))
            ax.plot(frames, np.array(z_ours) / z_ours[i0], label="ours (simplicial, ν = 0)")
            ax.plot(frames, np.array(z_manta) / z_manta[i0], label="Mantaflow")
            ax.axvline(PUFF_FRAMES + 1, color="grey", lw=0.5)
            ax.set_xlabel("frame")
            ax.set_ylabel("∫|ω| / ∫|ω| at frame 7")
            ax.legend()
            fig.tight_layout()
            fig.savefig(out / "smoke_vs_mantaflow_vorticity.png", dpi=120)
        except ImportError:
            pass
        # two coaxial rings meeting head-on: their opposite vorticity meets at mid-height
        rings_cache = str(tmp / "rings")
        m_rings = run_manta("rings", args.collision_frames, args.resolution, rings_cache)
        m_col = manta_measures(rings_cache, args.collision_frames)
        o_col = ours("rings", args.collision_frames, cells, dims=tuple(m_rings["dims"]))["vorticity"]
        col_frames = list(range(2, args.collision_frames + 1))
        kept_col_ours = {k: kept(o_col, k) for k in keys}
        kept_col_manta = {k: kept(m_col, k) for k in keys}
        for k in ("vorticity", "enstrophy"):
            print(f"rings (head-on): {k} frame 7 → frame {args.collision_frames}: ours ×{kept_col_ours[k]:.3g}, "
                  f"Mantaflow ×{kept_col_manta[k]:.3g}", flush=True)
        zc_ours = np.array([x["vorticity"] for x in o_col])
        zc_manta = np.array([x["vorticity"] for x in m_col])
        write_svg_plot(out / "smoke_vs_mantaflow_collision.svg", col_frames,
                       {"ours (simplicial, ν = 0)": zc_ours / zc_ours[i0], "Mantaflow": zc_manta / zc_manta[i0]},
                       {"ours: enstrophy": np.array([x["enstrophy"] for x in o_col]) / o_col[i0]["enstrophy"],
                        "Mantaflow: enstrophy": np.array([x["enstrophy"] for x in m_col]) / m_col[i0]["enstrophy"]},
                       title=f"two rings head-on, {cells} cells: ∫|ω| and enstrophy after frame {PUFF_FRAMES + 1}",
                       marker=PUFF_FRAMES + 1)
        with open(out / "smoke_vs_mantaflow_collision.csv", "w") as f:
            f.write("frame," + ",".join(f"{who}_{k}" for who in ("ours", "mantaflow") for k in keys) + "\n")
            for fr, a, b in zip(col_frames, o_col, m_col):
                f.write(f"{fr}," + ",".join(f"{x[k]:.6g}" for x in (a, b) for k in keys) + "\n")
        result = {"tets": o["tets"], "cells": cells, "ours_ms_per_frame": round(ours_ms, 2),
                  "mantaflow_ms_per_frame": round(manta_ms, 2), "ratio": round(ours_ms / manta_ms, 3),
                  "vorticity_kept_ours": round(kept_ours["vorticity"], 4),
                  "vorticity_kept_mantaflow": round(kept_manta["vorticity"], 4),
                  "enstrophy_kept_ours": round(kept_ours["enstrophy"], 4),
                  "enstrophy_kept_mantaflow": round(kept_manta["enstrophy"], 4),
                  "energy_kept_ours": round(kept_ours["energy"], 4), "energy_kept_mantaflow": round(kept_manta["energy"], 4),
                  "energy_all_cells_kept_ours": round(kept_ours["energy_all"], 4),
                  "energy_all_cells_kept_mantaflow": round(kept_manta["energy_all"], 4),
                  "ours_star2_energy_kept": round(o_ring["star2_energy"][-1] / o_ring["star2_energy"][i0], 4),
                  "ours_ring_max_cfl": o_ring["max_cfl"],
                  "collision_vorticity_kept_ours": round(kept_col_ours["vorticity"], 4),
                  "collision_vorticity_kept_mantaflow": round(kept_col_manta["vorticity"], 4),
                  "collision_enstrophy_kept_ours": round(kept_col_ours["enstrophy"], 4),
                  "collision_enstrophy_kept_mantaflow": round(kept_col_manta["enstrophy"], 4),
                  "collision_vorticity_peak_ours": round(float(zc_ours[i0:].max() / zc_ours[i0]), 4),
                  "collision_vorticity_peak_mantaflow": round(float(zc_manta[i0:].max() / zc_manta[i0]), 4),
                  "collision_frames": args.collision_frames,
                  "tet_mesh_seconds": round(o["tet_mesh_seconds"], 2), "frames": args.frames,
                  "ring_frames": args.ring_frames, "load_average": round(os.getloadavg()[0], 2)}
        print(json.dumps(result))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
