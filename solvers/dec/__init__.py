"""Discrete exterior calculus on triangle and tetrahedral meshes (course notes ch. 7, 8, 9 App. B, 11).

numpy / scipy only. Modules:

* :mod:`.complex` — :class:`SimplicialComplex`: oriented simplices, ``∂k``, ``d_k``,
  dual ``d̃`` (with boundary terms), manifold checks, χ and Betti numbers,
  zero-volume tet removal, intrinsic (edge-length) and periodic input;
* :mod:`.hodge` — signed circumcentric / barycentric dual volumes, diagonal ``⋆k``;
* :mod:`.laplacians` — cotan Laplacian ``d0ᵀ⋆1d0``, mass matrices, the 1-form
  operator of ch. 9 App. B, curl, ch. 11 property report;
* :mod:`.decomposition` — tree–cotree cohomology, harmonic bases, Hodge
  decomposition of 1-forms on surfaces, harmonic fluxes of tet meshes;
* :mod:`.whitney` — Whitney interpolation, per-triangle / per-tet vectors;
* :mod:`.lattice` — well-centred BCC tets, periodic triangle grids.

Typical use::

    from solvers.dec import SimplicialComplex, cotan_laplacian
    cx = SimplicialComplex.from_faces(faces, vertices)
    stars = cx.hodge()                 # cached HodgeStars
    L = cotan_laplacian(cx)            # = d0ᵀ ⋆1 d0
"""

from .complex import (
    NonManifoldError,
    SimplicialComplex,
    betti_numbers_gf2,
    degenerate_tets,
    gf2_rank,
    orient_tets,
    signed_tet_volumes,
)
from .decomposition import (
    HodgeDecomposition,
    cohomology_generators,
    flux_cohomology_generators,
    harmonic_basis,
    harmonic_dimension,
    harmonic_flux_basis,
    hodge_decomposition,
    homology_generators,
    spanning_forest,
)
from .hodge import (
    HodgeStars,
    barycentric_dual_volumes,
    circumcenters,
    circumcentric_dual_volumes,
    hodge_stars,
    primal_volumes,
    vertex_areas,
)
from .laplacians import (
    PROPERTIES,
    cotan_laplacian,
    curl_matrix,
    edge_weight_laplacian,
    laplacian_properties,
    mass_matrix,
    one_form_laplacian,
)
from .lattice import bcc_tets, periodic_triangle_grid, torus_surface
from .whitney import (
    barycentric_coordinates,
    barycentric_gradients,
    interpolate_form,
    simplex_corners,
    tet_vectors_from_circulations,
    tet_vectors_from_fluxes,
    triangle_vectors_from_circulations,
    triangle_vectors_from_fluxes,
    whitney_0form,
    whitney_1form,
    whitney_2form,
)

__all__ = [name for name in dir() if not name.startswith("_")]
