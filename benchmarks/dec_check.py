"""Check a mesh with the DEC library: topology, d∘d, dual volumes, harmonic dimension.

Usage::

    python benchmarks/dec_check.py MESH.obj                 # triangle surface
    python benchmarks/dec_check.py --tets NODES.npy TETS.npy  # tetrahedral mesh

The last stdout line is one JSON object with exactly the keys
``V, E, F, T, euler, betti, max_abs_dd, min_dual_volume, nonpositive_duals,
harmonic_dim, build_seconds`` (issue 3's interface):

* ``max_abs_dd`` — largest |entry| of ``d_{k+1} d_k`` over all consecutive
  pairs, in integer arithmetic (0 exactly);
* ``min_dual_volume`` / ``nonpositive_duals`` — over every ⋆k's signed
  circumcentric dual volumes, boundary-truncated cells included;
* ``harmonic_dim`` — surfaces: harmonic 1-forms (2g + b − 1, or 2g if
  closed) counted from the tree–cotree generators; tets: harmonic face
  fluxes with zero boundary flux (b1), counted from the dual-tree/collapse
  generators;
* ``build_seconds`` — time to build the complex, every d and every ⋆.

OBJ surfaces are read with trimesh (``skip_materials=True``, no processing)
and vertices with identical positions are welded (texture seams split them
in OBJ files); pass ``--no-weld`` to keep the file's vertices. Lines before
the JSON give details (per-k counts, removed zero-volume tets, GF(2)
cross-check of the Betti numbers for small meshes).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from solvers.dec import SimplicialComplex, betti_numbers_gf2, harmonic_dimension  # noqa: E402


def load_obj(path: str, weld: bool = True):
    import trimesh

    mesh = trimesh.load(path, skip_materials=True, process=False)
    if isinstance(mesh, trimesh.Scene):
        mesh = trimesh.util.concatenate([g for g in mesh.geometry.values() if isinstance(g, trimesh.Trimesh)])
    v = np.asarray(mesh.vertices, dtype=float)
    f = np.asarray(mesh.faces, dtype=np.int64)
    if weld:
        v, inv = np.unique(v, axis=0, return_inverse=True)
        f = inv.reshape(-1)[f]
    return v, f


def build(kind: str, vertices, simplices):
    t0 = time.perf_counter()
    if kind == "surface":
        cx = SimplicialComplex.from_faces(simplices, vertices)
    else:
        cx = SimplicialComplex.from_tets(vertices, simplices)
    ds = [cx.d(k) for k in range(cx.dim)]
    stars = cx.hodge("circumcentric")
    _ = [stars.matrix(k) for k in range(cx.dim + 1)]
    return cx, ds, stars, time.perf_counter() - t0


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mesh", nargs="?", help="triangle surface (.obj or anything trimesh reads)")
    ap.add_argument("--tets", nargs=2, metavar=("NODES.npy", "TETS.npy"), help="tetrahedral mesh as two .npy arrays")
    ap.add_argument("--no-weld", action="store_true", help="do not weld vertices with identical positions")
    args = ap.parse_args(argv)
    if args.tets:
        vertices = np.load(args.tets[0])
        simplices = np.load(args.tets[1])
        kind = "tets"
    elif args.mesh:
        vertices, simplices = load_obj(args.mesh, weld=not args.no_weld)
        kind = "surface"
    else:
        ap.error("give MESH.obj or --tets NODES.npy TETS.npy")

    cx, ds, stars, seconds = build(kind, vertices, simplices)
    max_dd = 0
    for a, b in zip(ds[:-1], ds[1:]):
        prod = (b @ a).tocoo()
        if prod.nnz:
            max_dd = max(max_dd, int(np.abs(prod.data).max()))
    counts = list(cx.counts) + [0] * (4 - len(cx.counts))
    result = {
        "V": int(counts[0]),
        "E": int(counts[1]),
        "F": int(counts[2]),
        "T": int(counts[3]),
        "euler": int(cx.euler_characteristic),
        "betti": [int(b) for b in cx.betti_numbers],
        "max_abs_dd": int(max_dd),
        "min_dual_volume": float(stars.min_dual_volume),
        "nonpositive_duals": int(stars.n_nonpositive),
        "harmonic_dim": int(harmonic_dimension(cx)),
        "build_seconds": round(float(seconds), 4),
    }
    print(f"{kind}: {cx!r}")
    if kind == "tets":
        print(f"zero-volume tets removed: {cx.n_degenerate_removed} of {len(simplices)}")
    else:
        print(f"genus: {cx.genus}, boundary loops: {cx.boundary_components}")
    print("nonpositive duals per k:", stars.nonpositive_counts)
    print("min dual volume per k:", [float(np.min(d)) for d in stars.dual_volumes])
    if sum(cx.counts) <= 6000:
        print("betti (GF(2) elimination):", betti_numbers_gf2(cx))
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
