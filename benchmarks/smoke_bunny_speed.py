"""Hot smoke rising in a Stanford-bunny container: seconds per frame of the simplicial smoke (ch. 9 Fig. 1).

The course reports 0.47 s per frame for a 7K-vertex / 32K-tet bunny (Pentium 4, 2007); the
project's bar is 0.3 s per frame on this machine at one substep per frame with CFL <= 2,
including the smoke (density, temperature) advection.

The scanned bunny has holes in its base; they are closed here with one fan per hole (centroid
vertex) before meshing. The bunny is scaled to 1 m height (scene units), the emitter is a sphere
near its bottom. Prints the mesher's time and report, the per-frame time breakdown, the machine
load, and as the last line a JSON object
``{"tets", "seconds_per_frame", "cfl", "mesh_seconds", "nonpositive_star_counts", ...}``.

Run: ``.venv/bin/python benchmarks/smoke_bunny_speed.py [--frames N] [--target T] [--solver direct|cg]``.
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

import numpy as np  # noqa: E402

from solvers.fluid import Emitter, SmokeSimulation, tetrahedralize  # noqa: E402

BUNNY = Path("/work/shared/meshes/stanford-bunny.obj")


def read_obj(path):
    v, f = [], []
    with open(path) as fh:
        for line in fh:
            if line.startswith("v "):
                v.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("f "):
                idx = [int(t.split("/")[0]) for t in line.split()[1:]]
                for k in range(1, len(idx) - 1):
                    f.append([idx[0], idx[k], idx[k + 1]])
    f = np.asarray(f, dtype=np.int64)
    f = np.where(f > 0, f - 1, f + len(v))
    return np.asarray(v, dtype=float), f


def fill_holes_with_fans(v, f):
    """Close every boundary loop with a fan around its centroid; returns new (v, f)."""
    he = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    n = len(v)
    key = he[:, 0] * n + he[:, 1]
    twin = he[:, 1] * n + he[:, 0]
    open_he = he[~np.isin(key, twin)]
    nxt = {int(a): int(b) for a, b in open_he}  # boundary vertices have one outgoing open half-edge
    seen = set()
    new_v, new_f = [v], [f]
    count = len(v)
    for start in list(nxt):
        if start in seen:
            continue
        loop = [start]
        seen.add(start)
        cur = nxt[start]
        while cur != start and cur not in seen:
            loop.append(cur)
            seen.add(cur)
            cur = nxt[cur]
        loop = np.asarray(loop)
        c = v[loop].mean(axis=0)
        new_v.append(c[None])
        # open half-edge a->b belongs to a face; the fill triangle runs b->a
        a, b = loop, np.roll(loop, -1)
        new_f.append(np.stack([b, a, np.full(len(loop), count)], axis=1))
        count += 1
    return np.concatenate(new_v), np.concatenate(new_f)


def icosphere(radius, centre, level=2):
    t = (1 + 5 ** 0.5) / 2
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                  [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
                  [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
                  [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    for _ in range(level):
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        ue, inv = np.unique(e, axis=0, return_inverse=True)
        inv = inv.reshape(3, -1).T + len(v)
        v = np.concatenate([v, 0.5 * (v[ue[:, 0]] + v[ue[:, 1]])])
        a, b, c = f.T
        ab, bc, ca = inv.T
        f = np.concatenate([np.stack(x, 1) for x in ((a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca))])
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    return centre + radius * v, f


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=48)
    ap.add_argument("--target", type=int, default=34000)  # the mesher gives ~94 %: 31.9K tets
    ap.add_argument("--solver", default="direct", choices=["direct", "cg"])
    args = ap.parse_args()

    v, f = read_obj(BUNNY)
    v, f = fill_holes_with_fans(v, f)
    # Y-up scan -> Z-up (a rotation: x, -z, y), 1 m tall, base at z = 0
    v = v[:, [0, 2, 1]] * np.array([1.0, -1.0, 1.0])
    v = (v - v.min(axis=0)) / (v[:, 2].max() - v[:, 2].min())
    t0 = time.perf_counter()
    mesh = tetrahedralize(v, f, args.target)
    mesh_seconds = time.perf_counter() - t0
    rep = mesh.report
    print(f"mesher: {mesh_seconds:.2f} s, {rep['tets']} tets, {rep['vertices']} vertices")
    print("mesher report:", json.dumps(rep))

    centre = np.array([v[:, 0].mean(), v[:, 1].mean(), 0.22])
    # put the emitter inside the body: nearest tet centroid to the wanted spot
    cen = mesh.vertices[mesh.tets].mean(axis=1)
    centre = cen[np.argmin(np.linalg.norm(cen - centre, axis=1))]
    ev, ef = icosphere(0.09, centre)
    emitter = Emitter(ev, ef, rate=1.0, temperature=5.0)  # +5 K: the plume reaches ~1 m/s, CFL <= 2 over 48 frames
    t1 = time.perf_counter()
    sim = SmokeSimulation(mesh, emitters=[emitter], frame_dt=1.0 / 24.0, substeps=1, solver=args.solver)
    setup_seconds = time.perf_counter() - t1
    print(f"solver setup (matrices, factorisation): {setup_seconds:.2f} s; emitter warnings: {sim.emitter_warnings}")

    times, cpu, cfls, breakdown = [], [], [], {}
    z0 = None
    for i in range(args.frames):
        c0 = time.process_time()
        sim.step()
        cpu.append(time.process_time() - c0)
        if z0 is None:
            z0 = sim.density_centroid()  # after the first frame's emission
        st = sim.stats
        times.append(st["seconds"])
        cfls.append(st["cfl"])
        for k, val in st["timings"].items():
            breakdown[k] = breakdown.get(k, 0.0) + val
        if i % 8 == 7:
            c = sim.density_centroid()
            print(f"frame {i + 1:3d}: {st['seconds']:.3f} s, CFL {st['cfl']:.2f}, density centroid z {c[2]:.3f}")
    z1 = sim.density_centroid()
    n = len(times)
    warm = times[1:] if n > 1 else times
    spf = float(np.median(warm))
    cpu_spf = float(np.median(cpu[1:] if n > 1 else cpu))
    print("per-frame breakdown (mean s):", {k: round(val / n, 4) for k, val in breakdown.items()})
    load = os.getloadavg()
    print(f"load average: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (2 shared cores)")
    print(f"CPU time of this process per frame (median): {cpu_spf:.3f} s — less sensitive to the other users' load")
    print(f"bar: <= 0.3 s per frame at CFL <= 2 (course: 0.47 s in 2007); measured median {spf:.3f} s, "
          f"max CFL {max(cfls):.2f}; smoke rose {z1[2] - z0[2]:+.3f} m")
    out = {
        "tets": int(rep["tets"]),
        "vertices": int(rep["vertices"]),
        "seconds_per_frame": round(spf, 4),
        "seconds_per_frame_mean": round(float(np.mean(warm)), 4),
        "cpu_seconds_per_frame": round(cpu_spf, 4),
        "cfl": round(float(max(cfls)), 3),
        "mesh_seconds": round(mesh_seconds, 2),
        "setup_seconds": round(setup_seconds, 2),
        "nonpositive_star_counts": rep["nonpositive_star_counts"],
        "nonpositive_star_counts_circumcentric": rep["nonpositive_star_counts_circumcentric"],
        "barycentric_fallbacks": rep["barycentric_fallbacks"],
        "barycentric_dual_vertices": rep["barycentric_dual_vertices"],
        "frames": n,
        "density_centroid_rise_m": round(float(z1[2] - z0[2]), 4),
        "load_average_1min": round(load[0], 2),
        "meets_bar": bool(spf <= 0.3 and max(cfls) <= 2.0),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
