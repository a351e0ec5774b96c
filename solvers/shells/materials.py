"""Shell materials in SI units and their mapping to the discrete stiffnesses (ch. 4 §3, ch. 5 §4–5).

Continuum plate/shell constants (Kirchhoff–Love, plane stress) of a sheet of
thickness ``t`` (m), Young's modulus ``E`` (Pa) and Poisson ratio ``ν``:

* bending rigidity ``D = E t³ / (12 (1 − ν²))`` (N·m), energy density ``½ D κ²``
  for a cylindrical bend of curvature ``κ``;
* stretch rigidity ``Y = E t / (1 − ν²)`` (N/m).

**Bending calibration (the rolled cylinder).** A flat sheet rolled into a
cylinder of radius ``r`` along a grid axis, vertices at their arc-length
positions, has per-hinge fold ``θ = h/r`` on the ``(n − 2)(n − 1)`` hinges
across the roll (grid spacing ``h``; the diagonals and the edges along the
roll stay flat), so with rest weights ``3|ē|²/Ā = 3`` (square grid split
along one diagonal)

    Σ_e (3|ē|²/Ā) θ_e² = 3 (n − 2)/((n − 1) r²)      (unit sheet, exactly),

and ``½ xᵀ Q̄ x = ½ · that · sinc⁴(θ/2)`` (the chords shrink by
``sinc(θ/2)``, and ``|K̄x| = 2 |chord| sin(θ/2)``). The continuum energy is
``∫ ½ D κ² dA = D/(2 r²)``, so as ``n → ∞``:

* discrete shells (ch. 4 eq. 2): ``K_θ = D / 6``  (J);
* cubic shells / IBM (ch. 5 §5): ``λ̄ = D / 3``  (J).

The same holds on rectangular grids (``3|ē|²/Ā = 3 h_y/h_x``, ``θ = κ h_x``:
energy density ``3 K_θ κ²`` for any aspect ratio), which is what the
cantilever test relies on. Hinge energies depend on the triangulation
(ch. 4 §6): other meshes (equilateral, irregular) give other constants,
within a factor of order one.

**Membrane calibration.** Edge springs ``Σ k_e (|e| − |ē|)²`` with
``k_e = (1 + ν) Y A_e/|ē|²``, ``A_e`` a third of the rest area of the
triangles at the edge: for a uniform dilation by ``ε`` the springs store
``(1 + ν) Y ε² A``, the continuum value (tested). Springs cannot represent
shear and Poisson effects independently; :class:`~.membrane.StVKMembrane`
takes (E, ν, t) directly.

**Orthotropy** (ch. 5 §4–5): :func:`orthotropic_hinge_stiffness`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .. import geometry as geo
from .. import hinges as hg
from .bending import CubicShellBending, DiscreteShellBending
from .membrane import EdgeSpringMembrane, StVKMembrane

__all__ = [
    "ShellMaterial",
    "MATERIAL_PRESETS",
    "MODELS",
    "MEMBRANES",
    "ShellEnergy",
    "build_shell_energy",
    "edge_spring_stiffness",
    "orthotropic_hinge_stiffness",
    "hinge_stiffness_factor",
]

MODELS = ("CUBIC_SHELLS", "DISCRETE_SHELLS")
MEMBRANES = ("SPRINGS", "STVK", "NONE")


def hinge_stiffness_factor(model: str) -> float:
    """Hinge stiffness per unit bending rigidity: ``λ̄ = D/3`` (cubic shells), ``K_θ = D/6`` (discrete shells)."""
    if model == "CUBIC_SHELLS":
        return 1.0 / 3.0
    if model == "DISCRETE_SHELLS":
        return 1.0 / 6.0
    raise ValueError(f"model must be one of {MODELS}, got {model!r}")


@dataclass
class ShellMaterial:
    """A homogeneous shell material in SI units.

    Attributes
    ----------
    area_density : kg/m² (lumped mass = a third of the incident area times this).
    thickness : m (the *mechanical* thickness entering ``D`` and ``Y``; for
        cloth presets an effective value, see :data:`MATERIAL_PRESETS`).
    youngs_modulus : Pa.
    poisson_ratio : dimensionless, ``0 ≤ ν < ½``.
    Y0, Y1, G01, Y01 : optional orthotropic moduli (Pa): Young's moduli along
        material axes 0 and 1, in-plane shear modulus (isotropic value
        ``E/(2(1 + ν))``) and ``Y01 = ν01 Y1 = ν10 Y0`` (isotropic ``ν E``).
        Unset ones take their isotropic values from ``E``, ``ν``. The material
        is orthotropic when any of ``Y0``, ``Y1``, ``G01``, ``Y01`` is set.
    """

    area_density: float
    thickness: float
    youngs_modulus: float
    poisson_ratio: float = 0.3
    Y0: float | None = None
    Y1: float | None = None
    G01: float | None = None
    Y01: float | None = None

    def __post_init__(self):
        for name in ("area_density", "thickness", "youngs_modulus", "poisson_ratio"):
            v = float(getattr(self, name))
            if not np.isfinite(v):
                raise ValueError(f"{name} must be finite")
            setattr(self, name, v)
        if self.area_density <= 0 or self.thickness <= 0 or self.youngs_modulus < 0:
            raise ValueError("area density and thickness must be positive, Young's modulus non-negative")
        if not 0.0 <= self.poisson_ratio < 0.5:
            raise ValueError("poisson_ratio must be in [0, 0.5)")

    @classmethod
    def from_rigidities(cls, area_density: float, bending_rigidity: float, stretch_rigidity: float,
                        poisson_ratio: float = 0.3) -> "ShellMaterial":
        """The plate with the given ``D`` (N·m) and ``Y`` (N/m): ``t = √(12 D/Y)``, ``E = Y (1 − ν²)/t``."""
        t = float(np.sqrt(12.0 * bending_rigidity / stretch_rigidity))
        return cls(area_density, t, stretch_rigidity * (1 - poisson_ratio**2) / t, poisson_ratio)

    # -- continuum constants -------------------------------------------------------------
    def bending_rigidity(self) -> float:
        """``D = E t³/(12(1 − ν²))`` in N·m."""
        return self.youngs_modulus * self.thickness**3 / (12.0 * (1.0 - self.poisson_ratio**2))

    def stretch_rigidity(self) -> float:
        """``Y = E t/(1 − ν²)`` in N/m."""
        return self.youngs_modulus * self.thickness / (1.0 - self.poisson_ratio**2)

    def shear_modulus(self) -> float:
        """Isotropic ``G = E/(2(1 + ν))`` in Pa."""
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def is_orthotropic(self) -> bool:
        return any(v is not None for v in (self.Y0, self.Y1, self.G01, self.Y01))

    def orthotropic_moduli(self) -> tuple[float, float, float, float]:
        """``(Y0, Y1, G01, Y01)`` with unset values replaced by the isotropic ones."""
        E, nu = self.youngs_modulus, self.poisson_ratio
        y0 = E if self.Y0 is None else float(self.Y0)
        y1 = E if self.Y1 is None else float(self.Y1)
        g01 = self.shear_modulus() if self.G01 is None else float(self.G01)
        y01 = nu * np.sqrt(y0 * y1) if self.Y01 is None else float(self.Y01)
        return y0, y1, g01, y01

    # -- discrete stiffnesses ------------------------------------------------------------
    def discrete_shell_hinge_stiffness(self) -> float:
        """``K_θ = D/6`` (J) of ch. 4 eq. (2), from the rolled-cylinder calibration."""
        return self.bending_rigidity() / 6.0

    def cubic_shell_hinge_stiffness(self) -> float:
        """``λ̄ = D/3`` (J) of ch. 5 §5, from the rolled-cylinder calibration."""
        return self.bending_rigidity() / 3.0

    def hinge_stiffness(self, model: str = "CUBIC_SHELLS") -> float:
        return self.bending_rigidity() * hinge_stiffness_factor(model)

    def edge_spring_stiffness(self, rest_vertices, faces) -> np.ndarray:
        """Per-edge ``k_e`` (N/m) of :func:`edge_spring_stiffness` for this material."""
        return edge_spring_stiffness(rest_vertices, faces, self.stretch_rigidity(), self.poisson_ratio)


def edge_spring_stiffness(rest_vertices, faces, stretch_rigidity: float, poisson_ratio: float = 0.3) -> np.ndarray:
    """``k_e = (1 + ν) Y A_e / |ē|²`` (N/m) per edge of :func:`solvers.geometry.unique_edges`.

    ``A_e`` is a third of the rest area of the triangles sharing the edge, so
    ``Σ A_e`` is the total area and a uniform dilation ``ε`` stores
    ``(1 + ν) Y ε² A`` — the plane-stress value (module docstring).
    """
    x = np.asarray(rest_vertices, float)
    f = np.asarray(faces, np.int64)
    edges, face_edge = geo.unique_edges(f)
    area = geo.face_areas(x, f)
    a_e = np.bincount(face_edge.ravel(), weights=np.repeat(area / 3.0, 3), minlength=len(edges))
    length2 = np.sum((x[edges[:, 1]] - x[edges[:, 0]]) ** 2, axis=1)
    return (1.0 + poisson_ratio) * stretch_rigidity * a_e / length2


def orthotropic_hinge_stiffness(rest_vertices, faces, hinges, axis_per_face_or_vector, Y0, Y1, G01, Y01,
                                thickness: float | None = None, model: str = "CUBIC_SHELLS") -> np.ndarray:
    """Orthotropic hinge stiffness ``λ̄_e`` ``(h,)`` (J), ch. 5 §4.1 and §5.

    With ``γ0`` the angle between the rest hinge edge and material axis 0
    (the axis projected into the hinge's tangent plane) and ``h = t³/12``,
    ``c = h Y0 Y1/(Y0 Y1 − Y01²)``, the directional bending rigidity is

        D_e = c Y0 sin⁴γ0 + c Y1 cos⁴γ0 + ½ (c Y01 + 2 h G01) sin²(2γ0),

    and ``λ̄_e = D_e/3`` (``model='CUBIC_SHELLS'``) or ``K_θ,e = D_e/6``
    (``'DISCRETE_SHELLS'``), the calibration of the module docstring.

    * A hinge bends *across* its edge (the edge shape operator of §4.1 has its
      curvature perpendicular to the edge): an edge perpendicular to axis 0
      (``γ0 = 90°``) gets ``c Y0``, one along axis 0 gets ``c Y1`` — which is
      why §5's formula has ``sin⁴`` on ``Y0`` where eq. (17) has ``cos⁴``.
    * Shear: with ``G01`` the physical shear modulus (isotropic ``E/(2(1+ν))``)
      the energy density (18) needs ``4 h G01 ε01²`` (engineering shear strain
      ``2ε01``), i.e. ``2hG01`` in ``λ̄``; the notes' ``2hG01 ε01²`` (and
      ``hG01`` in §5) together with their isotropic relation
      ``Y = 2(1 + ν) G01`` is not isotropic. With ``Y0 = Y1 = E``,
      ``Y01 = ν E``, ``G01 = E/(2(1 + ν))`` this gives ``D_e = D`` for every
      edge direction (tested).
    * ``thickness`` None: the moduli are taken as already integrated over the
      thickness (``h = 1``; then they are rigidities in N·m).

    ``axis_per_face_or_vector``: one ``(3,)`` vector or ``(m, 3)`` per face
    (e.g. a UV map's u direction); per hinge the axes of both faces are
    averaged (sign-aligned: an axis is a line). Where the axis is normal to
    the surface ``γ0`` is undefined and ``sin² = cos² = ½`` is used.
    """
    x = np.asarray(rest_vertices, float)
    f = np.asarray(faces, np.int64)
    if hinges is None:
        hinges = hg.hinge_stencils(f, len(x))
    axis = np.asarray(axis_per_face_or_vector, float)
    h = len(hinges)
    if axis.shape == (3,):
        a = np.broadcast_to(axis, (h, 3))
    elif axis.shape == (len(f), 3):
        a0, a1 = axis[hinges.faces[:, 0]], axis[hinges.faces[:, 1]]
        sign = np.where(np.einsum("ij,ij->i", a0, a1) < 0, -1.0, 1.0)
        a = a0 + sign[:, None] * a1
    else:
        raise ValueError(f"axis must be (3,) or (m, 3) = ({len(f)}, 3), got {axis.shape}")
    if not np.isfinite(a).all():
        raise ValueError("material axis contains NaN or infinite values")
    g = hg.hinge_geometry(x, hinges)
    nrm = g.n0 + g.n1
    nl = np.linalg.norm(nrm, axis=1)
    nrm = np.where(nl[:, None] > 1e-12, nrm / np.maximum(nl, 1e-300)[:, None], g.n0)
    at = a - np.einsum("ij,ij->i", a, nrm)[:, None] * nrm
    at_len2 = np.einsum("ij,ij->i", at, at)
    e_hat = g.e0 / g.edge_length[:, None]
    ok = at_len2 > 1e-24 * np.maximum(np.einsum("ij,ij->i", a, a), 1e-300)
    cos2 = np.where(ok, np.einsum("ij,ij->i", e_hat, at) ** 2 / np.where(ok, at_len2, 1.0), 0.5)
    cos2 = np.clip(cos2, 0.0, 1.0)
    sin2 = 1.0 - cos2
    hh = 1.0 if thickness is None else float(thickness) ** 3 / 12.0
    det = Y0 * Y1 - Y01 * Y01
    if det <= 0:
        raise ValueError("need Y0 Y1 > Y01² (positive definite orthotropic law)")
    c = hh * Y0 * Y1 / det
    rigidity = c * Y0 * sin2**2 + c * Y1 * cos2**2 + 0.5 * (c * Y01 + 2.0 * hh * G01) * (4.0 * sin2 * cos2)
    return rigidity * hinge_stiffness_factor(model)


# --- energy sums ---------------------------------------------------------------------------


class ShellEnergy:
    """Sum of shell energy terms with the common interface (membrane + bending, …).

    ``terms`` is a list of objects with ``energy``, ``gradient``,
    ``energy_and_gradient``, ``hessian`` and ``rest_hessian``; this class has
    the same methods (sums, ``rest_hessian`` cached). ``bending`` and
    ``membrane`` are the first term of each kind (or ``None``) — the bending
    term carries ``hinges``, ``rest_angles``, ``set_rest_angles``,
    ``hinge_angles`` and ``hinge_angle_gradients``.
    """

    def __init__(self, terms):
        self.terms = list(terms)
        if not self.terms:
            raise ValueError("ShellEnergy needs at least one term")
        ns = {t.n_vertices for t in self.terms}
        if len(ns) != 1:
            raise ValueError(f"terms disagree on the number of vertices: {sorted(ns)}")
        self.n_vertices = ns.pop()
        self.bending = next((t for t in self.terms if hasattr(t, "set_rest_angles")), None)
        self.membrane = next((t for t in self.terms if isinstance(t, (EdgeSpringMembrane, StVKMembrane))), None)
        self._rest_hessian = None
        self._rest_revision = None

    def energy(self, x: np.ndarray) -> float:
        return float(sum(t.energy(x) for t in self.terms))

    def gradient(self, x: np.ndarray) -> np.ndarray:
        g = self.terms[0].gradient(x).copy()
        for t in self.terms[1:]:
            g += t.gradient(x)
        return g

    def energy_and_gradient(self, x: np.ndarray):
        e, g = self.terms[0].energy_and_gradient(x)
        g = g.copy()
        for t in self.terms[1:]:
            et, gt = t.energy_and_gradient(x)
            e += et
            g += gt
        return float(e), g

    def hessian(self, x: np.ndarray) -> sp.csr_matrix:
        h = self.terms[0].hessian(x)
        for t in self.terms[1:]:
            h = h + t.hessian(x)
        return sp.csr_matrix(h)

    @property
    def rest_hessian_revision(self) -> int:
        """Changes whenever a term's constant matrix changes (cubic shells after ``set_rest_angles``)."""
        return int(sum(getattr(t, "rest_hessian_revision", 0) for t in self.terms))

    def rest_hessian(self) -> sp.csr_matrix:
        rev = self.rest_hessian_revision
        if self._rest_hessian is None or rev != self._rest_revision:
            h = self.terms[0].rest_hessian()
            for t in self.terms[1:]:
                h = h + t.rest_hessian()
            self._rest_hessian = sp.csr_matrix(h)
            self._rest_revision = rev
        return self._rest_hessian


def build_shell_energy(rest_vertices, faces, material: ShellMaterial, model: str = "CUBIC_SHELLS",
                       membrane: str = "SPRINGS", axis=None) -> ShellEnergy:
    """Membrane + bending energy of a shell made of ``material`` (the entry point of the simulation).

    ``model``: ``'CUBIC_SHELLS'`` (:class:`~.bending.CubicShellBending`, ``λ̄ = D/3``)
    or ``'DISCRETE_SHELLS'`` (:class:`~.bending.DiscreteShellBending`,
    ``K_θ = D/6``). ``membrane``: ``'SPRINGS'`` (edge springs with
    :func:`edge_spring_stiffness`), ``'STVK'`` (compression-safe StVK with
    E, ν, t) or ``'NONE'``. ``axis``: material axis 0 — a ``(3,)`` vector or
    ``(m, 3)`` per face; needed (and only used) when the material is
    orthotropic, see :func:`orthotropic_hinge_stiffness`.
    """
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    if membrane not in MEMBRANES:
        raise ValueError(f"membrane must be one of {MEMBRANES}, got {membrane!r}")
    x = np.asarray(rest_vertices, float)
    f = np.asarray(faces, np.int64)
    terms = []
    if membrane == "SPRINGS":
        terms.append(EdgeSpringMembrane(x, f, material.edge_spring_stiffness(x, f)))
    elif membrane == "STVK":
        terms.append(StVKMembrane(x, f, material.youngs_modulus, material.poisson_ratio, material.thickness))
    if material.is_orthotropic:
        if axis is None:
            raise ValueError("an orthotropic material needs a material axis (a vector or one per face)")
        hinges = hg.hinge_stencils(f, len(x))
        y0, y1, g01, y01 = material.orthotropic_moduli()
        k = orthotropic_hinge_stiffness(x, f, hinges, axis, y0, y1, g01, y01, thickness=material.thickness, model=model)
        # rigidity uses c = h Y0 Y1/(Y0 Y1 − Y01²): the isotropic limit is E t³/(12(1 − ν²)) = D
    else:
        k = material.hinge_stiffness(model)
    cls = CubicShellBending if model == "CUBIC_SHELLS" else DiscreteShellBending
    terms.append(cls(x, f, k))
    return ShellEnergy(terms)


# --- presets ---------------------------------------------------------------------------------
# Physical values, SI. Cloth is not a homogeneous plate (its bending rigidity is far below
# E t³/12 of its fibres), so the cloth presets are *effective* plates built with
# ShellMaterial.from_rigidities from a measured-order bending rigidity B and a linearised tensile
# stiffness: Kawabata (KES-FB) bending rigidities of shirting cottons are of order
# 0.05 gf·cm²/cm ≈ 5e-6 N·m and of silks of order 0.01 gf·cm²/cm ≈ 1e-6 N·m; their initial tensile
# stiffness is of order 1e4 N/m (cotton) and a few 1e3 N/m (silk); area densities 150 g/m²
# (medium cotton) and 40 g/m² (habotai silk, ~8–10 momme). The resulting mechanical thickness
# (0.08 mm, 0.06 mm) is an effective value, not the caliper thickness.
# Paper: 80 g/m² office paper, 0.1 mm thick, in-plane E ≈ 4 GPa (machine/cross-direction average
# of 2–6 GPa), ν ≈ 0.3 → D ≈ 3.7e-4 N·m (the order of measured bending stiffness of copy paper).
# Rubber: 1 mm natural-rubber sheet, E ≈ 2 MPa (small-strain, 1–5 MPa), ν → 0.49 (nearly
# incompressible), density 1100 kg/m³. Thin metal: 0.2 mm aluminium sheet, E = 69 GPa, ν = 0.33,
# density 2700 kg/m³ (handbook values).
MATERIAL_PRESETS: dict[str, ShellMaterial] = {
    "COTTON": ShellMaterial.from_rigidities(0.15, 5.0e-6, 1.0e4, 0.3),
    "SILK": ShellMaterial.from_rigidities(0.04, 1.0e-6, 3.0e3, 0.3),
    "PAPER": ShellMaterial(area_density=0.08, thickness=1.0e-4, youngs_modulus=4.0e9, poisson_ratio=0.3),
    "RUBBER": ShellMaterial(area_density=1.1, thickness=1.0e-3, youngs_modulus=2.0e6, poisson_ratio=0.49),
    "THIN_METAL": ShellMaterial(area_density=0.54, thickness=2.0e-4, youngs_modulus=69.0e9, poisson_ratio=0.33),
}
