"""Discrete elastic rods (course notes ch. 6, Bergou et al. 2008; time stepping ch. 12).

Ropes, hair, springs and rings with bending and twist: centerline positions
are the degrees of freedom, the material frame is an angle θ per edge against
the Bishop frame and is kept quasistatic. Many rods (open or closed, any
vertex counts) live in one vectorised state.

Modules: :mod:`.topology` (index arrays), :mod:`.frames` (parallel
transport, Bishop frames, curvature binormal), :mod:`.model` (energy,
∂E/∂θ, tridiagonal Hessian, holonomy gradients, centerline forces),
:mod:`.quasistatic` (closed form and Newton for θ), :mod:`.projection`
(fast manifold projection), :mod:`.simulation` (symplectic Euler and a
linearly implicit step), :mod:`.cross_section`, :mod:`.resample`,
:mod:`.contact` (rod–rod and self-contact), :mod:`.rigid` (rigid bodies welded
to rod ends, §8), :mod:`.stiffness` (Gauss–Newton stiffness about the current
state for the implicit step), :mod:`.analysis` (validation measurements).
"""

from .contact import MeshColliders, contact_candidates, resolve_contacts, segment_closest_points
from .analysis import circle_points, fit_tanh_envelope, michell_threshold, out_of_plane_mode_amplitude, tangent_deviation
from .cross_section import rod_stiffness, section_properties
from .model import Geometry, RodModel
from .projection import fast_projection, max_strain
from .quasistatic import newton_theta, solve_theta, uniform_twist
from .resample import resample_polyline, resample_values
from .rigid import RigidBody, box_inertia, mesh_mass_properties, sphere_inertia
from .simulation import RodSimulation, wrap_angle
from .topology import RodTopology

__all__ = [
    "RodTopology",
    "RodModel",
    "Geometry",
    "RodSimulation",
    "solve_theta",
    "newton_theta",
    "uniform_twist",
    "fast_projection",
    "max_strain",
    "rod_stiffness",
    "section_properties",
    "resample_polyline",
    "resample_values",
    "RigidBody",
    "box_inertia",
    "sphere_inertia",
    "mesh_mass_properties",
    "circle_points",
    "out_of_plane_mode_amplitude",
    "michell_threshold",
    "tangent_deviation",
    "fit_tanh_envelope",
    "wrap_angle",
    "MeshColliders",
    "contact_candidates",
    "resolve_contacts",
    "segment_closest_points",
]
