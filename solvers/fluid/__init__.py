"""Simplicial fluids (course notes ch. 9): tet meshes of closed domains, the volume solver, smoke,
and the same method on triangle meshes.

:mod:`.tetmesh` (BCC lattice conformed to a closed container, winding-number trim, ⋆ fallback, cache),
:mod:`.volume` (fluxes on faces, vorticity on edges, backtracked dual loops, §4), :mod:`.smoke`
(density, temperature, buoyancy, emitters), :mod:`.advection` (simplex location, second-order
velocity reconstruction, RK backtracking, loop circulation), :mod:`.surface` (§5: fluxes on edges,
vorticity on vertices; flat, periodic and curved surfaces, dye).
"""

from .tetmesh import (
    DomainError,
    TetMesh,
    check_closed_surface,
    clear_cache,
    tetrahedralize,
    tetrahedralize_box,
    winding_numbers,
)
from .volume import FluxVelocityField, TetLocator, VolumeFluid
from .smoke import Emitter, SmokeSimulation
from .advection import (
    SimplexLocator,
    backtrace,
    interpolate_vertex_field,
    loop_circulation,
    ring_pairs,
    tet_flux_normals,
    triangle_flux_normals,
    vertex_velocity_matrix,
)
from .surface import SurfaceFlowSimulation, SurfaceFluid, annulus_mesh, disc_mesh, planar_delaunay
