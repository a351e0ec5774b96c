"""Hinge bending energies of thin shells: discrete shells (ch. 4) and cubic shells / IBM (ch. 5).

Two models over the hinges (interior edges with their two triangles) of
:func:`solvers.hinges.hinge_stencils`, both vectorised over hinges, both
invariant under rigid motions of the current shape and under uniform scaling
of rest *and* current shape together (bending energy is scale free, ch. 4 §3):

:class:`DiscreteShellBending` — the nonlinear hinge of ch. 4 eq. (2)::

    E = Σ_e K_θ,e (θ_e − θ̄_e)² |ē|/h̄_e ,   |ē|/h̄_e = 3|ē|²/Ā_e

(``h̄_e`` is a sixth of the sum of the two rest triangle heights, ch. 4 §3, so
``|ē|/h̄_e = 6|ē|/(2Ā/|ē|) = 3|ē|²/Ā``, ``Ā`` the rest area of both triangles).
``K_θ`` in joules.

:class:`CubicShellBending` — the isometric bending model (ch. 5 §3.1 eq. (8),
§5): a constant quadratic form plus a cubic "nonflat" term, exact for
isometric deformations of the rest shape.

Sign convention
---------------
``θ`` is :mod:`solvers.hinges`' signed dihedral angle: the angle between the
unit normals ``n0`` of ``T0 = (x0, x1, x2)`` and ``n1`` of ``T1 = (x0, x3,
x1)``, in ``(−π, π]``, positive where the surface turns away from its normal
(convex), computed with ``atan2`` (accurate near 0 and near ±π). In terms of
the edge vectors ``e0 = x1 − x0``, ``e1 = x2 − x0``, ``e2 = x3 − x0``::

    θ = atan2(s, c),  s = −|e0| [e0, e1, e2],  c = (e0·e1)(e0·e2) − |e0|² (e1·e2)

(``s = |m0||m1| sin θ``, ``c = |m0||m1| cos θ`` with ``m0 = e0 × e1``,
``m1 = e2 × e0``), hence ``sin θ = −β [e0, e1, e2]/|e0|²`` with ``β =
(c01 + c03)(c02 + c04)/|e0| = |e0|³/(4 A0 A1)`` — the formula of ch. 5 §3.1,
which therefore holds *in this sign convention*; the notes' ``∇θ`` of App. C
has the opposite sign (their ``∇_{x2}θ = +|e0| n0/(2A0)``, ours ``−``; see
:func:`solvers.hinges.dihedral_angle_gradients`). Every energy here depends on
``θ − θ̄`` with ``θ̄`` measured in the same convention, so the physics does not
depend on the choice; only the sign of ``θ`` reported by :meth:`hinge_angles`
does. ``θ − θ̄`` is wrapped into ``(−π, π]`` so a hinge folding through ±π
does not jump.

Interface (shared by every shell energy, see :mod:`solvers.shells`)::

    energy(x) -> float, gradient(x) -> (n, 3), energy_and_gradient(x),
    hessian(x) -> csr (3n, 3n) exact, symmetric, vertex-major (row 3 i + k),
    rest_hessian() -> csr (3n, 3n), constant, cached.

Bending classes add ``hinges``, ``rest_angles``, :meth:`set_rest_angles`,
:meth:`hinge_angles`, :meth:`hinge_angle_gradients`, ``hinge_stiffness``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .. import hinges as hg

__all__ = [
    "DiscreteShellBending",
    "CubicShellBending",
    "PLATE_MATRICES",
    "wrap_angle",
    "dihedral_angle_hessians",
    "assemble_hinge_hessian",
    "BlockAssembler",
    "FixedPattern",
]

PLATE_MATRICES = ("REST_CONSISTENT", "COURSE")


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped into ``(−π, π]``."""
    return np.pi - np.remainder(np.pi - np.asarray(a, float), 2.0 * np.pi)


# --- small vectorised linear algebra ------------------------------------------------------


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def _cross(a, b):
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _skew(v):
    """``(h, 3, 3)`` matrices of ``v × ·``."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


# e-space (e0, e1, e2) -> stencil (x0, x1, x2, x3): e0 = x1 - x0, e1 = x2 - x0, e2 = x3 - x0.
_P = np.array([[-1.0, 1.0, 0.0, 0.0], [-1.0, 0.0, 1.0, 0.0], [-1.0, 0.0, 0.0, 1.0]])


def _edge_grad_to_stencil(g_e):
    """``(h, 3, 3)`` gradient wrt ``(e0, e1, e2)`` -> ``(h, 4, 3)`` wrt ``(x0, …, x3)``."""
    return np.einsum("ia,hik->hak", _P, g_e)


def _edge_hess_to_stencil(h_e):
    """``(h, 3, 3, 3, 3)`` Hessian blocks ``[i, k, j, l]`` in e-space -> ``(h, 12, 12)`` stencil Hessian.

    With ``x0 = −(e0 + e1 + e2)`` in the chain rule: the ``(x_{1+i}, x_{1+j})`` blocks are the
    e-blocks, the ``x0`` row/column blocks minus their sums.
    """
    h = len(h_e)
    out = np.empty((h, 4, 3, 4, 3))
    out[:, 1:, :, 1:, :] = h_e
    col = h_e.sum(axis=1)  # Σ_i He[i, j]: (h, 3, 3, 3) = [k, j, l]
    out[:, 0, :, 1:, :] = -col
    row = h_e.sum(axis=3)  # Σ_j He[i, j]: (h, 3, 3, 3) = [i, k, l]
    out[:, 1:, :, 0, :] = -row
    out[:, 0, :, 0, :] = row.sum(axis=1)
    return out.reshape(h, 12, 12)


class FixedPattern:
    """A sparse matrix whose entries ``(rows[i], cols[i])`` are fixed and whose values change:
    the csr structure is computed once, each :meth:`matrix` call is one ``bincount`` (duplicates sum)."""

    def __init__(self, rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]):
        self.shape = (int(shape[0]), int(shape[1]))
        keys = np.asarray(rows, np.int64) * self.shape[1] + np.asarray(cols, np.int64)
        uniq, self.inverse = np.unique(keys, return_inverse=True)
        self.indices = (uniq % self.shape[1]).astype(np.int32)
        self.indptr = np.searchsorted(uniq // self.shape[1], np.arange(self.shape[0] + 1)).astype(np.int32)
        self.nnz = len(uniq)

    def matrix(self, values: np.ndarray) -> sp.csr_matrix:
        data = np.bincount(self.inverse, weights=np.ravel(values), minlength=self.nnz)
        return sp.csr_matrix((data, self.indices.copy(), self.indptr.copy()), shape=self.shape)


class BlockAssembler:
    """Sums per-element ``(k, da, da)`` blocks on element vertices ``(k, a)`` (``d`` = ``dim``
    coordinates per vertex, local index ``d·vertex + coordinate``) into a fixed ``(dn, dn)``
    csr pattern (vertex-major, symmetrised), computed once: each call is one ``bincount``."""

    def __init__(self, element_vertices: np.ndarray, n_vertices: int, dim: int = 3):
        ev = np.asarray(element_vertices, np.int64)
        k, a = ev.shape
        dof = (dim * ev[:, :, None] + np.arange(dim)).reshape(k, dim * a)
        rows = np.broadcast_to(dof[:, :, None], (k, dim * a, dim * a)).ravel()
        cols = np.broadcast_to(dof[:, None, :], (k, dim * a, dim * a)).ravel()
        self.pattern = FixedPattern(rows, cols, (dim * n_vertices, dim * n_vertices))
        self.shape = self.pattern.shape

    def __call__(self, blocks: np.ndarray) -> sp.csr_matrix:
        return self.pattern.matrix(0.5 * (blocks + blocks.transpose(0, 2, 1)))


def assemble_hinge_hessian(vertex_ids: np.ndarray, blocks: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """Sum per-hinge ``(h, 12, 12)`` blocks (local index ``3a + k``: stencil vertex ``a``, coordinate
    ``k``) into a ``(3n, 3n)`` csr matrix, vertex-major (row ``3 i + k``), symmetrised."""
    return BlockAssembler(vertex_ids, n_vertices)(blocks)


def _edge_vectors(x, vertex_ids):
    p = x[vertex_ids]
    return p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]


def _triple_hessian_e(e0, e1, e2):
    """Hessian of ``V = [e0, e1, e2] = e0 · (e1 × e2)`` in e-space, blocks ``(h, 3, 3, 3, 3)``."""
    h = len(e0)
    out = np.zeros((h, 3, 3, 3, 3))
    s0, s1, s2 = _skew(e0), _skew(e1), _skew(e2)
    # ∂(e1×e2)/∂e1 = −[e2]×, ∂(e1×e2)/∂e2 = [e1]×, ∂(e2×e0)/∂e2 = −[e0]×
    out[:, 0, :, 1, :] = -s2
    out[:, 1, :, 0, :] = s2
    out[:, 0, :, 2, :] = s1
    out[:, 2, :, 0, :] = -s1
    out[:, 1, :, 2, :] = -s0
    out[:, 2, :, 1, :] = s0
    return out


def dihedral_angle_hessians(x: np.ndarray, vertex_ids: np.ndarray):
    """``θ``, ``∇θ`` ``(h, 4, 3)`` and ``∇²θ`` ``(h, 12, 12)`` of every hinge (this module's sign).

    From ``θ = atan2(s, c)`` with the polynomial ``c = (e0·e1)(e0·e2) − |e0|²(e1·e2)``
    and ``s = −|e0| [e0, e1, e2]`` (module docstring): with ``q = s² + c² =
    16 A0² A1²``, ``∇θ = (c∇s − s∇c)/q`` and
    ``∇²θ = (c∇²s − s∇²c + ∇s∇cᵀ − ∇c∇sᵀ)/q − 2 (c∇s − s∇c)(s∇s + c∇c)ᵀ/q²``
    (symmetric; symmetrised against round-off). Units 1/length and 1/length².
    """
    e0, e1, e2 = _edge_vectors(np.asarray(x, float), vertex_ids)
    h = len(e0)
    L = np.linalg.norm(e0, axis=1)
    u = e0 / L[:, None]
    a, b, d, g = _dot(e0, e1), _dot(e0, e2), _dot(e0, e0), _dot(e1, e2)
    c = a * b - d * g
    gV = np.stack([_cross(e1, e2), _cross(e2, e0), _cross(e0, e1)], axis=1)  # (h, 3, 3)
    V = _dot(e0, gV[:, 0])
    s = -L * V
    # gradients in e-space, (h, 3 blocks, 3)
    gL = np.zeros((h, 3, 3))
    gL[:, 0] = u
    gs = -(V[:, None, None] * gL + L[:, None, None] * gV)
    ga = np.zeros((h, 3, 3)); ga[:, 0], ga[:, 1] = e1, e0
    gb = np.zeros((h, 3, 3)); gb[:, 0], gb[:, 2] = e2, e0
    gd = np.zeros((h, 3, 3)); gd[:, 0] = 2 * e0
    gg = np.zeros((h, 3, 3)); gg[:, 1], gg[:, 2] = e2, e1
    gc = b[:, None, None] * ga + a[:, None, None] * gb - g[:, None, None] * gd - d[:, None, None] * gg
    # Hessians in e-space, (h, 3, 3, 3, 3)
    eye = np.eye(3)
    HL = np.zeros((h, 3, 3, 3, 3))
    HL[:, 0, :, 0, :] = (eye - u[:, :, None] * u[:, None, :]) / L[:, None, None]
    HV = _triple_hessian_e(e0, e1, e2)

    def outer(p, q):
        return p[:, :, :, None, None] * q[:, None, None, :, :]

    Hs = -(V[:, None, None, None, None] * HL + outer(gL, gV) + outer(gV, gL) + L[:, None, None, None, None] * HV)
    Ha = np.zeros((h, 3, 3, 3, 3)); Ha[:, 0, :, 1, :] = eye; Ha[:, 1, :, 0, :] = eye
    Hb = np.zeros((h, 3, 3, 3, 3)); Hb[:, 0, :, 2, :] = eye; Hb[:, 2, :, 0, :] = eye
    Hd = np.zeros((h, 3, 3, 3, 3)); Hd[:, 0, :, 0, :] = 2 * eye
    Hg = np.zeros((h, 3, 3, 3, 3)); Hg[:, 1, :, 2, :] = eye; Hg[:, 2, :, 1, :] = eye
    bb, aa, gg_, dd = (v[:, None, None, None, None] for v in (b, a, g, d))
    Hc = (outer(ga, gb) + outer(gb, ga) + bb * Ha + aa * Hb - outer(gg, gd) - outer(gd, gg) - gg_ * Hd - dd * Hg)
    q = s * s + c * c
    cq, sq = (c / q)[:, None, None], (s / q)[:, None, None]
    grad_e = cq * gs - sq * gc
    w = (s[:, None, None] * gs + c[:, None, None] * gc)
    c5, s5, q5 = (v[:, None, None, None, None] for v in (c, s, q))
    H_e = (c5 * Hs - s5 * Hc + outer(gs, gc) - outer(gc, gs)) / q5 - 2.0 * outer(grad_e, w) / q5
    theta = np.arctan2(s, c)
    grad = _edge_grad_to_stencil(grad_e)
    hess = _edge_hess_to_stencil(H_e)
    hess = 0.5 * (hess + hess.transpose(0, 2, 1))
    return theta, grad, hess


# --- the fast hinge-angle kernel --------------------------------------------------------


class _HingeAngleKernel(hg.HingeCornerTables):
    """``θ`` and ``Σ_e w_e ∇θ_e`` for all hinges at once, accumulated per triangle corner.

    ``∇θ`` (:func:`solvers.hinges.dihedral_angle_gradients`) is a scalar times
    the unit normal of ``T0`` or ``T1`` at each stencil vertex: ``x0: c03/|e0|
    (n0), c04/|e0| (n1)``, ``x1: c01/|e0| (n0), c02/|e0| (n1)``, ``x2: −|e0|/(2A0)
    (n0)``, ``x3: −|e0|/(2A1) (n1)``. The hinge scalars are summed into the
    corners of their triangles with one ``bincount``, multiplied by the face
    normals once per corner and scattered to the vertices: no ``(h, 4, 3)``
    temporaries. Same numbers as the per-hinge formula (tested to 1e-12).
    """

    def __init__(self, faces: np.ndarray, hinges: hg.HingeStencils):
        super().__init__(faces, hinges)
        self.flat_corners = np.concatenate(self.corners)

    def angles(self, x, need_geometry=False):
        comps = [np.ascontiguousarray(x[:, d]) for d in range(3)]
        p = [[np.take(c, idx) for c in comps] for idx in self.corners]
        ev = [[p[(k + 2) % 3][d] - p[(k + 1) % 3][d] for d in range(3)] for k in range(3)]
        a, b = ev[1], ev[2]
        mx = a[1] * b[2] - a[2] * b[1]
        my = a[2] * b[0] - a[0] * b[2]
        mz = a[0] * b[1] - a[1] * b[0]
        twice_area = np.sqrt(mx * mx + my * my + mz * mz)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / twice_area
        nx, ny, nz = mx * inv, my * inv, mz * inv
        fa, fb = self.fa, self.fb
        n0x, n0y, n0z = np.take(nx, fa), np.take(ny, fa), np.take(nz, fa)
        n1x, n1y, n1z = np.take(nx, fb), np.take(ny, fb), np.take(nz, fb)
        ex, ey, ez = (np.take(c, self.x1) - np.take(c, self.x0) for c in comps)
        elen = np.sqrt(ex * ex + ey * ey + ez * ez)
        with np.errstate(divide="ignore", invalid="ignore"):
            sin_l = (n0y * n1z - n0z * n1y) * ex + (n0z * n1x - n0x * n1z) * ey + (n0x * n1y - n0y * n1x) * ez
            cos = n0x * n1x + n0y * n1y + n0z * n1z
            theta = np.arctan2(sin_l / elen, cos)
        if not need_geometry:
            return theta
        return theta, (ev, (nx, ny, nz), inv, elen)

    def weighted_gradient(self, geometry, weights):
        """``Σ_e weights_e ∇θ_e`` ``(n, 3)``."""
        ev, (nx, ny, nz), inv, elen = geometry
        m = self.m
        with np.errstate(divide="ignore", invalid="ignore"):
            cot = np.concatenate([
                -(ev[(k + 2) % 3][0] * ev[(k + 1) % 3][0] + ev[(k + 2) % 3][1] * ev[(k + 1) % 3][1]
                  + ev[(k + 2) % 3][2] * ev[(k + 1) % 3][2]) * inv
                for k in range(3)
            ])
            c01, c03 = np.take(cot, self.i_c01), np.take(cot, self.i_c03)
            c02, c04 = np.take(cot, self.i_c02), np.take(cot, self.i_c04)
            s = weights / elen
            w = np.concatenate([s * c03, s * c01, -s * (c01 + c03), s * c04, s * c02, -s * (c02 + c04)])
        cw = np.bincount(self.corner_targets, weights=w, minlength=3 * m)
        grad = np.empty((self.n, 3))
        for d, nd in enumerate((nx, ny, nz)):
            grad[:, d] = np.bincount(self.flat_corners, weights=cw * np.tile(nd, 3), minlength=self.n)
        return grad


def check_shell_mesh(rest_vertices, faces):
    """``(x (n, 3) float64, f (m, 3) int64)`` of a shell energy's rest mesh; ``ValueError`` on bad shapes, indices or NaN."""
    x = np.array(rest_vertices, dtype=float)
    f = np.asarray(faces)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"rest_vertices must be (n, 3), got {x.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or (f.size and not np.issubdtype(f.dtype, np.integer)):
        raise ValueError(f"faces must be (m, 3) integers, got {f.shape} {f.dtype}")
    f = f.astype(np.int64)
    if f.size and (f.min() < 0 or f.max() >= len(x)):
        raise ValueError("faces index vertices that do not exist")
    if not np.isfinite(x).all():
        raise ValueError("rest_vertices contain NaN or infinite values")
    return x, f


# --- shared rest-state bookkeeping ---------------------------------------------------------


class _HingeBendingBase:
    def __init__(self, rest_vertices, faces, hinge_stiffness):
        x, f = check_shell_mesh(rest_vertices, faces)
        self.rest_vertices = x
        self.faces = f
        self.n_vertices = len(x)
        self.hinges = hg.hinge_stencils(f, len(x)) if len(f) else hg.HingeStencils(
            np.zeros((0, 4), np.int64), np.zeros((0, 2), np.int64), np.zeros(0, np.int64), np.zeros((0, 4), np.int64), len(x))
        g = hg.hinge_geometry(x, self.hinges)
        self.rest_edge_lengths = g.edge_length
        self.rest_areas = g.area
        small = ~(np.minimum(g.area0, g.area1) > 1e-14 * np.maximum(g.edge_length, 1e-300) ** 2)
        if small.any():
            raise ValueError(f"{int(small.sum())} hinges have a zero-area rest triangle; remove degenerate faces first")
        k = np.asarray(hinge_stiffness, float)
        if k.ndim == 0:
            k = np.full(len(self.hinges), float(k))
        if k.shape != (len(self.hinges),):
            raise ValueError(f"hinge_stiffness must be a number or one value per hinge ({len(self.hinges)}), got {k.shape}")
        if not np.isfinite(k).all() or (k < 0).any():
            raise ValueError("hinge_stiffness must be finite and non-negative")
        self.hinge_stiffness = k
        self.rest_angles = g.theta.copy()
        self._kernel = _HingeAngleKernel(f, self.hinges)
        self._rest_hessian = None
        self._assembler = None

    def _assemble(self, blocks):
        if self._assembler is None:
            self._assembler = BlockAssembler(self.hinges.vertices, self.n_vertices)
        return self._assembler(blocks)

    # -- hinge angles ------------------------------------------------------------------------
    def hinge_angles(self, x: np.ndarray) -> np.ndarray:
        """Signed dihedral angles ``θ`` ``(h,)`` at positions ``x`` (module docstring's sign)."""
        return self._kernel.angles(np.asarray(x, float))

    def hinge_angle_gradients(self, x: np.ndarray):
        """``(θ (h,), ∇θ (h, 4, 3), vertex_ids (h, 4))`` at ``x``; ``∇θ`` in 1/length.

        ``vertex_ids[e]`` are the stencil vertices ``(x0, x1, x2, x3)``; e.g. the
        Rayleigh bending damping force of ch. 4 §4 is ``−c θ̇_e ∇θ_e`` with
        ``θ̇_e = Σ_a ∇_a θ_e · v[vertex_ids[e, a]]``.
        """
        g = hg.hinge_geometry(np.asarray(x, float), self.hinges)
        return g.theta, hg.dihedral_angle_gradients(g), self.hinges.vertices

    def set_rest_angles(self, theta_bar: np.ndarray) -> None:
        """Replace the rest dihedral angles ``θ̄`` ``(h,)`` (plasticity, ch. 4 §5); see the class docstring."""
        t = np.asarray(theta_bar, float)
        if t.shape != (len(self.hinges),) or not np.isfinite(t).all():
            raise ValueError(f"theta_bar must be {len(self.hinges)} finite angles")
        self.rest_angles = wrap_angle(t)
        self._rest_angles_changed()

    def _rest_angles_changed(self):
        pass

    def energy_and_gradient(self, x):
        return self.energy(x), self.gradient(x)


# --- discrete shells ---------------------------------------------------------------------


class DiscreteShellBending(_HingeBendingBase):
    """Nonlinear discrete-shell hinge bending, ch. 4 eq. (2) (Grinspun et al. 2003).

    ``E(x) = Σ_e w_e (θ_e(x) − θ̄_e)²`` with the constant rest weights
    ``w_e = K_θ,e |ē_e|/h̄_e = 3 K_θ,e |ē_e|²/Ā_e`` (joules; ``K_θ`` is
    ``hinge_stiffness``, a number or ``(h,)``, J). ``θ − θ̄`` is wrapped into
    ``(−π, π]``. Invariant under rigid motions and uniform scaling of rest and
    current shape; zero at the rest shape.

    * gradient: ``Σ 2 w (θ − θ̄) ∇θ``, ``∇θ`` of ch. 5 App. C in this module's
      sign, accumulated per triangle corner (:class:`_HingeAngleKernel`);
    * Hessian: ``Σ 2 w (∇θ ∇θᵀ + (θ − θ̄) ∇²θ)`` with the exact ``∇²θ`` of
      :func:`dihedral_angle_hessians`;
    * :meth:`rest_hessian`: ``Σ 2 w ∇θ̄ ∇θ̄ᵀ`` at the rest positions — the exact
      Hessian at the rest state (independent of ``θ̄``, so plasticity leaves it
      unchanged); PSD.

    :meth:`set_rest_angles` changes only ``θ̄`` (the weights keep the original
    rest lengths and areas): the energy becomes ``Σ w (θ − θ̄_new)²``.
    """

    def __init__(self, rest_vertices, faces, hinge_stiffness=1.0):
        super().__init__(rest_vertices, faces, hinge_stiffness)
        self.rest_weights = 3.0 * self.hinge_stiffness * self.rest_edge_lengths**2 / self.rest_areas

    def _delta(self, theta):
        return wrap_angle(theta - self.rest_angles)

    def energy(self, x: np.ndarray) -> float:
        d = self._delta(self._kernel.angles(np.asarray(x, float)))
        return float(np.dot(self.rest_weights, d * d))

    def energy_and_gradient(self, x: np.ndarray):
        theta, geom = self._kernel.angles(np.asarray(x, float), need_geometry=True)
        d = self._delta(theta)
        e = float(np.dot(self.rest_weights, d * d))
        return e, self._kernel.weighted_gradient(geom, 2.0 * self.rest_weights * d)

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return self.energy_and_gradient(x)[1]

    def hessian(self, x: np.ndarray) -> sp.csr_matrix:
        theta, grad, hess = dihedral_angle_hessians(x, self.hinges.vertices)
        d = self._delta(theta)
        gflat = grad.reshape(len(grad), 12)
        w2 = 2.0 * self.rest_weights
        blocks = w2[:, None, None] * (gflat[:, :, None] * gflat[:, None, :] + d[:, None, None] * hess)
        return self._assemble(blocks)

    def rest_hessian(self) -> sp.csr_matrix:
        if self._rest_hessian is None:
            _, grad, vid = self.hinge_angle_gradients(self.rest_vertices)
            gflat = grad.reshape(len(grad), 12)
            blocks = (2.0 * self.rest_weights)[:, None, None] * gflat[:, :, None] * gflat[:, None, :]
            self._rest_hessian = self._assemble(blocks)
        return self._rest_hessian


# --- cubic shells ------------------------------------------------------------------------


class CubicShellBending(_HingeBendingBase):
    """Isometric bending model: plates (quadratic) and cubic shells, ch. 5 §3.1 eq. (8), §5.

    Per hinge, with the rest cotangents ``c̄0j`` (:func:`solvers.hinges.hinge_cotangents`),
    the edge perpendiculars of eqs. (6)–(7) are linear in the positions:
    ``t0 = T̄0 · x``, ``t1 = T̄1 · x`` with ``T̄0 = (c̄03, c̄01, −c̄01 − c̄03, 0)``,
    ``T̄1 = (c̄04, c̄02, 0, −c̄02 − c̄04)`` on ``(x0, x1, x2, x3)``, and
    ``K̄ = T̄0 + T̄1`` (:func:`solvers.hinges.hinge_k_vectors`). Let ``λ̄`` be
    ``hinge_stiffness`` (J), ``Ā`` the rest hinge area,
    ``β̄ = (c̄01 + c̄03)(c̄02 + c̄04)/|ē0|`` and ``V = [e0, e1, e2]``. The energy is

        E(x) = Σ_e  (3λ̄/2Ā)(|t0|² + |t1|² + 2 cos θ̄ ⟨t0, t1⟩)  +  (3λ̄ β̄ sin θ̄ / Ā) V(x)
             = ½ Σ_d x_dᵀ Q̄_θ̄ x_d  +  Σ_e k_e V_e(x),

    ``Q̄_θ̄ = Σ (3λ̄/Ā)(T̄0ᵀT̄0 + T̄1ᵀT̄1 + cos θ̄ (T̄0ᵀT̄1 + T̄1ᵀT̄0))`` (PSD; for
    ``θ̄ = 0`` exactly ``Q̄ = Σ (3λ̄/Ā) K̄ᵀK̄`` of :func:`solvers.hinges.assemble_q_matrix`).
    For an isometric deformation (``|t0| = |t1| = |ē|``, ``⟨t0, t1⟩ = −|ē|² cos θ``,
    ``β̄ V = −|ē|² sin θ``) this is *exactly* ``Σ (3λ̄|ē|²/Ā)(1 − cos(θ − θ̄))``,
    eq. (5): the plate part is eq. (8)'s ``(3/Ā)(|ē|² + ⟨t0, t1⟩ cos θ̄)`` with
    ``|ē|²`` written as ``½(|t0|² + |t1|²)`` (equal under isometry) so that it is
    a PSD quadratic form that reduces to ``½xᵀQ̄x`` for plates. Flat rest shape:
    ``sin θ̄ = 0``, the cubic term vanishes and this is the plate IBM.

    ``plate_matrix='COURSE'`` uses ``½xᵀQ̄x`` (no ``cos θ̄`` weighting) plus the
    same cubic term, literally as §5 computes forces (``f = Q̄x`` plus nonflat
    forces). Under isometry that is ``(3λ̄|ē|²/Ā)(1 − cos θ − sin θ sin θ̄)``,
    whose minimum is at ``tan θ = sin θ̄``, not at ``θ̄`` (``θ̄ = π/4`` relaxes
    to 35°; relative error ≈ ``θ̄²/2``) and ``E(x̄) ≠ 0``: the rest shape is not
    an equilibrium. Hence the default ``'REST_CONSISTENT'``.

    **The nonflat force** (derived here, FD-checked in the tests): from
    ``E_cubic = Σ k_e V_e`` with ``k_e = 3λ̄ β̄ sin θ̄/Ā`` (in 1/length³ · J),
    ``f = −k_e ∇V``: ``f1 = −k (e1 × e2)``, ``f2 = −k (e2 × e0)``,
    ``f3 = −k (e0 × e1)``, ``f0 = −f1 − f2 − f3``. Using ``sin θ̄ = −β̄ V̄/|ē|²``,
    ``k_e = −3λ̄ β̄² V̄ / (Ā |ē|²)``. The coefficient printed in §5 and App. A,
    ``k̄ = 3λ̄(c̄01 − c̄03)(c̄04 − c̄02)[ē0, ē1, ē2]/(Ā|ē0|³)``, has units of
    1/length² (J/m² with λ̄ in J) where a force ``k̄ (e1 × e2)`` needs 1/length³:
    it is off by a factor ``β̄`` (1/length) — and its cotangent differences are
    sums in ``β̄``. App. A's Jacobian is ``−k ∇²V`` with these blocks.

    * gradient: ``Q̄_θ̄ x`` (one sparse product for all three coordinates) plus
      ``Σ k ∇V``, evaluated per *face*: ``V_e = (x3 − x0) · m(T0)`` with ``m``
      the face area normal, so ``Σ_e k_e V_e = Σ_f m_f · u_f`` with ``u = U x``
      linear (``U`` sparse, fixed for given ``θ̄``) and ``∇ = Uᵀ m + Σ_f`` (corner
      ``k``: ``(p_{k+1} − p_{k+2}) × u_f``) — fewer operations than the per-hinge
      form, same numbers (tested against it);
    * Hessian: ``Q̄_θ̄ ⊗ I3 + Σ k ∇²V`` (the second part is linear in ``x``);
    * :meth:`rest_hessian`: ``Q̄_θ̄ ⊗ I3`` — the constant part, what the
      prefactored inexact Newton uses (§6); the linear nonflat part is omitted
      as the course advises (it is not rotation invariant; its size relative
      to ``Q̄`` is ``O(θ̄)``).

    :meth:`set_rest_angles` (plasticity): ``θ̄`` enters only through
    ``cos θ̄`` (in ``Q̄_θ̄``) and ``sin θ̄`` (in ``k_e``); ``|ē|``, ``Ā``, the
    cotangents and ``β̄`` stay those of the original rest mesh (plastic flow
    changes the rest curvature, not the rest metric, ch. 4 §5). After the
    call the isometric energy is exactly ``Σ (3λ̄|ē|²/Ā)(1 − cos(θ − θ̄_new))``;
    ``Q̄_θ̄`` is reassembled (one ``bincount`` on its fixed pattern) and :meth:`rest_hessian` then
    returns the new matrix, with ``rest_hessian_revision`` incremented so a
    caller can decide to refactorise (an inexact Newton may also keep the old
    factor). With ``'COURSE'`` only ``k_e`` changes and ``Q̄`` stays.
    """

    def __init__(self, rest_vertices, faces, hinge_stiffness=1.0, plate_matrix: str = "REST_CONSISTENT"):
        if plate_matrix not in PLATE_MATRICES:
            raise ValueError(f"plate_matrix must be one of {PLATE_MATRICES}")
        super().__init__(rest_vertices, faces, hinge_stiffness)
        self.plate_matrix = plate_matrix
        hs = self.hinges
        cot = hg.hinge_cotangents(self.rest_vertices, self.faces, hs) if len(hs) else np.zeros((0, 4))
        c01, c02, c03, c04 = cot.T
        self.rest_cotangents = cot
        self.k_vectors = hg.hinge_k_vectors(cot) if len(hs) else np.zeros((0, 4))
        self.t0_coefficients = np.stack([c03, c01, -c01 - c03, np.zeros_like(c01)], axis=1)
        self.t1_coefficients = np.stack([c04, c02, np.zeros_like(c02), -c02 - c04], axis=1)
        self.rest_beta = (c01 + c03) * (c02 + c04) / self.rest_edge_lengths
        self.rest_hessian_revision = 0
        n, h = self.n_vertices, len(hs)
        rows = np.repeat(np.arange(h), 4)
        cols = hs.vertices.ravel()
        self._T0 = sp.csr_matrix((self.t0_coefficients.ravel(), (rows, cols)), shape=(h, n))
        self._T1 = sp.csr_matrix((self.t1_coefficients.ravel(), (rows, cols)), shape=(h, n))
        self._K = sp.csr_matrix((self.k_vectors.ravel(), (rows, cols)), shape=(h, n))
        self._faces_c = [np.ascontiguousarray(self.faces[:, k]) for k in range(3)]
        self._q_assembler = None
        self._cubic_patterns = None
        self._update_rest_terms()

    def _update_rest_terms(self):
        w = 3.0 * self.hinge_stiffness / self.rest_areas
        if self.plate_matrix == "COURSE" or len(self.hinges) == 0:
            q = hg.assemble_q_matrix(self.hinges, self.k_vectors, self.rest_areas, self.hinge_stiffness) if len(
                self.hinges) else sp.csr_matrix((self.n_vertices, self.n_vertices))
        else:
            if self._q_assembler is None:
                t0, t1 = self.t0_coefficients, self.t1_coefficients
                self._q_assembler = BlockAssembler(self.hinges.vertices, self.n_vertices, dim=1)
                self._q_same = t0[:, :, None] * t0[:, None, :] + t1[:, :, None] * t1[:, None, :]
                self._q_cross = t0[:, :, None] * t1[:, None, :] + t1[:, :, None] * t0[:, None, :]
            wc = w * np.cos(self.rest_angles)
            q = self._q_assembler(w[:, None, None] * self._q_same + wc[:, None, None] * self._q_cross)
        self.plate_q = q
        # per-hinge plate energy weights (accurate evaluation, no cancellation in ½ xᵀQx):
        # |t0|² + |t1|² + 2c⟨t0, t1⟩ = c |t0 + t1|² + (1 − c)(|t0|² + |t1|²), 1 − c = 2 sin²(θ̄/2)
        if self.plate_matrix == "COURSE":
            self._w_k, self._w_t = 0.5 * w, np.zeros_like(w)
        else:
            self._w_k = 0.5 * w * np.cos(self.rest_angles)
            self._w_t = w * np.sin(0.5 * self.rest_angles) ** 2
        self._has_t = bool(np.any(self._w_t != 0.0))
        self.cubic_coefficients = w * self.rest_beta * np.sin(self.rest_angles)
        self._curved = bool(np.any(self.cubic_coefficients != 0.0))
        self._build_cubic_operators()
        self._rest_hessian = None

    def _rest_angles_changed(self):
        if self.plate_matrix == "COURSE":
            w = 3.0 * self.hinge_stiffness / self.rest_areas
            self.cubic_coefficients = w * self.rest_beta * np.sin(self.rest_angles)
            self._curved = bool(np.any(self.cubic_coefficients != 0.0))
            self._build_cubic_operators()
        else:
            self._update_rest_terms()
            self.rest_hessian_revision += 1

    @property
    def is_plate(self) -> bool:
        """True when every ``sin θ̄`` is zero (no cubic term)."""
        return not self._curved

    # -- energy ------------------------------------------------------------------------------
    def _cubic_energy(self, x):
        p = [np.take(x, c, axis=0) for c in self._faces_c]
        return float(np.einsum("ij,ij->", _cross(p[1] - p[0], p[2] - p[0]), self._U @ x))

    def plate_energy(self, x: np.ndarray) -> float:
        """``½ Σ_d x_dᵀ Q̄_θ̄ x_d`` evaluated per hinge (accurate: no cancellation of large terms)."""
        x = np.asarray(x, float)
        k = self._K @ x
        e = float(np.dot(self._w_k, np.einsum("ij,ij->i", k, k)))
        if self._has_t:
            t0, t1 = self._T0 @ x, self._T1 @ x
            e += float(np.dot(self._w_t, np.einsum("ij,ij->i", t0, t0) + np.einsum("ij,ij->i", t1, t1)))
        return e

    def energy(self, x: np.ndarray) -> float:
        x = np.asarray(x, float)
        e = self.plate_energy(x)
        if self._curved:
            e += self._cubic_energy(x)
        return e

    def _build_cubic_operators(self):
        """Face form of the cubic term: ``Σ_e k_e V_e = Σ_f m_f · u_f`` with ``m_f`` the area normal
        ``(p1 − p0) × (p2 − p0)`` of face ``f`` and ``u = U x`` linear: ``V_e = (x3 − x0) · m(T0)``,
        so ``U`` has ``+k_e`` at ``(T0_e, x3_e)`` and ``−k_e`` at ``(T0_e, x0_e)``. The gradient
        operator ``Z = [Uᵀ | corner scatter]`` (``n × 4m``) acts on ``[m_f, corner0, corner1, corner2]``.
        Both have fixed patterns: a change of ``θ̄`` only recomputes their values."""
        hs, m, n = self.hinges, len(self.faces), self.n_vertices
        if self._cubic_patterns is None:
            rows = np.concatenate([hs.faces[:, 0], hs.faces[:, 0]])
            cols = np.concatenate([hs.vertices[:, 3], hs.vertices[:, 0]])
            corner_vertices = np.concatenate(self._faces_c)
            self._cubic_patterns = (
                FixedPattern(rows, cols, (m, n)),
                FixedPattern(np.concatenate([cols, corner_vertices]), np.concatenate([rows, m + np.arange(3 * m)]),
                             (n, 4 * m)),
            )
        pu, pz = self._cubic_patterns
        k = self.cubic_coefficients
        self._U = pu.matrix(np.concatenate([k, -k]))
        self._cubic_scatter = pz.matrix(np.concatenate([k, -k, np.ones(3 * m)]))

    def _cubic_gradient(self, x, want_energy=False):
        """``∇ Σ_f m_f · u_f = Uᵀ m + Σ_f (corner k: (p_{k+1} − p_{k+2}) × u_f)`` (components kept apart)."""
        comps = [np.ascontiguousarray(x[:, d]) for d in range(3)]
        p = [[np.take(c, idx) for c in comps] for idx in self._faces_c]
        a = [p[1][d] - p[0][d] for d in range(3)]
        b = [p[2][d] - p[0][d] for d in range(3)]
        c = [p[1][d] - p[2][d] for d in range(3)]
        u = [self._U @ comps[d] for d in range(3)]

        def cross(v, w):
            return (v[1] * w[2] - v[2] * w[1], v[2] * w[0] - v[0] * w[2], v[0] * w[1] - v[1] * w[0])

        mf = cross(a, b)
        c0, c1, c2 = cross(c, u), cross(b, u), cross(u, a)
        grad = np.empty((self.n_vertices, 3))
        for d in range(3):
            grad[:, d] = self._cubic_scatter @ np.concatenate([mf[d], c0[d], c1[d], c2[d]])
        if not want_energy:
            return grad
        return float(np.dot(mf[0], u[0]) + np.dot(mf[1], u[1]) + np.dot(mf[2], u[2])), grad

    def gradient(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, float)
        g = self.plate_q @ x
        if self._curved:
            g += self._cubic_gradient(x)
        return g

    def energy_and_gradient(self, x: np.ndarray):
        x = np.asarray(x, float)
        qx = self.plate_q @ x
        e = self.plate_energy(x)
        if self._curved:
            ec, gc = self._cubic_gradient(x, want_energy=True)
            return e + ec, qx + gc
        return e, qx

    def plate_gradient(self, x: np.ndarray) -> np.ndarray:
        """``Q̄_θ̄ x`` alone ``(n, 3)`` (the linear plate force is minus this)."""
        return self.plate_q @ np.asarray(x, float)

    def hessian(self, x: np.ndarray) -> sp.csr_matrix:
        h = self.rest_hessian().copy()
        if self._curved:
            e0, e1, e2 = _edge_vectors(np.asarray(x, float), self.hinges.vertices)
            hv = _edge_hess_to_stencil(_triple_hessian_e(e0, e1, e2))
            blocks = self.cubic_coefficients[:, None, None] * hv
            h = (h + self._assemble(blocks)).tocsr()
            h.sort_indices()
        return h

    def rest_hessian(self) -> sp.csr_matrix:
        if self._rest_hessian is None:
            m = sp.kron(self.plate_q, sp.identity(3), format="csr")
            m.sort_indices()
            self._rest_hessian = m
        return self._rest_hessian
