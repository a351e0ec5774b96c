"""Time the build of every DEC operator against libigl in the same run.

Usage::

    python benchmarks/dec_build.py [--n 21] [--surface /work/shared/meshes/nefertiti.obj] [--repeat 3]

1. A body-centred-cubic tet mesh of ``n³`` cubes (``n = 21``: 105,840 tets):
   complex (with manifold checks), ``d0, d1, d2``, signed circumcentric
   ``⋆0..⋆3``, ``L0 = d0ᵀ⋆1d0``, the mass matrix, the 1-form operator of
   ch. 9 App. B and the curl; against ``igl.cotmatrix`` + ``igl.massmatrix``
   on the same tets. (In 3D libigl's cotmatrix is the FEM stiffness matrix
   and differs from the Voronoi-dual ``d0ᵀ⋆1d0``; both are timed as the
   0-form Laplacian of the mesh and their difference is printed.)
2. A real surface (default nefertiti, ~100k faces, else any mesh found in
   ``/work/shared/meshes``): complex, ``d0, d1``, ``⋆0..⋆2``, cotan
   Laplacian, mixed-Voronoi mass, 1-form operator; against
   ``igl.cotmatrix`` + ``igl.massmatrix(VORONOI)``, with the max difference
   (``L = −cotmatrix``).

Best of ``--repeat`` runs. Last stdout line: one JSON object with the times
(seconds) and the ratios ``ours / igl``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from solvers.dec import (  # noqa: E402
    SimplicialComplex,
    bcc_tets,
    cotan_laplacian,
    curl_matrix,
    mass_matrix,
    one_form_laplacian,
)


def best_of(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def dec_tets(V, T):
    cx = SimplicialComplex.from_tets(V, T)
    ds = [cx.d(k) for k in range(3)]
    st = cx.hodge()
    L0 = cotan_laplacian(cx)
    M = mass_matrix(cx, "circumcentric")
    L1 = one_form_laplacian(cx)
    C = curl_matrix(cx)
    return cx, ds, st, L0, M, L1, C


def dec_surface(V, F):
    cx = SimplicialComplex.from_faces(F, V)
    ds = [cx.d(k) for k in range(2)]
    st = cx.hodge()
    L0 = cotan_laplacian(cx)
    M = mass_matrix(cx, "mixed")
    L1 = one_form_laplacian(cx)
    return cx, ds, st, L0, M, L1


def main(argv=None):
    import igl

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=21, help="BCC cubes per axis (21 -> 105,840 tets)")
    ap.add_argument("--surface", default="/work/shared/meshes/nefertiti.obj")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    result = {}

    V, T = bcc_tets((args.n,) * 3, spacing=1.0 / args.n)
    t_ours, (cx, ds, st, L0, M, L1, C) = best_of(lambda: dec_tets(V, T), args.repeat)
    Ti = cx.oriented_top.astype(np.int64)
    t_igl, (Ci, Mi) = best_of(lambda: (igl.cotmatrix(V, Ti), igl.massmatrix(V, Ti)), args.repeat)
    t_complex, _ = best_of(lambda: SimplicialComplex.from_tets(V, T), args.repeat)
    diff_fem = abs(L0 + Ci).max()
    print(f"BCC tets: {cx!r}; complex {t_complex:.3f}s, all DEC operators {t_ours:.3f}s, "
          f"igl cotmatrix+massmatrix {t_igl:.3f}s; nonpositive duals {st.nonpositive_counts}; "
          f"max|d0ᵀ⋆1d0 + igl.cotmatrix| = {diff_fem:.3g} (Voronoi dual vs FEM, expected ≠ 0)")
    result["tets"] = int(len(T))
    result["tets_complex_s"] = round(t_complex, 4)
    result["tets_all_operators_s"] = round(t_ours, 4)
    result["tets_igl_cot_mass_s"] = round(t_igl, 4)
    result["tets_ratio_ours_over_igl"] = round(t_ours / t_igl, 3)

    surf = Path(args.surface)
    if not surf.exists():
        cands = sorted(Path("/work/shared/meshes").glob("*.obj"))
        surf = cands[0] if cands else None
    if surf is not None:
        import trimesh

        m = trimesh.load(str(surf), skip_materials=True, process=False)
        Vs = np.asarray(m.vertices, dtype=float)
        Fs = np.asarray(m.faces, dtype=np.int64)
        Vs, inv = np.unique(Vs, axis=0, return_inverse=True)
        Fs = inv.reshape(-1)[Fs]
        t_ours_s, (cs, dss, sts, L0s, Ms, L1s) = best_of(lambda: dec_surface(Vs, Fs), args.repeat)
        t_lap_only, _ = best_of(lambda: cotan_laplacian(SimplicialComplex.from_faces(Fs, Vs, check=False)), args.repeat)
        t_igl_s, (Cs, Mis) = best_of(
            lambda: (igl.cotmatrix(Vs, Fs), igl.massmatrix(Vs, Fs, igl.MASSMATRIX_TYPE_VORONOI)), args.repeat)
        dl = abs(L0s + Cs).max()
        dl_rel = dl / abs(Cs).max()
        dm = np.abs(Ms.diagonal() - Mis.diagonal()).max()
        print(f"surface {surf.name}: {cs!r}; all DEC operators {t_ours_s:.3f}s "
              f"(complex w/o checks + cotan L {t_lap_only:.3f}s), igl cotmatrix+massmatrix {t_igl_s:.3f}s; "
              f"max|L + igl.cotmatrix| = {dl:.3g} ({dl_rel:.2g} of max|L|), max|mass - igl voronoi| = {dm:.3g}; "
              f"nonpositive duals {sts.nonpositive_counts}")
        result["surface"] = surf.name
        result["surface_faces"] = int(len(Fs))
        result["surface_all_operators_s"] = round(t_ours_s, 4)
        result["surface_cotan_only_s"] = round(t_lap_only, 4)
        result["surface_igl_cot_mass_s"] = round(t_igl_s, 4)
        result["surface_ratio_ours_over_igl"] = round(t_ours_s / t_igl_s, 3)
        result["surface_max_abs_L_plus_igl"] = float(dl)
        result["surface_rel_L_plus_igl"] = float(dl_rel)
        result["surface_max_abs_mass_diff"] = float(dm)
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
