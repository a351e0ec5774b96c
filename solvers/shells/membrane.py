"""Membrane (in-plane stretching) energies of thin shells, ch. 4 §3 and ch. 5 §6.1.

Two models, vectorised over edges / triangles, with the shell-energy
interface of :mod:`solvers.shells` (``energy``, ``gradient``,
``energy_and_gradient``, exact ``hessian`` and constant cached
``rest_hessian`` — here the Hessian at the rest shape — as ``(3n, 3n)``
vertex-major csr matrices; positions ``(n, 3)`` in metres, energies in joules,
gradients in newtons (the force is minus the gradient)).

:class:`EdgeSpringMembrane` — the edge term of ch. 4 §3,
``W = Σ_e k_e (|e| − |ē|)² = Σ_e (k_e |ē|²)(|e|/|ē| − 1)²``: a unitless
strain, squared, times ``k_e |ē|²`` (precomputed). ``k_e`` is a surface
energy density, N/m = J/m² (the notes' "energy per unit area"); note there is
no ½. :func:`solvers.shells.materials.edge_spring_stiffness` maps (E, t, ν)
to ``k_e``.

:class:`StVKMembrane` — constant-strain triangles (the "usual constant strain
linear finite element" of ch. 5 §6.1) with the St. Venant–Kirchhoff law in
plane stress, made safe under compression (class docstring).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .. import geometry as geo
from .bending import BlockAssembler, check_shell_mesh

__all__ = ["EdgeSpringMembrane", "StVKMembrane"]


class _CachedAssembly:
    """Hessian assembly on a pattern computed at the first call (:class:`.bending.BlockAssembler`)."""

    _assembler = None

    def _assemble(self, elements, blocks):
        if self._assembler is None:
            self._assembler = BlockAssembler(elements, self.n_vertices)
        return self._assembler(blocks)


class EdgeSpringMembrane(_CachedAssembly):
    """Edge springs ``E = Σ_e k_e (|e| − |ē|)²`` (ch. 4 §3).

    Parameters
    ----------
    rest_vertices : ``(n, 3)`` rest positions (m).
    faces : ``(m, 3)`` int triangles.
    stiffness : ``k_e`` in N/m, a number or one value per edge of
        :func:`solvers.geometry.unique_edges` (``edges`` attribute).

    Gradient per edge ``2 k (|e| − |ē|) ê`` on the head, minus on the tail;
    Hessian block ``2k (êêᵀ + (1 − |ē|/|e|)(I − êêᵀ))`` (indefinite under
    compression, exact); :meth:`rest_hessian` ``= Σ 2k êêᵀ`` at rest.
    """

    def __init__(self, rest_vertices, faces, stiffness):
        x, f = check_shell_mesh(rest_vertices, faces)
        self.rest_vertices, self.faces, self.n_vertices = x, f, len(x)
        self.edges = geo.unique_edges(f)[0].astype(np.int64) if len(f) else np.zeros((0, 2), np.int64)
        self.rest_lengths = geo.edge_lengths(x, self.edges)
        if (self.rest_lengths <= 0).any():
            raise ValueError(f"{int((self.rest_lengths <= 0).sum())} edges have zero rest length (duplicate vertices?)")
        k = np.asarray(stiffness, float)
        if k.ndim == 0:
            k = np.full(len(self.edges), float(k))
        if k.shape != (len(self.edges),) or not np.isfinite(k).all() or (k < 0).any():
            raise ValueError(f"stiffness must be a non-negative number or one value per edge ({len(self.edges)})")
        self.stiffness = k
        self.stiffness_times_rest_length2 = k * self.rest_lengths**2  # k_e |ē|², J
        self._inv_rest = 1.0 / self.rest_lengths
        self._i = np.ascontiguousarray(self.edges[:, 0])
        self._j = np.ascontiguousarray(self.edges[:, 1])
        self._rest_hessian = None

    def _strain(self, x):
        d = x[self._j] - x[self._i]
        length = np.sqrt(np.einsum("ij,ij->i", d, d))
        return d, length, length * self._inv_rest - 1.0

    def energy(self, x: np.ndarray) -> float:
        _, _, s = self._strain(np.asarray(x, float))
        return float(np.dot(self.stiffness_times_rest_length2, s * s))

    def energy_and_gradient(self, x: np.ndarray):
        d, length, s = self._strain(np.asarray(x, float))
        e = float(np.dot(self.stiffness_times_rest_length2, s * s))
        with np.errstate(divide="ignore", invalid="ignore"):
            coef = 2.0 * self.stiffness_times_rest_length2 * s * self._inv_rest / length
        coef = np.where(length > 0, coef, 0.0)
        fe = coef[:, None] * d
        n = self.n_vertices
        g = np.empty((n, 3))
        for k in range(3):
            g[:, k] = np.bincount(self._j, fe[:, k], n) - np.bincount(self._i, fe[:, k], n)
        return e, g

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return self.energy_and_gradient(x)[1]

    def _blocks(self, x, rest=False):
        d, length, _ = self._strain(np.asarray(x, float))
        u = d / length[:, None]
        uu = u[:, :, None] * u[:, None, :]
        k2 = 2.0 * self.stiffness
        if rest:
            b = k2[:, None, None] * uu
        else:
            b = k2[:, None, None] * (uu + (1.0 - self.rest_lengths / length)[:, None, None] * (np.eye(3) - uu))
        blocks = np.zeros((len(b), 6, 6))
        blocks[:, :3, :3] = b
        blocks[:, 3:, 3:] = b
        blocks[:, :3, 3:] = -b
        blocks[:, 3:, :3] = -b
        return blocks

    def hessian(self, x: np.ndarray) -> sp.csr_matrix:
        return self._assemble(self.edges, self._blocks(x))

    def rest_hessian(self) -> sp.csr_matrix:
        if self._rest_hessian is None:
            self._rest_hessian = self._assemble(self.edges, self._blocks(self.rest_vertices, rest=True))
        return self._rest_hessian


class StVKMembrane(_CachedAssembly):
    """Constant-strain-triangle St. Venant–Kirchhoff membrane, compression safe (ch. 5 §6.1).

    Per triangle with rest area ``Ā``: deformation gradient ``F = [x1 − x0,
    x2 − x0] B`` (``3 × 2``; ``B`` the inverse of the rest edge matrix in an
    orthonormal frame of the rest triangle), ``C = FᵀF``, Green strain
    ``G = ½(C − I)``, area ratio ``J = |f1 × f2| = √det C``. Energy

        E = Σ Ā t [ μ G:G + ½ λ_s (tr G)²  +  κ (J − 1)² ],

    with the plane-stress Lamé constants ``μ = E/(2(1 + ν))``,
    ``λ = E ν/(1 − ν²)`` and, when ``compression_safe`` (default),
    ``κ = μ/2`` and ``λ_s = λ − 2κ``; otherwise ``κ = 0``, ``λ_s = λ`` (plain StVK).

    Why: plain StVK's stress vanishes when a triangle is squashed flat
    (``C → `` singular: the uniaxial force ``∝ s (s² − 1) → 0`` as the stretch
    ``s → 0``), and softens for all ``s < 1/√3``, so compressed cloth collapses
    instead of pushing back. The area term (Picinbono et al. 2003's remedy)
    keeps a restoring force ``2κ Ā t |∂J/∂x|`` at collapse while the energy
    stays finite (``κ`` per unit area at ``J = 0``). ``λ_s = λ − 2κ`` keeps
    the small-strain response exactly that of StVK with (E, ν): the
    linearisations of ``½ λ_s (tr G)² + κ (J − 1)²`` and ``½ λ (tr G)²`` agree
    (tested: the rest Hessians coincide). ``μ G:G + ½ λ_s (tr G)² ≥ 0`` since
    ``λ_s ≥ −μ``. A 3D membrane cannot tell an "inverted" triangle from a
    rotated one (``J ≥ 0``): a triangle pushed through itself in its plane
    is pushed further on towards the mirror image of its rest shape, which has
    the rest edge lengths; the bending energy tells the orientation.
    ``J`` is not differentiable at exactly ``J = 0`` (the energy is finite
    there; gradient and Hessian are those of the limit from ``J > 0`` with the
    normal set to zero).

    Parameters: ``youngs_modulus`` E (Pa), ``poisson_ratio`` ν ∈ [0, ½),
    ``thickness`` t (m); numbers or one value per face. Units: energy J,
    gradient N. :meth:`rest_hessian` is the exact Hessian at rest.
    """

    def __init__(self, rest_vertices, faces, youngs_modulus, poisson_ratio, thickness, compression_safe: bool = True):
        x, f = check_shell_mesh(rest_vertices, faces)
        self.rest_vertices, self.faces, self.n_vertices = x, f, len(x)
        m = len(f)

        def per_face(v, name):
            a = np.asarray(v, float)
            a = np.full(m, float(a)) if a.ndim == 0 else a
            if a.shape != (m,) or not np.isfinite(a).all():
                raise ValueError(f"{name} must be a number or one value per face")
            return a

        E = per_face(youngs_modulus, "youngs_modulus")
        nu = per_face(poisson_ratio, "poisson_ratio")
        t = per_face(thickness, "thickness")
        if (E < 0).any() or (t < 0).any() or (nu < 0).any() or (nu >= 0.5).any():
            raise ValueError("need youngs_modulus ≥ 0, thickness ≥ 0 and 0 ≤ poisson_ratio < 0.5")
        p = x[f]
        a, b = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
        n = np.cross(a, b)
        twice = np.linalg.norm(n, axis=1)
        if (twice <= 1e-14 * np.einsum("ij,ij->i", a, a)).any():
            raise ValueError(f"{int((twice <= 1e-14 * np.einsum('ij,ij->i', a, a)).sum())} faces have zero rest area")
        u1 = a / np.linalg.norm(a, axis=1)[:, None]
        u2 = np.cross(n / twice[:, None], u1)
        dm = np.zeros((m, 2, 2))
        dm[:, 0, 0] = np.einsum("ij,ij->i", a, u1)
        dm[:, 0, 1] = np.einsum("ij,ij->i", b, u1)
        dm[:, 1, 1] = np.einsum("ij,ij->i", b, u2)
        self.rest_inverse = np.linalg.inv(dm)  # B, (m, 2, 2)
        self.rest_areas = 0.5 * twice
        B = self.rest_inverse
        # ∂f_c/∂x_v = w[v, c] I3
        self._w = np.stack([-B[:, 0, :] - B[:, 1, :], B[:, 0, :], B[:, 1, :]], axis=1)  # (m, 3, 2)
        mu = E / (2 * (1 + nu))
        lam = E * nu / (1 - nu**2)
        kappa = 0.5 * mu if compression_safe else np.zeros(m)
        self.compression_safe = compression_safe
        vol = self.rest_areas * t
        self._mu, self._lam_s, self._kappa = vol * mu, vol * (lam - 2 * kappa), vol * kappa
        self._corners = [np.ascontiguousarray(f[:, k]) for k in range(3)]
        self._scatter = sp.csr_matrix((np.ones(3 * m), (np.concatenate(self._corners), np.arange(3 * m))),
                                      shape=(len(x), 3 * m))
        self._rest_hessian = None

    def _state(self, x):
        """Deformation-gradient columns, Green strain, area ratio and per-face energy at ``x``."""
        x = np.asarray(x, float)
        p0, p1, p2 = (np.take(x, c, axis=0) for c in self._corners)
        a, b = p1 - p0, p2 - p0
        B = self.rest_inverse
        f1 = a * B[:, 0, 0, None] + b * B[:, 1, 0, None]  # F = [a, b] B
        f2 = a * B[:, 0, 1, None] + b * B[:, 1, 1, None]
        g11 = 0.5 * (_rowdot(f1, f1) - 1.0)
        g12 = 0.5 * _rowdot(f1, f2)
        g22 = 0.5 * (_rowdot(f2, f2) - 1.0)
        tr = g11 + g22
        mvec = _rowcross(f1, f2)
        J = np.sqrt(_rowdot(mvec, mvec))
        with np.errstate(divide="ignore", invalid="ignore"):
            nrm = np.where(J[:, None] > 0, mvec / J[:, None], 0.0)
        mu, ls, ka = self._mu, self._lam_s, self._kappa
        e = mu * (g11 * g11 + 2.0 * g12 * g12 + g22 * g22) + 0.5 * ls * tr * tr + ka * (J - 1.0) ** 2
        S11, S12, S22 = 2 * mu * g11 + ls * tr, 2 * mu * g12, 2 * mu * g22 + ls * tr  # 2nd Piola–Kirchhoff
        return f1, f2, J, nrm, e, (S11, S12, S22)

    def energy(self, x: np.ndarray) -> float:
        return float(self._state(x)[4].sum())

    def energy_and_gradient(self, x: np.ndarray):
        f1, f2, J, nrm, e, (S11, S12, S22) = self._state(x)
        aj = 2.0 * self._kappa * (J - 1.0)
        P1 = f1 * S11[:, None] + f2 * S12[:, None] + aj[:, None] * _rowcross(f2, nrm)  # ∂E/∂f1
        P2 = f1 * S12[:, None] + f2 * S22[:, None] + aj[:, None] * _rowcross(nrm, f1)  # ∂E/∂f2
        B = self.rest_inverse
        g1 = P1 * B[:, 0, 0, None] + P2 * B[:, 0, 1, None]  # vertex 1 (f_c = a B[0, c] + b B[1, c])
        g2 = P1 * B[:, 1, 0, None] + P2 * B[:, 1, 1, None]  # vertex 2
        grad = self._scatter @ np.concatenate([-(g1 + g2), g1, g2])
        return float(e.sum()), grad

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return self.energy_and_gradient(x)[1]

    def hessian(self, x: np.ndarray, project: bool = False) -> sp.csr_matrix:
        """Exact Hessian (``project``: each face's 9 × 9 block with its negative eigenvalues set to zero, a
        symmetric positive semidefinite stand-in — compressed or sheared triangles make the exact one
        indefinite — for the linearly implicit step's Cholesky solve). Per face, blocks ``∂²E/∂f_c∂f_d``
        (3 × 3, c, d ∈ {1, 2})

        ``S_cd I + μ δ_cd (f1f1ᵀ + f2f2ᵀ) + μ f_d f_cᵀ + λ_s f_c f_dᵀ + 2κ (∇_cJ ∇_dJᵀ + (J − 1) ∇²_cd J)``
        with ``∇²J = (1/J) D_cᵀ(I − nnᵀ)D_d + [[0, −[n]×], [[n]×, 0]]``, ``D_1 = −[f2]×``, ``D_2 = [f1]×``;
        chained to the vertices with ``∂f_c/∂x_v = w[v, c] I``.
        """
        f1, f2, J, nrm, _, (S11, S12, S22) = self._state(x)
        m = len(f1)
        mu, ls, ka = self._mu, self._lam_s, self._kappa
        fs = (f1, f2)
        S = ((S11, S12), (S12, S22))
        eye = np.eye(3)
        ff = _outer(f1, f1) + _outer(f2, f2)
        gJ = (_rowcross(f2, nrm), _rowcross(nrm, f1))
        D = (-_skew(f2), _skew(f1))
        proj = eye - _outer(nrm, nrm)
        with np.errstate(divide="ignore", invalid="ignore"):
            invJ = np.where(J > 0, 1.0 / J, 0.0)
        sn = _skew(nrm)
        Hc = np.empty((m, 2, 2, 3, 3))
        for c in range(2):
            for d in range(2):
                h = S[c][d][:, None, None] * eye + mu[:, None, None] * _outer(fs[d], fs[c]) + ls[:, None, None] * _outer(fs[c], fs[d])
                if c == d:
                    h = h + mu[:, None, None] * ff
                hj = invJ[:, None, None] * (np.swapaxes(D[c], 1, 2) @ proj @ D[d])
                if c != d:
                    hj = hj + (-sn if c == 0 else sn)
                h = h + (2 * ka)[:, None, None] * (_outer(gJ[c], gJ[d]) + (J - 1.0)[:, None, None] * hj)
                Hc[:, c, d] = h
        blocks = np.einsum("mvc,mud,mcdkl->mvkul", self._w, self._w, Hc, optimize=True).reshape(m, 9, 9)
        if project:
            blocks = 0.5 * (blocks + np.swapaxes(blocks, 1, 2))
            values, vectors = np.linalg.eigh(blocks)
            if (values < 0).any():
                blocks = np.einsum("mij,mj,mkj->mik", vectors, np.maximum(values, 0.0), vectors, optimize=True)
        return self._assemble(self.faces, blocks)

    def rest_hessian(self) -> sp.csr_matrix:
        if self._rest_hessian is None:
            self._rest_hessian = self.hessian(self.rest_vertices)
        return self._rest_hessian


def _rowdot(a, b):
    return np.einsum("ij,ij->i", a, b)


def _rowcross(a, b):
    out = np.empty(a.shape)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _outer(a, b):
    return a[:, :, None] * b[:, None, :]


def _skew(v):
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out
