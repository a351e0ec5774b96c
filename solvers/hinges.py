"""Hinge stencils of a triangle mesh and the isometric bending model (course notes ch. 5).

A *hinge* is an interior edge with its two triangles (ch. 5 Fig. 2). In local
indices the hinge of edge ``e0`` has vertices

* ``x0``, ``x1`` — the edge, ``e0 = x1 − x0`` (the direction in which the first
  triangle traverses it);
* ``x2`` — the third vertex of ``T0 = (x0, x1, x2)`` (counter-clockwise);
* ``x3`` — the third vertex of ``T1 = (x0, x3, x1)`` (counter-clockwise: it
  traverses the edge from ``x1`` to ``x0``),

and edge vectors ``e1 = x2 − x0``, ``e2 = x3 − x0``, ``e3 = x2 − x1``,
``e4 = x3 − x1``. ``α_0j`` is the angle between ``e0`` and ``e_j``: ``α01``
and ``α03`` are the angles of ``T0`` at ``x0`` and ``x1``, ``α02`` and ``α04``
those of ``T1`` at ``x0`` and ``x1``; ``c_0j = cot α_0j``.

Everything here is vectorised over hinges (arrays of shape ``(h, …)``) and is
shared by the Willmore fairing solver and the (future) discrete-shell solver:

* :func:`hinge_stencils` — connectivity, once per mesh;
* :func:`hinge_cotangents`, :func:`hinge_k_vectors`, :func:`hinge_areas` —
  the rest-state ("barred") quantities of ch. 5 §5;
* :func:`assemble_q_matrix` — the constant matrix ``Q̄ = Σ (3λ̄/Ā) K̄ᵀK̄``;
* :func:`hinge_geometry`, :func:`dihedral_angle_gradients`,
  :func:`edge_area_ratio_gradients` — the ingredients of the fully nonlinear
  hinge forces of ch. 5 App. C, per hinge, written out here from first
  principles and checked against finite differences in
  ``tests/solvers/test_hinges.py`` (the reference the fast assembly in
  :mod:`solvers.willmore` is tested against);
* :func:`nested_dissection_order` and :class:`SymmetricFactor` — the
  one-time factorisation of ``I + hQ̄`` (ch. 5 §6–7 "prefactored").

Sign convention of the dihedral angle ``θ``: the angle between the unit
normals ``n0`` of ``T0`` and ``n1`` of ``T1``, in ``(−π, π]``, positive where the
surface turns away from its normal (convex), as
:func:`solvers.curvature.dihedral_angles`. The notes' ``θ`` has the opposite
sign (their ``∇_{x2} θ = +|e0| n0 / (2 A(T0))``); energies use ``cos θ`` and
forces ``sin θ ∇θ``, which do not depend on the sign.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from . import geometry as geo
from .mesh_checks import edge_face_incidence

__all__ = [
    "HingeStencils",
    "hinge_stencils",
    "hinge_cotangents",
    "hinge_k_vectors",
    "hinge_areas",
    "assemble_q_matrix",
    "HingeCornerTables",
    "HingeGeometry",
    "hinge_geometry",
    "dihedral_angle_gradients",
    "edge_area_ratio_gradients",
    "scatter_hinge_vectors",
    "stencil_pairs",
    "nested_dissection_order",
    "SymmetricFactor",
]


@dataclass(frozen=True)
class HingeStencils:
    """Connectivity of the interior edges (hinges) of a manifold triangle mesh.

    Attributes
    ----------
    vertices : ``(h, 4)`` int, ``(x0, x1, x2, x3)`` per hinge (module docstring).
    faces : ``(h, 2)`` int, the triangles ``(T0, T1)``.
    edges : ``(h,)`` int, index of the hinge's edge in ``edge_face_incidence(faces)[0]``
        (the same order as :func:`solvers.geometry.unique_edges`).
    corners : ``(h, 4)`` int, corner index ``k`` inside its face of ``x0`` and
        ``x1`` in ``T0`` and of ``x0`` and ``x1`` in ``T1`` — used to pick the
        per-corner cotangents ``(c01, c03, c02, c04)``.
    n_vertices : number of mesh vertices (the size of assembled matrices).
    """

    vertices: np.ndarray
    faces: np.ndarray
    edges: np.ndarray
    corners: np.ndarray
    n_vertices: int

    def __len__(self) -> int:
        return len(self.vertices)


def hinge_stencils(faces: np.ndarray, n_vertices: int | None = None) -> HingeStencils:
    """Build the hinge stencil of every edge shared by exactly two triangles.

    ``faces`` ``(m, 3)`` int, consistently wound (validate first with
    :func:`solvers.mesh_checks.validate_triangle_mesh`). Boundary edges have
    no hinge. Vectorised: one ``np.unique`` over the half-edges.
    """
    faces = np.asarray(faces, np.int64)
    n = int(faces.max()) + 1 if n_vertices is None else int(n_vertices)
    _, he_edge, counts = edge_face_incidence(faces)
    interior = counts[he_edge] == 2
    he = np.flatnonzero(interior)
    he = he[np.argsort(he_edge[he], kind="stable")]
    a, b = he[0::2], he[1::2]  # the two half-edges of each interior edge
    fa, ka = a // 3, a % 3
    fb, kb = b // 3, b % 3
    # Half-edge 3f+k runs from corner k+1 to corner k+2 of face f (opposite corner k).
    ka1, ka2 = (ka + 1) % 3, (ka + 2) % 3
    kb1, kb2 = (kb + 1) % 3, (kb + 2) % 3
    x0 = faces[fa, ka1]
    x1 = faces[fa, ka2]
    x2 = faces[fa, ka]
    x3 = faces[fb, kb]
    # In T1 the half-edge runs x1 -> x0: corner kb+1 is x1, kb+2 is x0.
    return HingeStencils(
        vertices=np.stack([x0, x1, x2, x3], axis=1),
        faces=np.stack([fa, fb], axis=1),
        edges=he_edge[a],
        corners=np.stack([ka1, ka2, kb2, kb1], axis=1),  # x0@T0, x1@T0, x0@T1, x1@T1
        n_vertices=n,
    )


def hinge_cotangents(vertices: np.ndarray, faces: np.ndarray, hinges: HingeStencils) -> np.ndarray:
    """Cotangents ``(h, 4)`` = ``(c01, c02, c03, c04)`` of the hinge angles (ch. 5 §5).

    ``c01``/``c03``: angles of ``T0`` at ``x0``/``x1``; ``c02``/``c04``: angles
    of ``T1`` at ``x0``/``x1``. Dimensionless.
    """
    cot = geo.corner_cotangents(np.asarray(vertices, float), faces)
    fa, fb = hinges.faces[:, 0], hinges.faces[:, 1]
    k = hinges.corners
    c01 = cot[fa, k[:, 0]]
    c03 = cot[fa, k[:, 1]]
    c02 = cot[fb, k[:, 2]]
    c04 = cot[fb, k[:, 3]]
    return np.stack([c01, c02, c03, c04], axis=1)


def hinge_k_vectors(cotangents: np.ndarray) -> np.ndarray:
    """The hinge vectors ``K̄ = (c03 + c04, c01 + c02, −c01 − c03, −c02 − c04)`` ``(h, 4)`` (ch. 5 §5).

    ``cotangents`` as returned by :func:`hinge_cotangents`. For positions
    ``x`` of the stencil, ``K̄ · x = t0⁽⁰⁾ + t0⁽¹⁾``, the sum of the two outward
    edge perpendiculars of ch. 5 eqs. (6)–(7) (length ``|e0|`` each): it
    vanishes on a flat hinge and has length ``2|e0| sin(θ/2)`` on a hinge bent
    isometrically by ``θ``. Entries sum to zero (translations are in the kernel).
    """
    c01, c02, c03, c04 = cotangents.T
    return np.stack([c03 + c04, c01 + c02, -c01 - c03, -c02 - c04], axis=1)


def hinge_areas(vertices: np.ndarray, faces: np.ndarray, hinges: HingeStencils) -> np.ndarray:
    """Combined area ``A = A(T0) + A(T1)`` ``(h,)`` of each hinge, in length²."""
    area = geo.face_areas(np.asarray(vertices, float), faces)
    return area[hinges.faces[:, 0]] + area[hinges.faces[:, 1]]


def assemble_q_matrix(hinges: HingeStencils, k_vectors: np.ndarray, areas: np.ndarray,
                      stiffness: np.ndarray | float = 1.0) -> sp.csr_matrix:
    """The constant isometric-bending matrix ``Q̄`` ``(n, n)`` (ch. 5 §5, "One-time Matrix Assembly").

    ``Q̄ = Σ_i P_iᵀ Q̄_i P_i`` with the 4×4 hinge blocks ``Q̄_i = (3 λ̄_i / Ā_i) K̄_iᵀ K̄_i``;
    ``k_vectors`` ``(h, 4)`` from :func:`hinge_k_vectors`, ``areas`` ``(h,)``
    rest hinge areas, ``stiffness`` ``λ̄`` per hinge or one number.

    Symmetric positive semidefinite, units 1/length² (``λ̄`` dimensionless);
    constants are in its kernel. Acting on each coordinate, ``½ xᵀ Q̄ x`` is
    the plate energy ``Σ 3|ē|²/Ā (1 − cos θ)`` on isometric deformations of a
    flat rest state, and ``Q̄`` is its Hessian with respect to the normal
    coordinate there (``tests/solvers/test_hinges.py``).
    """
    n = hinges.n_vertices
    w = 3.0 * np.broadcast_to(np.asarray(stiffness, float), areas.shape) / areas
    # Q̄ = Kᵀ diag(w) K with K the (h × n) matrix of the hinge vectors: a sparse product is
    # several times faster than summing 16 triplets per hinge.
    rows = np.repeat(np.arange(len(areas)), 4)
    k = sp.csr_matrix((np.asarray(k_vectors, float).ravel(), (rows, hinges.vertices.ravel())), shape=(len(areas), n))
    q = (k.T @ sp.diags(w) @ k).tocsr()
    q.sum_duplicates()
    q.sort_indices()
    return q


class HingeCornerTables:
    """Index tables for evaluating hinge quantities per triangle corner (the fast kernels of
    :mod:`solvers.willmore` and :mod:`solvers.shells.bending`).

    Hinge scalars are accumulated into flat, corner-major per-corner arrays of length ``3m``
    (index ``k·m + f`` is corner ``k`` of face ``f``), so the vectors are formed once per corner.
    Attributes: ``n`` vertices, ``m`` faces, ``corners`` (3 contiguous ``(m,)`` vertex arrays),
    ``fa, fb`` the hinge faces ``T0, T1``; ``i_c01, i_c03`` the flat corners of ``x0, x1`` in ``T0``,
    ``i_c02, i_c04`` those in ``T1``, ``i_x2, i_x3`` the opposite corners (``e0`` is the edge
    opposite ``x2`` in ``T0``); ``corner_targets`` their concatenation in that order; ``x0, x1``
    the hinge edge's vertices.
    """

    def __init__(self, faces: np.ndarray, hinges: HingeStencils):
        faces = np.asarray(faces, np.int64)
        self.n = hinges.n_vertices
        self.m = m = len(faces)
        self.corners = [np.ascontiguousarray(faces[:, k]) for k in range(3)]
        fa, fb = hinges.faces[:, 0], hinges.faces[:, 1]
        ka1, ka2, kb2, kb1 = hinges.corners.T
        ka, kb = 3 - ka1 - ka2, 3 - kb1 - kb2
        self.fa, self.fb = np.ascontiguousarray(fa), np.ascontiguousarray(fb)
        self.i_c01, self.i_c03 = ka1 * m + fa, ka2 * m + fa  # x0, x1 in T0
        self.i_c02, self.i_c04 = kb2 * m + fb, kb1 * m + fb  # x0, x1 in T1
        self.i_x2, self.i_x3 = ka * m + fa, kb * m + fb
        self.corner_targets = np.concatenate([self.i_c01, self.i_c03, self.i_x2, self.i_c02, self.i_c04, self.i_x3])
        self.x0 = np.ascontiguousarray(hinges.vertices[:, 0])
        self.x1 = np.ascontiguousarray(hinges.vertices[:, 1])


@dataclass
class HingeGeometry:
    """Current-state geometry of every hinge; arrays ``(h, …)``.

    ``p`` ``(h, 4, 3)`` stencil positions; ``e0``, ``e1``, ``e2``, ``e3``,
    ``e4`` ``(h, 3)`` edge vectors; ``n0``, ``n1`` unit normals of ``T0``,
    ``T1``; ``area0``, ``area1`` triangle areas; ``edge_length`` ``|e0|``;
    ``theta`` signed dihedral angle (positive convex); ``sin_theta``,
    ``one_minus_cos`` (``= 2 sin²(θ/2)``, accurate near 0).
    """

    p: np.ndarray
    e0: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    e3: np.ndarray
    e4: np.ndarray
    n0: np.ndarray
    n1: np.ndarray
    area0: np.ndarray
    area1: np.ndarray
    edge_length: np.ndarray
    theta: np.ndarray
    sin_theta: np.ndarray
    one_minus_cos: np.ndarray

    @property
    def area(self) -> np.ndarray:
        """Combined hinge area ``A0 + A1`` ``(h,)``."""
        return self.area0 + self.area1


def _unit(v, length):
    return v / length[:, None]


def hinge_geometry(vertices: np.ndarray, hinges: HingeStencils) -> HingeGeometry:
    """Evaluate the hinge geometry at positions ``vertices`` ``(n, 3)``.

    Degenerate (zero-area) triangles give non-finite values; callers check
    ``np.isfinite`` (the fairing line search rejects such steps).
    """
    x = np.asarray(vertices, float)
    p = x[hinges.vertices]  # (h, 4, 3)
    x0, x1, x2, x3 = p[:, 0], p[:, 1], p[:, 2], p[:, 3]
    e0, e1, e2 = x1 - x0, x2 - x0, x3 - x0
    e3, e4 = x2 - x1, x3 - x1
    m0 = np.cross(e0, e1)  # 2 A0 n0
    m1 = np.cross(e2, e0)  # 2 A1 n1
    with np.errstate(divide="ignore", invalid="ignore"):
        len0 = np.linalg.norm(m0, axis=1)
        len1 = np.linalg.norm(m1, axis=1)
        n0, n1 = _unit(m0, len0), _unit(m1, len1)
        elen = np.linalg.norm(e0, axis=1)
        sin = np.einsum("ij,ij->i", np.cross(n0, n1), e0) / elen
        cos = np.einsum("ij,ij->i", n0, n1)
        theta = np.arctan2(sin, cos)
        half = np.sin(0.5 * theta)
    return HingeGeometry(
        p=p, e0=e0, e1=e1, e2=e2, e3=e3, e4=e4, n0=n0, n1=n1,
        area0=0.5 * len0, area1=0.5 * len1, edge_length=elen,
        theta=theta, sin_theta=np.sin(theta), one_minus_cos=2.0 * half * half,
    )


def dihedral_angle_gradients(g: HingeGeometry) -> np.ndarray:
    """``∇θ`` with respect to the four stencil vertices, ``(h, 4, 3)``, in 1/length (ch. 5 App. C).

    With this module's sign of ``θ`` (positive convex):

    * ``∇_{x2} θ = −|e0| / (2 A0) n0``, ``∇_{x3} θ = −|e0| / (2 A1) n1``;
    * ``∇_{x0} θ = (c03 n0 + c04 n1) / |e0|``, ``∇_{x1} θ = (c01 n0 + c02 n1) / |e0|``,

    with the cotangents of the *current* triangles. This is App. C with the
    sign of ``θ`` flipped (see the module docstring); the gradient is normal
    to both triangles, sums to zero and has no moment (rigid motions leave
    ``θ`` unchanged).
    """
    elen = g.edge_length
    # Current cotangents: cot = (a · b) / |a × b|, |a × b| = 2 A of the triangle.
    c01 = np.einsum("ij,ij->i", g.e0, g.e1) / (2 * g.area0)
    c03 = -np.einsum("ij,ij->i", g.e0, g.e3) / (2 * g.area0)
    c02 = np.einsum("ij,ij->i", g.e0, g.e2) / (2 * g.area1)
    c04 = -np.einsum("ij,ij->i", g.e0, g.e4) / (2 * g.area1)
    out = np.empty(g.p.shape)
    out[:, 0] = (c03[:, None] * g.n0 + c04[:, None] * g.n1) / elen[:, None]
    out[:, 1] = (c01[:, None] * g.n0 + c02[:, None] * g.n1) / elen[:, None]
    out[:, 2] = -(elen / (2 * g.area0))[:, None] * g.n0
    out[:, 3] = -(elen / (2 * g.area1))[:, None] * g.n1
    return out


def edge_area_ratio_gradients(g: HingeGeometry) -> np.ndarray:
    """``∇(|e0|² / A)`` with respect to the four stencil vertices, ``(h, 4, 3)``, in 1/length.

    ``A = A0 + A1``. Uses the triangle-area gradient ``∇_a Area(a, b, c) =
    ½ n × (c − b)`` for a counter-clockwise triangle ``(a, b, c)`` (``T0 =
    (x0, x1, x2)``, ``T1 = (x0, x3, x1)``). The in-plane ("membrane") part of
    the nonlinear hinge force, ch. 5 App. C: ``∇_{x2} = |e0|²/(2A²) t0⁽⁰⁾``
    etc., with ``t0⁽⁰⁾ = −n0 × e0`` the outward perpendicular.
    """
    area = g.area
    ratio = g.edge_length**2 / area
    grad_a = np.empty(g.p.shape)
    grad_a[:, 0] = 0.5 * (np.cross(g.n0, g.e3) - np.cross(g.n1, g.e4))
    grad_a[:, 1] = 0.5 * (np.cross(g.n1, g.e2) - np.cross(g.n0, g.e1))
    grad_a[:, 2] = 0.5 * np.cross(g.n0, g.e0)
    grad_a[:, 3] = -0.5 * np.cross(g.n1, g.e0)
    out = -(ratio / area)[:, None, None] * grad_a
    two_e = (2.0 / area)[:, None] * g.e0
    out[:, 0] -= two_e
    out[:, 1] += two_e
    return out


def scatter_hinge_vectors(hinges: HingeStencils, per_vertex: np.ndarray) -> np.ndarray:
    """Sum per-stencil-vertex vectors ``(h, 4, 3)`` into the mesh vertices: ``(n, 3)``."""
    idx = hinges.vertices.ravel()
    flat = per_vertex.reshape(-1, 3)
    n = hinges.n_vertices
    return np.stack([np.bincount(idx, weights=flat[:, d], minlength=n) for d in range(3)], axis=1)


# --- the prefactored solve ---------------------------------------------------------------


def stencil_pairs(hinges: HingeStencils) -> tuple[np.ndarray, np.ndarray]:
    """The vertex pairs ``(i, j)`` that the hinges couple, for a fill-reducing ordering.

    Every interior edge ``x0–x1`` and every diagonal ``x2–x3`` across it, once
    each: this is the off-diagonal sparsity graph of :func:`assemble_q_matrix`
    except for boundary edges (which an ordering can do without). No sorting,
    so it is cheap on large meshes.
    """
    v = hinges.vertices
    return np.concatenate([v[:, 0], v[:, 2]]), np.concatenate([v[:, 1], v[:, 3]])


def nested_dissection_order(pairs: tuple[np.ndarray, np.ndarray], positions: np.ndarray,
                            leaf_size: int = 16) -> np.ndarray:
    """A fill-reducing elimination order ``(n,)`` for a sparse matrix on a surface mesh.

    Geometric nested dissection: every part is split at the mean of its
    coordinate of largest variance; the vertices of the smaller-boundary side
    that couple (through ``pairs``, see :func:`stencil_pairs`) to the other
    side form the separator, which is numbered after both halves; parts of at
    most ``leaf_size`` vertices are not split. All parts of a level are split
    at once (vectorised), about log₂(n / leaf_size) levels.

    For the 2-ring matrices ``I + hQ̄`` this gives several times less fill
    than SuperLU's minimum-degree orderings (100k faces: factorisation 0.8 s
    instead of 6.9 s), which is what makes one-time factorisation of large
    meshes practical without CHOLMOD. Returns ``order`` such that
    ``A[order][:, order]`` is the reordered matrix.
    """
    x = np.asarray(positions, float)
    n = len(x)
    ei, ej = (np.asarray(p, np.int64) for p in pairs)
    keep = ei != ej
    ei, ej = ei[keep], ej[keep]
    part = np.zeros(n, np.int64)
    splitting = np.ones(n, bool)
    key = np.zeros(n, np.int64)  # base-3 digits: 0 left, 1 right, 2 separator (after both)
    for _ in range(38):  # 3**39 > 2**62
        key *= 3
        sv = np.flatnonzero(splitting)
        if len(sv) == 0:
            break
        counts = np.bincount(part[sv])
        big = counts[part[sv]] > leaf_size
        splitting[sv[~big]] = False
        sv = sv[big]
        if len(sv) == 0:
            break
        present = np.bincount(part[sv]) > 0
        compact = np.cumsum(present) - 1  # part id -> 0..n_parts-1
        sinv = compact[part[sv]]
        n_parts = int(present.sum())
        xs = x[sv]
        size = np.bincount(sinv, minlength=n_parts)
        mean = np.stack([np.bincount(sinv, xs[:, d], n_parts) for d in range(3)], axis=1) / size[:, None]
        centred = xs - mean[sinv]
        var = np.stack([np.bincount(sinv, centred[:, d] ** 2, n_parts) for d in range(3)], axis=1)
        coord = centred[np.arange(len(sv)), np.argmax(var, axis=1)[sinv]]
        side = np.full(n, -1, np.int8)
        side[sv] = coord > 0  # split at the mean along the axis of largest spread
        in_part = np.full(n, -1, np.int64)
        in_part[sv] = sinv
        crossing = (in_part[ei] >= 0) & (in_part[ei] == in_part[ej]) & (side[ei] != side[ej])
        u, w = ei[crossing], ej[crossing]
        left = np.where(side[u] == 0, u, w)
        right = np.where(side[u] == 0, w, u)
        on_left = np.zeros(n, bool)
        on_left[left] = True
        on_right = np.zeros(n, bool)
        on_right[right] = True
        use_right = np.bincount(in_part[on_right], minlength=n_parts) < np.bincount(in_part[on_left], minlength=n_parts)
        sep = np.where(use_right[np.maximum(in_part, 0)], on_right, on_left) & (in_part >= 0)
        key[sv] += np.where(sep[sv], 2, side[sv])
        part[sv] = 2 * sinv + side[sv]
        splitting[sv[sep[sv]]] = False
    return np.argsort(key, kind="stable")


class SymmetricFactor:
    """A one-time factorisation of a symmetric positive definite sparse matrix, for repeated solves.

    SuperLU (``splu``) in symmetric mode with diagonal pivots and the matrix's own order
    (``permc_spec='NATURAL'``): give it a matrix already permuted by :func:`nested_dissection_order`. With
    ``prefer_cholmod``, CHOLMOD (:class:`solvers.sparse_cholesky.SparseCholesky`, from the bundled cvxopt
    wheel) where it is shipped and the matrix is positive definite (else SuperLU as above). Measured: the
    100k-face Willmore fairing operator 2.6 → 1.4 s with CHOLMOD (one factorisation dominates); the bunny
    smoke 0.053–0.057 → 0.065–0.078 s per frame (many small solves dominate, and cvxopt's solve call costs
    more than SuperLU's), so the fluid keeps SuperLU. ``solve(b)`` takes ``(k,)`` or ``(k, 3)``;
    ``backend`` says which one factorised it.
    """

    def __init__(self, matrix: sp.spmatrix, prefer_cholmod: bool = False):
        import scipy.sparse.linalg as spla

        from .sparse_cholesky import NotPositiveDefiniteError, SparseCholesky, default_backend

        self.shape = matrix.shape
        self._lu = None
        self._chol = None
        if prefer_cholmod and default_backend() == "CHOLMOD":
            try:
                self._chol = SparseCholesky().factor(sp.csc_matrix(matrix))
            except NotPositiveDefiniteError:
                self._chol = None
        if self._chol is None:
            self._lu = spla.splu(sp.csc_matrix(matrix), permc_spec="NATURAL", diag_pivot_thresh=0.0,
                                 options={"SymmetricMode": True})
        self.backend = "CHOLMOD" if self._chol is not None else "SUPERLU"

    @property
    def nnz(self) -> int:
        """Non-zeros of the two triangular factors (a measure of fill; SuperLU only — CHOLMOD orders the
        matrix itself)."""
        if self._lu is None:
            raise AttributeError("nnz is SuperLU's fill; this matrix was factorised by CHOLMOD")
        return int(self._lu.L.nnz + self._lu.U.nnz)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        rhs = np.ascontiguousarray(rhs, dtype=float)
        if self._chol is not None:
            return self._chol.solve(rhs)
        return self._lu.solve(rhs)
