"""Thin shells and cloth: discrete shells (course notes ch. 4) and cubic shells / IBM (ch. 5).

Energies (all with ``energy``, ``gradient``, ``energy_and_gradient``, exact
``hessian`` and constant ``rest_hessian``, positions ``(n, 3)``, matrices
``(3n, 3n)`` vertex-major): :mod:`.membrane` (edge springs, compression-safe
StVK), :mod:`.bending` (discrete-shell hinges, cubic shells), their sum
:class:`.materials.ShellEnergy`; :mod:`.materials` maps SI materials to the
discrete stiffnesses (:func:`.materials.build_shell_energy`, presets);
:mod:`.statics` solves for static equilibria.
"""

from .bending import CubicShellBending, DiscreteShellBending, wrap_angle
from .materials import (
    MATERIAL_PRESETS,
    ShellEnergy,
    ShellMaterial,
    build_shell_energy,
    edge_spring_stiffness,
    orthotropic_hinge_stiffness,
)
from .membrane import EdgeSpringMembrane, StVKMembrane
from .statics import static_solve

__all__ = [
    "CubicShellBending",
    "DiscreteShellBending",
    "wrap_angle",
    "EdgeSpringMembrane",
    "StVKMembrane",
    "ShellEnergy",
    "ShellMaterial",
    "MATERIAL_PRESETS",
    "build_shell_energy",
    "edge_spring_stiffness",
    "orthotropic_hinge_stiffness",
    "static_solve",
]

# dynamics (simulation, integrators, contact, forces)
from .contact import SelfCollision, ShellColliders  # noqa: E402
from .forces import WindField, lumped_masses  # noqa: E402
from .simulation import ShellInputError, ShellSimulation, ShellSimulationError  # noqa: E402

__all__ += [
    "ShellSimulation",
    "ShellInputError",
    "ShellSimulationError",
    "ShellColliders",
    "SelfCollision",
    "WindField",
    "lumped_masses",
]
