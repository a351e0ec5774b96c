"""Time stepping of shells: Newmark (ch. 4 §4), explicit Newmark and backward Euler, with the implicit
equations solved by inexact Newton on a constant prefactored Jacobian (ch. 5 §6, §6.2; ch. 12).

One step of length ``h`` from ``(x_n, v_n, a_n)`` to ``(x, v, a)`` for ``M a = f(x, v, t)``:

* Newmark (β, γ) — ``x = x̂ + βh² a``, ``v = v̂ + γh a`` with the predictors
  ``x̂ = x_n + h v_n + (½ − β)h² a_n``, ``v̂ = v_n + (1 − γ)h a_n``; ``β = ¼, γ = ½`` (the default,
  "average acceleration": no numerical damping, energy and angular momentum exact for linear forces);
  ``β = 0, γ = ½`` is explicit (velocity Verlet);
* backward Euler — ``x = x̂ + h² a``, ``v = v̂ + h a`` with ``x̂ = x_n + h v_n``, ``v̂ = v_n``
  (numerically damped, ch. 12 §3.2).

Both implicit schemes are ``x = x̂ + c_x h² a``, ``v = v̂ + c_v h a`` (``c_x = β, c_v = γ`` or ``1, 1``),
so the step solves, on the free (unpinned) DOFs,

    G(x) = M (x − x̂) − c_x h² f(x, v(x)) = 0,        v(x) = v̂ + c_v/(c_x h) (x − x̂),

with forces ``f = −∇E(x) + M g + f_wind − c_air M v − c_θ Σ θ̇ ∇θ``. Wind is evaluated once per step at
the step's start (explicit); everything else is implicit. Newton's Jacobian is
``J = M + c_x h² ∇²E + c_v h (c_air M + D)``; the **inexact** Newton iteration
``x ← x − J̃⁻¹ G(x)`` uses the constant ``J̃ = M(1 + c_v h c_air) + c_x h² K̄ + c_v h D̄`` (``K̄`` the
energy's rest Hessian — ``Q̄ ⊗ I₃`` plus the rest membrane stiffness —, ``D̄`` the isotropic rest hinge
damping matrix of :func:`.forces.isotropic_damping_matrix`), factorised once and turned with the sheet:
each iteration applies ``(I ⊗ R) J̃⁻¹ (I ⊗ Rᵀ)`` with ``R`` the best rigid rotation of the rest shape
onto the current iterate (:func:`best_rotation`; exact because ``M`` is a scalar per vertex), so a tumbling
hat keeps a good Jacobian for free; the right-hand side is
always the full nonlinear ``G``, so the converged step is the same as with the exact Jacobian (only the
rate of convergence differs, ch. 5 §6). A factorisation costs tens of iterations, so the cheap iterations
go on while they make progress; when neither the residual nor the step contracts any more
(``‖G_k‖ > stall_ratio ‖G_{k−1}‖`` and ``max|Δx_k| > stall_ratio max|Δx_{k−1}|``, default 0.9 — ``‖G‖``
alone rises now and then on the way in while the steps keep shrinking, and such a refresh two
iterations before convergence cost 17 instead of 14 factorisations on the rubber tube of
``benchmarks/shells_jacobian.py``), or after half of ``max_newton`` iterations without converging, the exact Jacobian is assembled
at the current iterate and factorised (counted in ``stats['jacobian_refactorisations']``; springs
enter with their compressive part clamped so it stays SPD); it then serves as the approximate Jacobian
of the following steps until it stalls in turn. Between factorisations the iterates' secant pairs
``(s, y) = (Δx, ΔG)`` correct the factor's direction (L-BFGS two-loop recursion with the factor's solve as
the initial inverse Hessian, ``quasi_newton_memory`` pairs, default 8, 0 = the plain inexact Newton;
pairs with ``sᵀy ≤ 0`` are skipped and the memory is emptied at every factorisation): the right-hand side
is still the full ``G`` and the convergence test the same, so the converged step is unchanged, but a
stale factor converges in fewer iterations. Stiff, fast-moving cloth (membrane stiffness ≫ m/h²)
needs a current Jacobian every step: with ``upfront_refresh=True`` (default), after a step that
refreshed, the next one refreshes at its start — one factorisation per step instead of a wasted
iteration plus one, measured 1.6× faster on a tumbling rubber shell — and every 8th step tries the kept
matrix first, so calm phases go back to no factorisation at all. ``jacobian='EXACT'``
assembles and factorises ``J`` at every iteration (full Newton, for comparison).

Convergence, with ``L`` the diagonal of the rest shape's bounding box: ``max_i |G_i| / m_i ≤ newton_tol × L``
(the residual as a displacement — an approximate Jacobian cannot fake it), or, with a Jacobian assembled
at an iterate of this step, a full Newton step ``max |Δx| ≤ newton_tol × L``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..sparse_cholesky import NotPositiveDefiniteError, SparseCholesky

__all__ = ["SCHEMES", "scheme_coefficients", "predict", "best_rotation", "ImplicitSolver", "StepState"]

SCHEMES = ("NEWMARK", "EXPLICIT", "BACKWARD_EULER", "LINEARLY_IMPLICIT")


def scheme_coefficients(integrator: str) -> tuple[float, float]:
    """``(c_x, c_v)`` of the integrator: Newmark ``(¼, ½)``, explicit ``(0, ½)``, backward Euler ``(1, 1)``
    (also its one-Newton-step form, :mod:`.linear_implicit`)."""
    if integrator == "NEWMARK":
        return 0.25, 0.5
    if integrator == "EXPLICIT":
        return 0.0, 0.5
    if integrator in ("BACKWARD_EULER", "LINEARLY_IMPLICIT"):
        return 1.0, 1.0
    raise ValueError(f"unknown integrator {integrator!r}; use one of {', '.join(SCHEMES)}")


def predict(integrator: str, h: float, x, v, a):
    """The predictors ``(x̂, v̂)`` ``(n, 3)`` of the step (module docstring)."""
    if integrator == "BACKWARD_EULER":
        return x + h * v, v.copy()
    beta, gamma = scheme_coefficients(integrator)
    return x + h * v + (0.5 - beta) * h * h * a, v + (1.0 - gamma) * h * a


def best_rotation(rest, x, masses) -> np.ndarray:
    """The rotation ``R`` ``(3, 3)`` that best maps the rest shape onto ``x`` (mass-weighted Kabsch):
    ``argmin Σ m_i |R (x̄_i − c̄) − (x_i − c)|²``."""
    w = masses / masses.sum()
    a = rest - w @ rest
    b = x - w @ x
    U, _, Vt = np.linalg.svd((b * w[:, None]).T @ a)
    d = np.sign(np.linalg.det(U @ Vt)) or 1.0
    return U @ np.diag([1.0, 1.0, d]) @ Vt


def _is_spring_term(term) -> bool:
    return hasattr(term, "rest_lengths") and hasattr(term, "stiffness") and hasattr(term, "edges")


def spring_gauss_newton_blocks(term, x, compression="CLAMP") -> tuple[np.ndarray, np.ndarray]:
    """``(edges (k, 2), b (k, 3, 3))``: each spring's PSD Hessian block ``b`` (N/m) of
    :func:`spring_gauss_newton_hessian` (the edge's ``(6, 6)`` matrix is ``[[b, −b], [−b, b]]``);
    ``compression`` as there."""
    e = np.asarray(term.edges, np.int64)
    d = x[e[:, 1]] - x[e[:, 0]]
    squared = np.einsum("ij,ij->i", d, d)
    inverse = np.divide(1.0, squared, out=np.zeros_like(squared), where=squared > 0.0)  # 1/|e|² (0 for e = 0)
    strain = 1.0 - np.asarray(term.rest_lengths, float) * np.sqrt(inverse)  # 1 − |ē|/|e|
    if isinstance(compression, str):
        if compression not in ("CLAMP", "ABSOLUTE"):
            raise ValueError("compression must be 'CLAMP', 'ABSOLUTE' or a boolean per spring")
        strain = np.abs(strain) if compression == "ABSOLUTE" else np.maximum(strain, 0.0)
    else:  # per spring: True = absolute
        strain = np.where(np.asarray(compression, bool), np.abs(strain), np.maximum(strain, 0.0))
    transverse = np.where(squared > 0.0, strain, 0.0)  # s of 2k (êêᵀ + s (I − êêᵀ))
    k2 = 2.0 * np.asarray(term.stiffness, float)
    # 2k ((1 − s) êêᵀ + s I) = (2k (1 − s) / |e|²) e eᵀ + 2k s I
    b = ((k2 * (1.0 - transverse) * inverse)[:, None] * d)[:, :, None] * d[:, None, :]
    b[:, [0, 1, 2], [0, 1, 2]] += (k2 * transverse)[:, None]
    return e, b


def spring_gauss_newton_hessian(term, x, compression="CLAMP") -> sp.csr_matrix:
    """The spring Hessian made PSD: ``2k (êêᵀ + s (I − êêᵀ))`` per edge on its two vertices ``(3n, 3n)``, exact for
    stretched springs (the tension's geometric stiffness is what a hanging cloth needs). The exact
    transverse factor ``1 − |ē|/|e|`` is negative for a compressed spring; ``compression`` ``'CLAMP'`` takes
    ``s = max(0, ·)`` (no transverse stiffness), ``'ABSOLUTE'`` ``s = |·|`` (the absolute-eigenvalue
    projection, which keeps a vertex among compressed springs from moving freely across them within one
    linearly implicit substep), or a boolean ``(k,)`` per spring (``True``: absolute)."""
    e, b = spring_gauss_newton_blocks(term, x, compression)
    blocks = np.concatenate([np.concatenate([b, -b], 2), np.concatenate([-b, b], 2)], 1)  # (k, 6, 6)
    if hasattr(term, "_assemble"):  # the membrane's own kept pattern (one bincount instead of a COO sort)
        return term._assemble(e, blocks)
    dof = np.concatenate([3 * e[:, :1] + np.arange(3), 3 * e[:, 1:] + np.arange(3)], 1)  # (k, 6)
    rows = np.repeat(dof, 6, axis=1).ravel()
    cols = np.tile(dof, (1, 6)).ravel()
    n3 = 3 * len(x)
    return sp.csr_matrix((blocks.ravel(), (rows, cols)), shape=(n3, n3))


class StepState:
    """Work arrays of one step (positions with the pinned rows already prescribed)."""

    __slots__ = ("x", "v", "a", "iterations", "refactorisations", "converged", "residual")

    def __init__(self, x, v, a, iterations, refactorisations, converged, residual):
        self.x, self.v, self.a = x, v, a
        self.iterations = iterations
        self.refactorisations = refactorisations
        self.converged = converged
        self.residual = residual


def _factor(matrix: sp.spmatrix, order: np.ndarray | None, symmetric: bool, cholesky: SparseCholesky | None = None):
    """A solve function for ``matrix`` (already restricted to the free DOFs): a sparse Cholesky factor
    (``cholesky``, :mod:`solvers.sparse_cholesky`, analysed once per pattern) when one is given and the
    matrix is positive definite — CHOLMOD is 10–13× faster than SuperLU here — else SuperLU's LU
    (``symmetric``: known SPD; otherwise with a pivot threshold, for an indefinite exact Jacobian)."""
    A = sp.csc_matrix(matrix)
    if cholesky is not None and cholesky.backend == "CHOLMOD":
        try:
            return cholesky.factor(A).solve
        except NotPositiveDefiniteError:
            pass
    if order is None:
        if symmetric:  # solves dominate: COLAMD gives the sparsest factors here
            lu = spla.splu(A)
        else:  # refactorisations dominate: a symmetric ordering factorises 1.5–2.5× faster
            lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.01, options={"SymmetricMode": True})
        return lu.solve
    Ap = A[order][:, order].tocsc()
    if symmetric:
        lu = spla.splu(Ap, permc_spec="NATURAL", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    else:
        lu = spla.splu(Ap, permc_spec="NATURAL", diag_pivot_thresh=0.1, options={"SymmetricMode": True})
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))

    def solve(b):
        return lu.solve(np.ascontiguousarray(b[order]))[inverse]

    return solve


class ImplicitSolver:
    """The (inexact) Newton solve of one implicit step on the free DOFs; keeps its factorisation.

    Parameters
    ----------
    energy : the shell energy (``.gradient(x)``, ``.hessian(x)``, ``.rest_hessian()``).
    masses : ``(n,)`` kg.
    free : ``(n,)`` bool, the unpinned vertices.
    h : step length s; ``c_x, c_v`` the scheme coefficients (:func:`scheme_coefficients`).
    air_damping : ``c_air`` 1/s.
    bending : the bending term (``.hinge_angle_gradients(x)``) or ``None``; ``bending_damping`` c_θ N·m·s.
    rest_damping : the constant hinge damping matrix ``D̄`` ``(3n, 3n)`` or ``None``.
    jacobian : ``'CONSTANT'`` or ``'EXACT'``.
    order : ``(n,)`` vertex elimination order (fill-reducing) or ``None`` (SuperLU's COLAMD).
    length_scale : ``L`` m of the convergence test; ``newton_tol``, ``max_newton``, ``stall_ratio``.
    """

    def __init__(self, energy, masses, free, h, c_x, c_v, *, air_damping=0.0, bending=None, bending_damping=0.0,
                 rest_damping=None, jacobian="CONSTANT", order=None, length_scale=1.0, newton_tol=1e-8,
                 max_newton=20, stall_ratio=0.9, rest_vertices=None, upfront_refresh=True, quasi_newton_memory=8):
        self.energy = energy
        self.rest_vertices = None if rest_vertices is None else np.asarray(rest_vertices, float)
        self.n = len(masses)
        self.masses = np.asarray(masses, float)
        self.free = np.asarray(free, bool)
        self.h, self.c_x, self.c_v = float(h), float(c_x), float(c_v)
        self.air_damping = float(air_damping)
        self.bending = bending
        self.bending_damping = float(bending_damping)
        self.jacobian = jacobian
        self.length_scale = float(length_scale)
        self.newton_tol = float(newton_tol)
        self.max_newton = int(max_newton)
        self.stall_ratio = float(stall_ratio)
        self.quasi_newton_memory = int(quasi_newton_memory)
        self.contact_lag_updates = 0
        self.contact_exact_hessian = False  # True: contact steps factorise the exact energy Hessian (SPD fallback; measured slower on a cotton drape: 1,266 vs 1,058 iterations)
        self._factor_is_exact = False
        self.free_vertices = np.flatnonzero(self.free)
        self.free_dofs = (3 * self.free_vertices[:, None] + np.arange(3)).ravel()
        self.mass_dof = np.repeat(self.masses, 3)
        if order is not None:
            rank = np.empty(self.n, np.int64)
            rank[np.asarray(order)] = np.arange(self.n)
            free_rank = rank[self.free_vertices]
            vorder = np.argsort(free_rank, kind="stable")  # free vertices in elimination order
            self.dof_order = (3 * vorder[:, None] + np.arange(3)).ravel()
        else:
            self.dof_order = None
        self.refactorisations = 0
        self._cholesky = SparseCholesky(block_size=3)  # refreshed Jacobians (the constant one has its own)
        self._solve = None
        self._const_solve = None
        self._rotation = np.eye(3)
        self._refresh_mode = False
        self.upfront_refresh = bool(upfront_refresh)
        self._steps_since_try = 0
        self.trace = None  # a list to record (iteration, |G|, α, max|Δx|, Φ, iterations since refresh)
        self._contact_factor = False  # the kept factor includes the last step's contact blocks
        if len(self.free_dofs) and jacobian == "CONSTANT":
            K = energy.rest_hessian()
            J = self._mass_matrix() + (self.c_x * self.h ** 2) * sp.csr_matrix(K)
            if rest_damping is not None:
                J = J + (self.c_v * self.h) * rest_damping
            raw = _factor(self._restrict(J), self.dof_order, symmetric=True, cholesky=SparseCholesky(block_size=3))
            self._solve = self._const_solve = self._rotating(raw, np.eye(3))

    # --- matrices -----------------------------------------------------------------------------
    def _mass_matrix(self):
        return sp.diags(self.mass_dof * (1.0 + self.c_v * self.h * self.air_damping), format="csr")

    def _restrict(self, A):
        A = sp.csr_matrix(A)
        return A[self.free_dofs][:, self.free_dofs]

    def exact_jacobian(self, x):
        """``M(1 + c_v h c_air) + c_x h² ∇²E(x) + c_v h D(x)`` on the free DOFs."""
        from .forces import bending_damping_matrix

        J = self._mass_matrix() + (self.c_x * self.h ** 2) * sp.csr_matrix(self.energy.hessian(x))
        if self.bending is not None and self.bending_damping > 0:
            _, g, ids = self.bending.hinge_angle_gradients(x)
            J = J + (self.c_v * self.h) * bending_damping_matrix(self.bending_damping, g, ids, self.n)
        return self._restrict(J)

    def refreshed_jacobian(self, x):
        """The SPD Jacobian of a refresh at ``x``: like :meth:`exact_jacobian`, but edge springs contribute
        their Hessian with the compressive part clamped (:func:`spring_gauss_newton_hessian`), so the
        membrane never makes a Newton direction an ascent direction of the step's potential."""
        from .forces import bending_damping_matrix

        terms = getattr(self.energy, "terms", None)
        if terms is None:
            K = sp.csr_matrix(self.energy.hessian(x))
        else:
            K = None
            for t in terms:
                Kt = spring_gauss_newton_hessian(t, x) if _is_spring_term(t) else sp.csr_matrix(t.hessian(x))
                K = Kt if K is None else K + Kt
        J = self._mass_matrix() + (self.c_x * self.h ** 2) * K
        if self.bending is not None and self.bending_damping > 0:
            _, g, ids = self.bending.hinge_angle_gradients(x)
            J = J + (self.c_v * self.h) * bending_damping_matrix(self.bending_damping, g, ids, self.n)
        return self._restrict(J)

    def _rotating(self, raw, reference):
        """A solve with the factor ``raw`` of a Jacobian assembled at orientation ``reference`` (3, 3),
        turned to the current orientation ``R``: ``(I ⊗ R_rel) J⁻¹ (I ⊗ R_relᵀ)``, ``R_rel = R Rrefᵀ``
        (exact for a rigidly turned state because M is a scalar per vertex)."""

        def solve(b):
            R = self._rotation @ reference.T
            return (raw((b.reshape(-1, 3) @ R).ravel()).reshape(-1, 3) @ R.T).ravel()

        return solve

    def _refactor(self, x, exact=False, contact=None, clamped=False):
        if contact is not None:
            # the exact energy Hessian (compressed springs' negative stiffness included: a draped, compressed
            # stiff membrane converges linearly without it), unless that gave no descent direction; the
            # contact blocks are fixed in space (colliders are prescribed): no rotating wrapper
            use_exact = (exact or self.contact_exact_hessian) and not clamped
            J = self.exact_jacobian(x) if use_exact else self.refreshed_jacobian(x)
            self._factor_is_exact = use_exact
            J = J + (self.c_x * self.h ** 2) * self._restrict(contact.hessian(x))
            self._contact_active = contact.active(x)[0]
            self._solve = _factor(J, self.dof_order, symmetric=False, cholesky=self._cholesky)
            self._contact_factor = True
            self.refactorisations += 1
            return
        self._contact_factor = False
        J = self.exact_jacobian(x) if exact else self.refreshed_jacobian(x)
        raw = _factor(J, self.dof_order, symmetric=False, cholesky=self._cholesky)
        if self.rest_vertices is not None and not exact:
            R = best_rotation(self.rest_vertices, x, self.masses)
            self._rotation = R
            self._solve = self._rotating(raw, R)
        else:
            self._solve = raw
        self.refactorisations += 1

    def _direction(self, G, memory):
        """``−H G``: the factor's solve, corrected by the L-BFGS pairs ``memory`` [(s, y, 1/sᵀy)] of this step's
        accepted iterates (two-loop recursion with the factor as the initial inverse Hessian)."""
        if not memory:
            return -self._solve(G)
        q = G.copy()
        coefficients = []
        for s_k, y_k, rho in reversed(memory):
            a = rho * float(s_k @ q)
            coefficients.append(a)
            q -= a * y_k
        r = self._solve(q)
        for (s_k, y_k, rho), a in zip(memory, reversed(coefficients)):
            r += s_k * (a - rho * float(y_k @ r))
        return -r

    # --- forces, merit and residual ---------------------------------------------------------
    def forces(self, x, v, external, with_energy=False):
        """``f = −∇E(x) + external − c_air M v − c_θ Σ θ̇ ∇θ`` ``(n, 3)`` N (and ``(E, Σ θ̇²)`` if asked)."""
        if with_energy:
            E, grad = self.energy.energy_and_gradient(x)
        else:
            E, grad = 0.0, self.energy.gradient(x)
        f = external - np.asarray(grad, float).reshape(-1, 3)
        if self.air_damping:
            f -= self.air_damping * self.masses[:, None] * v
        theta_dot_sq = 0.0
        if self.bending is not None and self.bending_damping > 0:
            from .forces import bending_damping_forces

            _, g, ids = self.bending.hinge_angle_gradients(x)
            fd, theta_dot = bending_damping_forces(self.bending_damping, g, ids, v)
            f += fd
            theta_dot_sq = float(theta_dot @ theta_dot)
        return f, float(E), theta_dot_sq

    def solve(self, x_hat, v_hat, x0, v_pinned, external, contact=None) -> StepState:
        """Solve the step from the initial guess ``x0`` ``(n, 3)`` (pinned rows prescribed in it).

        ``v_pinned`` ``(n, 3)`` holds the pinned vertices' velocities (other rows ignored); ``external``
        ``(n, 3)`` N the forces that do not depend on the state (gravity, wind).

        Globalisation: the step problem is the minimisation of the incremental potential
        ``Φ(x) = ½|x − x̂|²_M + c_x h² (E(x) − f_extᵀx + c_air Σ m (v̂·u + ½ k_v |u|²) + c_θ/(2k_v) Σ θ̇²)``
        (``u = x − x̂``, ``k_v = c_v/(c_x h)``; ``∇Φ = G`` up to the hinge-damping curvature term), so every
        Newton direction is followed by a backtracking (Armijo) line search on ``Φ``; a direction of the
        exact (possibly indefinite) Jacobian that is not a descent direction is replaced by the
        constant-Jacobian one (SPD).

        ``contact`` (a :class:`.contact.ContactPotential` or ``None``) adds ``c_x h² (E_n + D_t)`` to ``Φ`` and
        ``G``: the step then starts from a Jacobian assembled at the Newton start with the contact's
        Gauss–Newton blocks (refreshed with them on a stall or when the set of acting contacts changes); the
        normal forces of the friction term are those of the step's start, re-frozen once at the first
        iterate (``contact_lag_updates``, with a refactorisation: the friction stiffness scales with them).
        """
        h2 = self.c_x * self.h * self.h
        kv = self.c_v / (self.c_x * self.h)
        free = self.free
        x = np.array(x0, float)
        fd = self.free_dofs
        m = self.masses[:, None]
        ext = external

        def evaluate(xc):
            u = xc - x_hat
            vc = np.where(free[:, None], v_hat + kv * u, v_pinned)
            f, E, tdsq = self.forces(xc, vc, ext, with_energy=True)
            G = (m * u - h2 * f).ravel()[fd]
            uf = np.where(free[:, None], u, 0.0)
            phi = 0.5 * float(np.sum(m * uf * uf)) + h2 * (E - float(np.sum(ext * np.where(free[:, None], xc, 0.0))))
            if self.air_damping:
                phi += h2 * self.air_damping * float(np.sum(m * (v_hat * uf + 0.5 * kv * uf * uf)))
            if tdsq:
                phi += h2 * self.bending_damping / (2.0 * kv) * tdsq
            if contact is not None:
                Ec, gc = contact.energy_gradient(xc)
                G = G + h2 * gc.ravel()[fd]
                phi += h2 * Ec
            return G, vc, phi

        if self.rest_vertices is not None and self.jacobian == "CONSTANT":
            self._rotation = best_rotation(self.rest_vertices, x, self.masses)
        # a stiff, moving sheet needs a current Jacobian: after a step that had to refresh, refresh at
        # the start of the next one (every 8th step tries the kept one first, to notice calm phases)
        self._steps_since_try += 1
        upfront = (self.upfront_refresh and self.jacobian == "CONSTANT" and self._refresh_mode
                   and self._steps_since_try < 8)
        if not upfront:
            self._steps_since_try = 0
        inv_mass_dof = 1.0 / self.mass_dof[fd]

        def residual_displacement(Gv):
            # |M⁻¹G|∞: how far the residual force would move a vertex held by its mass alone (an upper
            # bound of the error that needs no Jacobian, so an inexact one cannot fake convergence)
            return float(np.abs(Gv * inv_mass_dof).max(initial=0.0))

        damped = self.bending is not None and self.bending_damping > 0
        if contact is not None and len(contact) == 0:
            contact = None
        if contact is not None:
            contact.update_normal_forces(contact.start_positions())  # lagged: the normal forces at the step's start
        elif self._contact_factor:  # the kept factor holds the last step's contacts: back to the constant one
            self._solve = self._const_solve
            self._contact_factor = False
        G, v, phi = evaluate(x)
        r_prev = float(np.linalg.norm(G))
        iterations = 0
        refac0 = self.refactorisations
        converged = len(fd) == 0
        since_refresh = 0
        scale = self.newton_tol * self.length_scale
        exact_now = False
        if (upfront or contact is not None) and len(fd) and self.jacobian != "EXACT":
            self._refactor(x, contact=contact)
            exact_now = True
        lag_updates = 0
        step_prev = np.inf  # the last accepted step's max |Δx|
        memory = []  # L-BFGS pairs since the last factorisation (constant-Jacobian mode)
        memory_refac = self.refactorisations
        use_memory = self.jacobian == "CONSTANT" and self.quasi_newton_memory > 0
        while not converged and iterations < self.max_newton:
            if contact is not None and 0 < iterations and lag_updates < self.contact_lag_updates:
                contact.update_normal_forces(x)  # friction's normal forces at this iterate
                lag_updates += 1
                G, v, phi = evaluate(x)
                if contact.has_friction():  # its stiffness changed with them
                    self._refactor(x, contact=contact)
                    exact_now = True
                    since_refresh = 0
            if self.jacobian == "EXACT" or self._solve is None:
                self._refactor(x, exact=self.jacobian == "EXACT", contact=contact)
                exact_now = True
            if self.jacobian == "CONSTANT" and self.rest_vertices is not None and iterations:
                self._rotation = best_rotation(self.rest_vertices, x, self.masses)  # follow the iterate
            if self.refactorisations != memory_refac:
                memory, memory_refac = [], self.refactorisations  # a new factor: the pairs were relative to the old one
            dx = self._direction(G, memory)
            slope = float(G @ dx)
            if slope >= 0.0 and memory:
                memory = []
                dx = -self._solve(G)
                slope = float(G @ dx)
            if slope >= 0.0 and (self.jacobian == "EXACT" or (contact is not None and self._factor_is_exact)):
                self._refactor(x, contact=contact, clamped=True)  # indefinite exact Jacobian, not a descent direction: the SPD refresh
                dx = -self._solve(G)
                slope = float(G @ dx)
            if float(np.abs(dx).max(initial=0.0)) <= scale and exact_now:
                # below the tolerance: take it without a line search (Φ differences are round-off here)
                x = x.copy()
                x.reshape(-1)[fd] += dx
                G, v, phi = evaluate(x)
                r_prev = float(np.linalg.norm(G))
                iterations += 1
                converged = True
                break
            alpha = 1.0
            accepted = False
            for _ in range(12 if contact is None else 40):
                x_try = x.copy()
                x_try.reshape(-1)[fd] += alpha * dx
                G_try, v_try, phi_try = evaluate(x_try)
                r_try = float(np.linalg.norm(G_try))
                if not np.isfinite(phi_try) or not np.isfinite(r_try):
                    alpha *= 0.5
                    continue
                tiny = 1e-13 * (abs(phi) + abs(phi_try))
                # Armijo on Φ; or round-off level Φ with a smaller residual; or (hinge damping makes Φ
                # only approximate) a sufficient decrease of the residual itself
                if (phi_try <= phi + 1e-4 * alpha * slope or (phi_try <= phi + tiny and r_try <= r_prev)
                        or (damped and r_try <= (1.0 - 1e-4 * alpha) * r_prev)):
                    accepted = True
                    break
                alpha *= 0.5
            iterations += 1
            since_refresh += 1
            if not accepted:
                if exact_now or self.jacobian == "EXACT":
                    break  # no progress possible
                self._refactor(x, contact=contact)
                exact_now = True
                since_refresh = 0
                continue
            if use_memory:
                s_k = alpha * dx
                y_k = G_try - G
                sy = float(s_k @ y_k)
                if sy > 1e-12 * float(np.linalg.norm(s_k) * np.linalg.norm(y_k)):
                    memory.append((s_k, y_k, 1.0 / sy))
                    if len(memory) > self.quasi_newton_memory:
                        memory.pop(0)
            x, G, v, phi = x_try, G_try, v_try, phi_try
            r = r_try
            step = alpha * float(np.abs(dx).max(initial=0.0))
            if self.trace is not None:
                self.trace.append((iterations, r, alpha, step, phi, since_refresh))
            # the error left after a full step of a contracting iteration: θ/(1 − θ)·|Δx| with θ = |Δx_k|/|Δx_{k−1}|
            # (Hairer & Wanner's stopping rule for simplified Newton, which holds for a kept, inexact factor too:
            # a stale factor that is too stiff gives small steps but a θ near 1). Without it a step that had
            # converged with the kept factor was not recognised — the exact-factor test needs a refactorisation and
            # |M⁻¹G| is far above the error of stiff cloth — and the iteration, at round-off level on a saddle of Φ
            # (hanging cotton), walked away from the solution. With 0.1 × the tolerance (Hairer's κ): a 16 × 16
            # cotton sheet hanging from an edge, 24 steps, 1,110 → 710 iterations; the stalling stiff sheet of the
            # tests stays within 5e-6 of the exact-Jacobian run
            theta = step / step_prev if 0.0 < step_prev < np.inf else np.inf  # none on the first iteration
            contracted = alpha == 1.0 and theta < 1.0 and theta / (1.0 - theta) * step <= 0.1 * scale
            if ((alpha == 1.0 and step <= scale and exact_now) or contracted or r == 0.0
                    or residual_displacement(G) <= scale):
                converged = True
                r_prev = r
                break
            # stalled: neither the residual nor the step contracts (‖G‖ alone is not monotone under an
            # inexact Jacobian — it rises now and then on the way in while the steps keep shrinking)
            stalled = ((r > self.stall_ratio * r_prev and step > self.stall_ratio * step_prev)
                       or since_refresh >= max(self.max_newton // 2, 2))
            step_prev = step
            if contact is not None and not stalled and not np.array_equal(contact.active(x)[0], self._contact_active):
                self._refactor(x, contact=contact)  # the active contacts changed: their stiffness is missing
                exact_now = True
                since_refresh = 0
                r_prev = r
                continue
            if stalled and self.jacobian != "EXACT" and since_refresh >= 2 - (iterations == since_refresh):
                self._refactor(x, contact=contact)
                exact_now = True
                since_refresh = 0
            r_prev = r
        if self.jacobian == "CONSTANT":
            self._refresh_mode = self.refactorisations > refac0
        a = np.where(free[:, None], (x - x_hat) / h2, 0.0)
        return StepState(x, v, a, iterations, self.refactorisations - refac0, converged, r_prev)
