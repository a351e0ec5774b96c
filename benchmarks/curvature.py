"""Curvature analysis: DDG Physics vs libigl on real meshes, in the same run.

    .venv/bin/python benchmarks/curvature.py [MESH.obj ...]

For each mesh: time of ``solvers.curvature.analyze_mesh`` (validation, mixed
areas, K, H, all measures, Willmore energy) and of the pointwise quantities
alone, against libigl's ``cotmatrix`` + ``massmatrix(VORONOI)`` +
``gaussian_curvature`` + mean curvature from ``-L x / M`` (what a Python user
would otherwise write), the Gauss–Bonnet residual of both, and the max
difference of H and K. Defaults to the meshes in ../shared/meshes (icospheres
if that folder is absent). Prints one JSON object as its last line.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import trimesh  # noqa: E402  (icospheres when no meshes are given)

from solvers import curvature, geometry, measures  # noqa: E402


def best_of(fn, repeat=3):
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def ours_analyze(v, f):
    geometry.clear_caches()  # time a cold run
    return curvature.analyze_mesh(v, f)


def ours_pointwise(v, f):
    geometry.clear_caches()
    return curvature.mean_curvature(v, f), curvature.gaussian_curvature(v, f)


def igl_pointwise(v, f):
    import igl
    import scipy.sparse as sp

    L = igl.cotmatrix(v, f)
    M = igl.massmatrix(v, f, igl.MASSMATRIX_TYPE_VORONOI)
    m = M.diagonal()
    hn = -(L @ v) / (2 * m[:, None])
    n = igl.per_vertex_normals(v, f)
    H = np.einsum("ij,ij->i", hn, n)
    K = igl.gaussian_curvature(v, f) / m
    return H, K


def load(path):
    with open(path) as fh:  # plain OBJ reader: positions and (triangulated) faces only
        lines = [ln.split() for ln in fh if ln.startswith(("v ", "f "))]
    v = np.array([[float(x) for x in ln[1:4]] for ln in lines if ln[0] == "v"])
    polys = [[int(t.split("/")[0]) - 1 for t in ln[1:]] for ln in lines if ln[0] == "f"]
    f = np.array([[p[0], p[i], p[i + 1]] for p in polys for i in range(1, len(p) - 1)], np.int64)
    # merge exact duplicate positions (OBJ seams), as Blender's Merge by Distance would
    uniq, inv = np.unique(v, axis=0, return_inverse=True)
    f = inv.ravel()[f]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])
    return uniq, f[keep]


def main(argv):
    paths = [Path(p) for p in argv] or sorted((ROOT.parent / "shared" / "meshes").glob("*.obj"))
    cases = []
    if not paths:
        for lvl in (4, 6):
            m = trimesh.creation.icosphere(lvl)
            cases.append((f"icosphere{lvl}", np.asarray(m.vertices), np.asarray(m.faces)))
    for p in paths:
        v, f = load(p)
        cases.append((p.stem, v, f))
    results = []
    for name, v, f in cases:
        row = {"mesh": name, "vertices": int(len(v)), "faces": int(len(f))}
        try:
            t_all, res = best_of(lambda: ours_analyze(v, f))
        except ValueError as exc:
            row["error"] = str(exc)
            results.append(row)
            print(json.dumps(row), flush=True)
            continue
        t_ours, (H, K) = best_of(lambda: ours_pointwise(v, f))
        t_igl, (Hi, Ki) = best_of(lambda: igl_pointwise(v, f))
        A = geometry.mixed_voronoi_areas(v, f)
        chi = measures.euler_characteristic(f, len(v))
        row.update(
            analyze_seconds=t_all,
            pointwise_seconds=t_ours,
            igl_pointwise_seconds=t_igl,
            speed_ratio_vs_igl=t_igl / t_ours,
            gauss_bonnet_residual=abs(math.fsum(K * A) - 2 * math.pi * chi),
            igl_gauss_bonnet_residual=abs(math.fsum(Ki * A) - 2 * math.pi * chi),
            max_abs_H_diff_vs_igl_interior=float(np.abs(H - Hi)[~curvature.boundary_vertex_mask(f, len(v))].max()),
            euler_characteristic=chi,
            genus=res.measures["genus"],
            boundary_loops=res.measures["boundary_loops"],
        )
        results.append(row)
        print(json.dumps(row), flush=True)
    print(json.dumps({"benchmark": "curvature", "cases": results}))


if __name__ == "__main__":
    main(sys.argv[1:])
