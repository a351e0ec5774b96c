"""Linearly implicit backward Euler for shells: one Newton step per substep on the current SPD Jacobian,
contact and pins as velocity constraints inside the linear solve (ch. 12 §3.2; ch. 4 §4, ch. 5 §6).

Backward Euler ``M (v₁ − v₀) = h f(x₁, v₁)``, ``x₁ = x₀ + h v₁``, linearised once about ``(x₀, v₀)``
(Baraff & Witkin's step; one Newton iteration of the implicit step of :mod:`.integrators` from the
explicit guess ``x₀ + h v₀``)::

    (M (1 + h c_air) + h D + h² K) Δv = h (f(x₀, v₀) − h K v₀),   v₁ = v₀ + Δv,   x₁ = x₀ + h v₁

with ``f`` the full nonlinear force (elastic ``−∇E``, gravity, wind, air and hinge damping), ``K`` a
symmetric positive semidefinite stand-in of ``∇²E(x₀)`` — edge springs with their compressive part
clamped (:func:`.integrators.spring_gauss_newton_hessian`; at a vertex in contact, or released from one
this substep, its absolute value: with none, a released vertex among held neighbours moved across its
compressed springs at no cost, up to a quarter of the radius into a sphere it lay on), the cubic-shell / plate bending matrix
``Q̄_θ̄ ⊗ I₃`` (the same in every orientation), the nonlinear hinge's Gauss–Newton part
``Σ 2w_e ∇θ_e ∇θ_eᵀ`` at ``x₀``, St. Venant–Kirchhoff's own Hessian with each face's negative
eigenvalues set to zero — and ``D = c_θ Σ ∇θ∇θᵀ`` the
hinge-damping Jacobian. It costs one sparse factorisation per substep and no Newton loop, so a stiff
membrane (cotton: ``h²k/m ~ 10⁶``) and large rotations cost nothing extra; it is first-order accurate
and numerically damped (more substeps: less damping). Not energy-conserving: Newmark stays the default.
The linear system is solved by conjugate gradients preconditioned with the Cholesky factor of its edge
(1-ring) blocks, the hinges' wing-tip couplings lumped onto the diagonal
(:meth:`LinearlyImplicitStepper._solve`): that factor costs 3–4× less than the whole pattern's, and about
two iterations reach the default tolerance on cotton, four to six on paper (``linear_tolerance``, 1e-3 of
``Δv``: on a swinging sheet the difference it makes is a fifth to a hundredth of that between 2 and 4
substeps, and of the order of what a 1e-7 m nudge of its initial vertices grows to).

Linearised about the step's start, a spring that turns by φ within the step is stretched by ``1/cos φ − 1``
with nothing against it in the solve: with ``strain_limit`` the edges are then brought back within that
fraction of their rest length (:mod:`.strain_limit`; the moved vertices' velocities ``(x₁ − x₀)/h``).

Constraints enter the solve as a filter (Baraff & Witkin's ``S``, here in the preconditioned solve:
``(S A S + I − S) y = S (b − A z) + z``, ``Δv = y``): pinned vertices have all three components of
``Δv`` prescribed (they follow their track); a vertex that the guess ``x₀ + h (v₀ + h f_ext/m)``
(gravity and wind alone) brings within the clearance of the ground or a collider, plus a band of a
tenth of the sheet thickness (:meth:`.contact.ShellColliders.contacts`), has the normal
component of ``v₁`` relative to the collider prescribed so that it lands on the offset surface. Coulomb
friction acts inside the same solve, with the constraint's own impulse ``λ = n·(A Δv − b)`` (N·s,
outward) lagged by one substep: a sticking vertex — one that stayed within the cone last substep, or a
new contact at rest relative to the collider — has its whole velocity prescribed (the collider's), so
static friction holds the sheet consistently, until the tangential impulse that takes leaves the cone
``μ λ``; then it slides (Baraff & Witkin's lagged stick–slip). A sliding vertex gets the impulse ``μ λ``
against its slide as a force in the solve (a new contact: ``μ`` times the impulse that stops its approach
and holds its weight), so what friction takes is the sheet's response — a vertex that stiff springs drag
along keeps moving, a sheet sliding as a whole slows by ``μ λ / m`` — and where that turned its slide
round it sticks from the next substep on. Friction changes no velocity after the solve: a vertex's own
velocity change (``|Δv_t| ≤ μ λ / m``, the earlier rule) that its stiff springs did not see stored the
slide it took out as stretch — a stretched cotton sheet on a floor stayed stretched for ever, and one
lifted off a table by an edge gained up to 0.024 J in a substep and never came to rest. A constraint that
pulls (``λ < 0``) is left out of the next substep (Baraff & Witkin's release, lagged by one substep so
each substep factorises once): a vertex leaving the collider is not held to it. Vertices that still end
inside the clearance (new contacts the guess did not see) are projected out after the step (counted in
``stats['contact_fallbacks']``) and constrained from the next substep on.
"""

from __future__ import annotations

import inspect

import numpy as np
import scipy.sparse as sp

from .. import geometry as geo
from ..hinges import hinge_stencils
from ..sparse_cholesky import NotPositiveDefiniteError, SparseCholesky
from .block_system import VertexBlockPattern
from .contact import ground_contacts
from .forces import _stencil_matrix
from .integrators import _is_spring_term, spring_gauss_newton_blocks, spring_gauss_newton_hessian
from .strain_limit import EdgeIncidence, limit_strain

__all__ = ["LinearlyImplicitStepper", "psd_stiffness"]


def largest_singular_values(blocks: np.ndarray) -> np.ndarray:
    """``σ_max`` ``(k,)`` of each ``(k, 3, 3)`` block, from above within 1e-7 relative: the square root of the
    largest eigenvalue of ``G = BᵀB`` in closed form (the trigonometric solution of the symmetric 3 × 3
    characteristic cubic), elementwise — 2 ms for 18K blocks where LAPACK's batched SVD takes 40 ms."""
    b = np.asarray(blocks, float).reshape(-1, 9).T  # b[3 r + c] = B[:, r, c]
    c0, c1, c2 = b[[0, 3, 6]], b[[1, 4, 7]], b[[2, 5, 8]]  # the columns of each B
    g00, g11, g22 = (c0 * c0).sum(0), (c1 * c1).sum(0), (c2 * c2).sum(0)
    g01, g02, g12 = (c0 * c1).sum(0), (c0 * c2).sum(0), (c1 * c2).sum(0)
    q = (g00 + g11 + g22) / 3.0
    a, d, f = g00 - q, g11 - q, g22 - q
    off = g01 * g01 + g02 * g02 + g12 * g12
    p = np.sqrt((a * a + d * d + f * f + 2.0 * off) / 6.0)
    tiny = p <= 1e-150 * np.maximum(q, 1e-300)
    ps = np.where(tiny, 1.0, p)
    det = a * (d * f - g12 * g12) - g01 * (g01 * f - g12 * g02) + g02 * (g01 * g12 - d * g02)
    r = np.clip(det / (2.0 * ps ** 3), -1.0, 1.0)
    # + 1e-7 p: arccos near ±1 (a double eigenvalue) loses √ε of the spread p — an upper bound, exact
    # for multiples of a rotation (p = 0: the hinges' h² q̄ I₃)
    top = np.where(tiny, q, q + 2.0 * p * np.cos(np.arccos(r) / 3.0) + 1e-7 * p)
    return np.sqrt(np.maximum(top, 0.0))


class _PatternChanged(Exception):
    """The block pattern was widened: assemble the step's matrices again."""


def _hinge_gauss_newton(term, x) -> sp.csr_matrix:
    """``Σ_e 2 w_e ∇θ_e ∇θ_eᵀ`` ``(3n, 3n)`` at ``x`` for a nonlinear hinge term with ``rest_weights``."""
    _, g, ids = term.hinge_angle_gradients(x)
    weights = 2.0 * np.asarray(term.rest_weights, float)
    gflat = g.reshape(len(g), 12)
    return _stencil_matrix(weights[:, None, None] * gflat[:, :, None] * gflat[:, None, :], ids, term.n_vertices)


def _psd_hessian(term, x):
    """A term's own Hessian at ``x``, projected to positive semidefinite per element where it can be
    (St. Venant–Kirchhoff: ``hessian(x, project=True)``; its exact Hessian is indefinite under compression)."""
    kind = type(term)
    if kind not in _PROJECTS_HESSIAN:
        _PROJECTS_HESSIAN[kind] = "project" in inspect.signature(term.hessian).parameters
    return term.hessian(x, project=True) if _PROJECTS_HESSIAN[kind] else term.hessian(x)


_PROJECTS_HESSIAN: dict[type, bool] = {}  # term type → whether its hessian takes ``project`` (asked once)


def psd_stiffness(energy, x) -> sp.csr_matrix:
    """A symmetric positive semidefinite stand-in of ``∇²E(x)`` ``(3n, 3n)`` (module docstring).

    Springs: compressive part clamped; terms with ``rest_weights`` and ``hinge_angle_gradients``
    (the nonlinear hinge): Gauss–Newton part; cubic shells and plates: ``rest_hessian()`` (``Q̄_θ̄ ⊗ I₃``,
    rotation invariant); anything else: its own ``hessian(x)``, per element projected to positive
    semidefinite where the term offers it (``hessian(x, project=True)``: St. Venant–Kirchhoff).
    """
    terms = getattr(energy, "terms", [energy])
    K = None
    for t in terms:
        if _is_spring_term(t):
            Kt = spring_gauss_newton_hessian(t, x)
        elif hasattr(t, "rest_weights") and hasattr(t, "hinge_angle_gradients"):
            Kt = _hinge_gauss_newton(t, x)
        elif hasattr(t, "plate_q"):
            Kt = sp.csr_matrix(t.rest_hessian())
        else:
            Kt = sp.csr_matrix(_psd_hessian(t, x))
        K = Kt if K is None else K + Kt
    return sp.csr_matrix(K)


class LinearlyImplicitStepper:
    """One linearly implicit backward Euler substep of a :class:`.simulation.ShellSimulation` (module docstring).

    Keeps between substeps the vertex-block pattern and its analysed sparse Cholesky (:meth:`_setup`) and
    the contacts to release (module docstring).
    """

    def __init__(self, sim):
        self.sim = sim
        self._released = np.zeros(0, np.int64)  # contact vertices whose constraint pulled last substep
        self._sticking = np.zeros(0, np.int64)  # contact vertices held by static friction
        self._kinetic = np.zeros(0, np.int64)  # contact vertices sliding under kinetic friction (sorted)
        self._kinetic_impulse = np.zeros(0)  # their friction μλ (N·s) in the next substep's solve
        self._kinetic_direction = np.zeros((0, 3))  # and the unit direction of the slide it acts against
        self._impulse_step = None  # the substep length (s) those impulses were taken over
        self._constant_cache = None  # ((pattern, plate revisions), {substep length: constant blocks})
        self.blocks = None  # VertexBlockPattern of every system (set up on the first substep)
        self.cholesky = None  # SparseCholesky of the preconditioner, analysed on :attr:`narrow`
        self.pattern_setups = 0  # 1, or more if a term coupled vertices outside the pattern (it widens)
        self.narrow = None  # VertexBlockPattern of the faces' edges alone (the preconditioner's)
        self._wide_cholesky = None  # SparseCholesky on :attr:`blocks`, for a system PCG does not solve
        self.use_pcg = True  # False after repeated PCG failures: every later system is factorised whole
        self.pcg_failures = 0
        self._edges = self._incidence = self._edge_rest = self._inverse_masses = None  # strain limiting's, on first use

    def _limit_strain(self, x0, x1, v1, h):
        """``(x₁, v₁)`` with every edge within ``sim.strain_limit`` of its rest length
        (:func:`.strain_limit.limit_strain`, pinned vertices held), the moved vertices' velocities
        ``(x₁ − x₀)/h`` as backward Euler has them; counted in ``stats['strain_limited_edges']``."""
        sim = self.sim
        if self._edges is None:
            e = geo.unique_edges(sim.faces)[0].astype(np.int64)
            self._edges, self._incidence = e, EdgeIncidence(e, sim.n)
            self._edge_rest = geo.edge_lengths(sim.rest_vertices, e)
            self._inverse_masses = np.where(sim.free, 1.0 / sim.masses, 0.0)
        y, limited, _ = limit_strain(x1, self._edges, self._edge_rest, self._inverse_masses, sim.strain_limit,
                                     incidence=self._incidence)
        if not limited:
            return x1, v1
        sim.stats["strain_limited_edges"] += limited
        v = v1.copy()
        moved = np.flatnonzero(np.any(y != x1, axis=1))
        v[moved] = (y[moved] - x0[moved]) / h
        return y, v

    _LAGGED = ("_released", "_sticking", "_kinetic", "_kinetic_impulse", "_kinetic_direction", "_impulse_step")

    def lagged_state(self) -> tuple:
        """The contact state the next substep takes from this one (released, sticking and sliding vertices, the
        sliding ones' impulses and directions, and the substep length those impulses are for): to retake a
        substep (:meth:`.simulation.ShellSimulation._halving_substep`)."""
        return tuple(getattr(self, k) for k in self._LAGGED)

    def set_lagged_state(self, state: tuple) -> None:
        """Put back a :meth:`lagged_state`."""
        for k, value in zip(self._LAGGED, state):
            setattr(self, k, value)

    def forget_contacts(self) -> None:
        """Drop the lagged contact state (released and sticking vertices) of the previous substep: for a
        stepper that did not take the previous substep (:class:`.simulation.ShellSimulation`'s fallback)."""
        self._released = np.zeros(0, np.int64)
        self._sticking = np.zeros(0, np.int64)
        self._kinetic = np.zeros(0, np.int64)
        self._kinetic_impulse = np.zeros(0)
        self._kinetic_direction = np.zeros((0, 3))

    def _setup(self, x0) -> None:
        """The vertex-block pattern (every pair of vertices sharing a face or a hinge stencil: all that
        springs, St. Venant–Kirchhoff, hinges, cubic shells and hinge damping couple), its edge (1-ring)
        part and the sparse Cholesky of the preconditioner analysed on that
        (:class:`~solvers.sparse_cholesky.SparseCholesky`), once: patterns of the unconstrained ``M + h²K``
        with full 3 × 3 blocks, which hold every filtered system ``S A S``.
        (A constrained system loses the rows of held vertices: analysed on the first one, a sheet that
        starts at rest on a floor with friction got a diagonal pattern and 8× the fill later. Analysing
        the scalar pattern of a flat sheet instead misses the out-of-plane couplings that are zero there.)
        Constant parts: ``M (1 + h c_air)`` and ``h² Q̄_θ̄ ⊗ I₃`` of cubic shells and plates."""
        sim = self.sim
        f = sim.faces
        st = hinge_stencils(f, sim.n).vertices
        pairs_i = [f[:, [0, 1, 2]].ravel(), st[:, [0, 0, 0, 1, 1, 2]].ravel()]
        pairs_j = [f[:, [1, 2, 0]].ravel(), st[:, [1, 2, 3, 2, 3, 3]].ravel()]
        self._set_pattern(VertexBlockPattern((np.concatenate(pairs_i), np.concatenate(pairs_j)), sim.n))

    def _set_pattern(self, pattern: VertexBlockPattern) -> None:
        sim = self.sim
        self.blocks = pattern
        self.pattern_setups += 1
        f = sim.faces
        narrow = VertexBlockPattern((f[:, [0, 1, 2]].ravel(), f[:, [1, 2, 0]].ravel()), sim.n)
        index = pattern.block_index(narrow.bi, narrow.bj)
        if np.any(index < 0):
            raise RuntimeError("the edge pattern is not inside the block pattern")
        dropped = np.setdiff1d(np.arange(pattern.nb), index)
        self._wide_cholesky = None
        if len(dropped) == 0:
            narrow, index = pattern, np.arange(pattern.nb)
        self.narrow, self._narrow_index, self._dropped = narrow, index, dropped
        self._dropped_ends = (pattern.bi[dropped], pattern.bj[dropped])  # the vertices each is lumped onto
        self._dropped_mask = np.zeros(pattern.nb, bool)
        self._dropped_mask[dropped] = True
        self._spring_terms_clear = {}  # id(spring term) → whether its edges miss the dropped blocks
        self.cholesky = SparseCholesky(narrow.lower_matrix_pattern(), block_size=3)
        rows, cols = self.cholesky.lower_keys()
        if not (np.array_equal(rows, narrow.lower_rows) and np.array_equal(cols, narrow.lower_cols)):
            raise RuntimeError("the sparse Cholesky pattern differs from the block pattern")
        self._constant_parts()
        self.dropped_blocks_constant = True  # set by each substep's assembly (:meth:`_system_blocks`, :meth:`step`)

    def _plate_terms(self):
        return [t for t in getattr(self.sim.energy, "terms", [self.sim.energy])
                if hasattr(t, "plate_q") and not _is_spring_term(t)]

    def _constant_parts(self) -> None:
        """The constant part of ``M (1 + h c_air) + h² K`` as blocks (``h² Q̄_θ̄ ⊗ I₃`` of cubic shells and plates,
        and the masses), and its dropped blocks' σ_max and their per-vertex lumps (for
        :meth:`preconditioner_blocks`). Again whenever plasticity changed a ``Q̄_θ̄`` (its
        ``rest_hessian_revision``)."""
        sim, pattern, h = self.sim, self.blocks, self.sim.dt
        plates = self._plate_terms()
        revisions = [getattr(t, "rest_hessian_revision", 0) for t in plates]
        cache = self._constant_cache
        if cache is None or cache[0] != (pattern, revisions):
            cache = self._constant_cache = ((pattern, revisions), {})  # per substep length (halved substeps)
        if h not in cache[1]:
            const_K = np.zeros((pattern.nb, 3, 3))
            for t in plates:
                const_K += pattern.from_sparse(t.rest_hessian())
            constant_A = (h * h) * const_K
            pattern.add_diagonal(constant_A, sim.masses * (1.0 + h * sim.air_damping))
            sigma = largest_singular_values(constant_A[self._dropped])
            bi, bj = self._dropped_ends
            cache[1][h] = (constant_A, sigma, np.bincount(bi, sigma, sim.n) + np.bincount(bj, sigma, sim.n))
        self._plate_revisions = revisions
        self._constant_h = h
        self._constant_A, self._constant_sigma, self._constant_lumped = cache[1][h]

    def _system_blocks(self, x0, absolute=None) -> np.ndarray:
        """``M (1 + h c_air) + h² K`` with ``K`` of :func:`psd_stiffness` at ``x0``, as blocks ``(nb, 3, 3)`` of
        :attr:`blocks`; ``absolute`` ``(n,)`` bool: the vertices whose springs, compressed, keep the absolute
        value of their transverse stiffness instead of none."""
        P = self.blocks
        h2 = self.sim.dt ** 2
        if ([getattr(t, "rest_hessian_revision", 0) for t in self._plate_terms()] != self._plate_revisions
                or self._constant_h != self.sim.dt):
            self._constant_parts()  # plastic flow moved a cubic shell's rest angles (its Q̄_θ̄ is new), or a halved substep
        A = self._constant_A.copy()
        constant = True  # whether the dropped blocks hold the constant part alone
        for t in getattr(self.sim.energy, "terms", [self.sim.energy]):
            if _is_spring_term(t):
                if absolute is None or not absolute.any():
                    compression = "CLAMP"
                else:
                    e = np.asarray(t.edges, np.int64)
                    compression = absolute[e[:, 0]] | absolute[e[:, 1]]
                edges, spring_blocks = spring_gauss_newton_blocks(t, x0, compression)
                P.add_springs(A, edges, spring_blocks, scale=h2)
                clear = self._spring_terms_clear.get(id(t))
                if clear is None:
                    hit = P.block_index(edges.max(axis=1), edges.min(axis=1))
                    clear = self._spring_terms_clear[id(t)] = not self._dropped_mask[hit].any()
                constant &= clear
            elif hasattr(t, "rest_weights") and hasattr(t, "hinge_angle_gradients"):
                _, g, ids = t.hinge_angle_gradients(x0)
                gflat = g.reshape(len(g), 12)
                weights = 2.0 * np.asarray(t.rest_weights, float)
                P.add_elements(A, ids, weights[:, None, None] * gflat[:, :, None] * gflat[:, None, :], scale=h2)
                constant = False
            elif hasattr(t, "plate_q"):
                continue  # constant, in _constant_A
            else:
                blocks = self._from_sparse(_psd_hessian(t, x0))
                constant &= not blocks[self._dropped].any()
                A += h2 * blocks
        self.dropped_blocks_constant = constant
        return A

    def _from_sparse(self, M) -> np.ndarray:
        """Blocks of a term's own sparse Hessian; a term that couples vertices outside the pattern widens it
        (the analysis is redone once)."""
        try:
            return self.blocks.from_sparse(M)
        except ValueError:
            old = self.blocks
            coo = sp.coo_matrix(M)
            self._set_pattern(VertexBlockPattern((np.r_[old.bi, coo.row // 3], np.r_[old.bj, coo.col // 3]), old.n))
            raise _PatternChanged from None

    def _solve(self, system: np.ndarray, rhs: np.ndarray, product=None, held=None) -> np.ndarray:
        """``system⁻¹ rhs`` ``(3n,)`` for the filtered system's blocks ``(nb, 3, 3)`` on :attr:`blocks`;
        ``product`` ``(3n,) → (3n,)`` applies the system (default: through its own CSR matrix); ``held`` as in
        :meth:`preconditioner_blocks`.

        Conjugate gradients preconditioned by the sparse Cholesky factor of the system's edge blocks (the
        1-ring pattern), each dropped block ``B_ij`` — the hinges' wing-tip couplings, ``h² q̄_ij I₃`` with
        ``q̄_ij ≥ 0`` for cubic shells — lumped onto both diagonals as ``σ_max(B_ij) I₃``. That keeps the
        preconditioner ``≥`` the system (each lumped pair adds ``[[σI, −B], [−Bᵀ, σI]] ⪰ 0``) and, for
        ``B = q̄ I₃``, exact on translations (free fall is solved in one application). Stops when the
        preconditioned residual ``‖P⁻¹ r‖ ≤ linear_tolerance · ‖Δv‖`` (an estimate of the relative error of
        ``Δv``: measured to track it within 1.5× on cotton and paper). Falls back to the factor of the
        whole pattern when PCG does not get there in ``linear_max_iterations`` (and for good after three
        such substeps). The edge pattern's factor costs 3–4× less than the whole one (6,400 vertices:
        25 vs 80 ms). At the default 1e-3: about 2 iterations on a cotton flag, 4–6 on paper.
        """
        P = self.blocks
        if len(self._dropped) == 0 or not self.use_pcg:
            return self._direct(system, rhs)
        try:
            factor = self.cholesky.factor_values(self.narrow.lower_values(self.preconditioner_blocks(system, held)))
        except NotPositiveDefiniteError:
            return self._pcg_failed(system, rhs)
        if product is None:
            product = P.matrix(system).__matmul__
        tol = self.sim.linear_tolerance
        x = np.zeros_like(rhs)
        r = rhs.copy()
        z = factor.solve(r)
        p = z.copy()
        rz = r @ z
        iterations = 0
        while rz > 0.0:  # (0 only for a zero right-hand side)
            if iterations == self.sim.linear_max_iterations:
                return self._pcg_failed(system, rhs)
            iterations += 1
            Ap = product(p)
            alpha = rz / (p @ Ap)
            x += alpha * p
            r -= alpha * Ap
            z = factor.solve(r)
            if np.linalg.norm(z) <= tol * np.linalg.norm(x):
                break
            rz_new = r @ z
            p = z + (rz_new / rz) * p
            rz = rz_new
        self.sim.stats["linear_iterations"] += iterations
        return x

    def preconditioner_blocks(self, system: np.ndarray, held=None) -> np.ndarray:
        """The preconditioner of :meth:`_solve` as blocks ``(nb', 3, 3)`` of :attr:`narrow`: the edge blocks of
        ``system`` ``(nb, 3, 3)`` (on :attr:`blocks`), each dropped block lumped onto both diagonals as
        ``σ_max(B_ij) I₃``.

        ``held`` ``(k,)``: the vertices whose filter is zero (pins, sticking contacts), given while the
        dropped blocks hold nothing but their constant part ``B`` (cubic shells' and plates' ``h² Q̄``;
        :attr:`dropped_blocks_constant`): then the σ computed once are lumped, those of blocks with a held
        end left out (``S_i B S_j = 0``) — the same as σ of the filtered blocks without contacts, and an
        upper bound at a contact normal (``σ_max(S_i B S_j) ≤ σ_max(B)`` for projections ``S``), so still
        ``≥`` the system. Otherwise (``None``) σ of the filtered blocks themselves."""
        n = self.blocks.n
        pre = system[self._narrow_index]
        bi, bj = self._dropped_ends
        if held is None:
            lumped = largest_singular_values(system[self._dropped])
            self.narrow.add_diagonal(pre, np.bincount(bi, lumped, n) + np.bincount(bj, lumped, n))
            return pre
        diagonal = self._constant_lumped
        if len(held):
            hit = np.zeros(n, bool)
            hit[held] = True
            gone = np.flatnonzero(hit[bi] | hit[bj])
            sigma = self._constant_sigma[gone]
            diagonal = diagonal - np.bincount(bi[gone], sigma, n) - np.bincount(bj[gone], sigma, n)
        self.narrow.add_diagonal(pre, diagonal)
        return pre

    def _pcg_failed(self, system: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """Count a PCG failure (three: PCG is no longer tried) and solve directly."""
        self.sim.stats["linear_direct_fallbacks"] += 1
        self.pcg_failures += 1
        if self.pcg_failures >= 3:
            self.use_pcg = False
        return self._direct(system, rhs)

    def _direct(self, system: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """``system⁻¹ rhs`` by the sparse Cholesky factor of the whole pattern (analysed on first use)."""
        P = self.blocks
        if P is self.narrow:
            return self.cholesky.factor_values(P.lower_values(system)).solve(rhs)
        if self._wide_cholesky is None:
            self._wide_cholesky = SparseCholesky(P.lower_matrix_pattern(), block_size=3)
        return self._wide_cholesky.factor_values(P.lower_values(system)).solve(rhs)

    def _contacts(self, x0, guess, h):
        """Merged ground + collider contacts of the guess: ``(ids, targets, normals, collider velocities, μ)``.

        Detected within the clearance plus a band (a tenth of the sheet thickness, at least 1e-4 of the
        mean edge), targets on the clearance itself: a vertex resting on the offset surface stays a
        contact from substep to substep (no flicker of its friction).
        """
        sim = self.sim
        band = max(0.1 * sim.collision_thickness, 1e-4 * sim.mean_edge)
        reach = sim.collision_thickness + band
        found = []
        if sim.colliders is not None:
            found.append(sim.colliders.contacts(x0, guess, sim.free, reach, h, sim.friction))
        if sim.ground_height is not None:
            found.append(ground_contacts(guess, sim.free, sim.ground_height, reach, sim.friction))
        found = [c for c in found if len(c[0])]
        if not found:
            return None
        ids = np.concatenate([c[0] for c in found])
        normal = np.concatenate([c[2] for c in found])
        target = np.concatenate([c[1] for c in found]) - band * normal
        velocity = np.concatenate([c[4] for c in found])
        mu = np.concatenate([c[5] for c in found])
        # one constraint per vertex: the deepest
        depth = np.einsum("ij,ij->i", target - guess[ids], normal)
        order = np.lexsort((-depth, ids))
        first = np.concatenate([[True], ids[order][1:] != ids[order][:-1]])
        keep = order[first]
        return ids[keep], target[keep], normal[keep], velocity[keep], mu[keep]

    def step(self, x0, v0, t1, pin_now, external):
        """``(x₁, v₁, a₁, contacts)`` ``(n, 3)`` after one substep from ``(x₀, v₀)``; ``pin_now`` ``(k, 3)`` the
        pinned vertices' positions at ``t₁``, ``external`` ``(n, 3)`` N gravity + wind at the step."""
        sim = self.sim
        h = sim.dt
        n = sim.n
        m = sim.masses
        f = sim._forces(x0, v0, external)
        if self.blocks is None:
            self._setup(x0)
        guess = x0 + h * (v0 + (h / m)[:, None] * external)  # where gravity and wind alone would take it
        contact = self._contacts(x0, guess, h)
        # the vertices at a collider, held or just released: their compressed springs keep a transverse
        # stiffness in the step's matrix (:func:`.integrators.spring_gauss_newton_hessian`, 'ABSOLUTE')
        at_collider = np.zeros(n, bool)
        at_collider[self._released] = True
        if contact is not None:
            at_collider[contact[0]] = True
        while True:
            try:
                A = self._system_blocks(x0, at_collider)
                break
            except _PatternChanged:
                continue
        P = self.blocks
        A_matrix = P.matrix(A)  # the one CSR matrix of A: h²K v₀ = A v₀ − M(1 + h c_air) v₀, A z, A Δv
        h2_K_v0 = (A_matrix @ v0.ravel()).reshape(n, 3) - (m * (1.0 + h * sim.air_damping))[:, None] * v0
        if sim.bending is not None and sim.bending_damping > 0:
            _, g, ids = sim.bending.hinge_angle_gradients(x0)
            gflat = g.reshape(len(g), 12)
            P.add_elements(A, ids, sim.bending_damping * gflat[:, :, None] * gflat[:, None, :], scale=h)
            A_matrix = P.matrix(A)
            self.dropped_blocks_constant = False
        b = h * f - h2_K_v0
        filt = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        z = np.zeros((n, 3))
        pins = sim.pinned_index
        filt[pins] = 0.0
        z[pins] = (pin_now - x0[pins]) / h - v0[pins]
        if contact is not None and len(self._released):
            # they pulled last substep: free to leave now, unless they are moving in (faster than a millionth of
            # the mean edge per substep: one held still last substep has a velocity of round-off, either sign,
            # and kept as a contact it was stopped by friction and held again, pulled out each substep for ever)
            inward = np.einsum("ij,ij->i", v0[contact[0]] - contact[3], contact[2]) < -1e-6 * sim.mean_edge / h
            keep = ~np.isin(contact[0], self._released) | inward
            contact = tuple(c[keep] for c in contact) if keep.any() else None
        stick = np.zeros(0, bool)
        if contact is not None:
            ids, target, normal, cvel, mu = contact
            # v₁·n relative to the collider that lands the vertex on the offset surface
            vn = np.einsum("ij,ij->i", target - x0[ids], normal) / h
            filt[ids] = np.eye(3) - normal[:, :, None] * normal[:, None, :]
            z[ids] = (vn - np.einsum("ij,ij->i", v0[ids], normal))[:, None] * normal
            # friction, all of it in the solve (module docstring): sticking vertices (those of last substep that
            # stayed within the cone, and new contacts at rest relative to the collider) move with it, all three
            # components prescribed; sliding ones get Coulomb's impulse μλ against their slide, λ lagged by a
            # substep as the cone is (a new contact's: the impulse that stops its approach and holds its weight)
            rel0 = v0[ids] - cvel
            normal_speed0 = np.einsum("ij,ij->i", rel0, normal)
            slide0 = rel0 - normal_speed0[:, None] * normal
            speed0 = np.linalg.norm(slide0, axis=1)
            stick = np.isin(ids, self._sticking)
            slip_impulse = np.zeros(len(ids))
            slip_direction = np.zeros((len(ids), 3))
            if len(self._kinetic):
                where = np.minimum(np.searchsorted(self._kinetic, ids), len(self._kinetic) - 1)
                kinetic = (self._kinetic[where] == ids) & ~stick
                # an impulse over a substep of another length (a halved one, or back from it): the same force
                scale = 1.0 if self._impulse_step in (None, h) else h / self._impulse_step
                slip_impulse[kinetic] = scale * self._kinetic_impulse[where[kinetic]]
                slip_direction[kinetic] = self._kinetic_direction[where[kinetic]]
            else:
                kinetic = np.zeros(len(ids), bool)
            new = ~stick & ~kinetic & (mu > 0.0)
            at_rest = speed0 <= 1e-6 * sim.mean_edge / h
            stick |= new & at_rest
            landing = new & ~at_rest
            weight = np.maximum(-np.einsum("ij,ij->i", external[ids], normal), 0.0)
            slip_impulse[landing] = mu[landing] * (m[ids[landing]] * np.maximum(-normal_speed0[landing], 0.0)
                                                   + h * weight[landing])
            slip_direction[landing] = slide0[landing] / speed0[landing, None]
            slipping = kinetic | landing
            # the slide's direction in today's tangent plane (a collider's normal turns under a sliding vertex)
            slip_direction -= np.einsum("ij,ij->i", slip_direction, normal)[:, None] * normal
            length = np.linalg.norm(slip_direction, axis=1)
            slipping &= length > 1e-9
            slip_direction[slipping] /= length[slipping, None]
            b[ids[slipping]] -= slip_impulse[slipping, None] * slip_direction[slipping]
            filt[ids[stick]] = 0.0
            z[ids[stick]] = cvel[stick] + vn[stick, None] * normal[stick] - v0[ids[stick]] \
                - np.einsum("ij,ij->i", cvel[stick], normal[stick])[:, None] * normal[stick]
        constrained = pins if contact is None else np.union1d(pins, contact[0])
        system = P.filtered(A, filt, constrained, in_place=True)  # (A itself is done with: A_matrix holds it)
        rhs = np.einsum("nij,nj->ni", filt, b - (A_matrix @ z.ravel()).reshape(n, 3)) + z
        constrained_filters = filt[constrained]

        def product(p):
            # S A S p + (I − S) p through A's CSR matrix, S acting on the constrained vertices alone
            p = p.reshape(n, 3)
            q = p.copy()
            q[constrained] = np.einsum("kij,kj->ki", constrained_filters, p[constrained])
            y = (A_matrix @ q.ravel()).reshape(n, 3)
            y[constrained] = (np.einsum("kij,kj->ki", constrained_filters, y[constrained])
                              + p[constrained] - q[constrained])
            return y.ravel()

        held = None
        if self.dropped_blocks_constant:  # the vertices with every component prescribed
            held = pins if contact is None else np.union1d(pins, contact[0][stick])
        dv = self._solve(system, rhs.ravel(), product, held).reshape(n, 3)
        # the prescribed components exactly ((I − S) y = z holds for the exact solution), whatever the
        # iterative solve's tolerance (S = I and z = 0 elsewhere)
        dv[constrained] = np.einsum("kij,kj->ki", constrained_filters, dv[constrained]) + z[constrained]
        dv = dv.ravel()
        self.forget_contacts()  # (this substep's, below)
        v1 = v0 + dv.reshape(n, 3)
        n_contacts = 0
        if contact is not None:
            ids, target, normal, cvel, mu = contact
            n_contacts = len(ids)
            # the constraint impulse N·s on each contact vertex (normal, and tangential where it sticks; the
            # sliding ones' friction impulse is in b, not in it)
            reaction = (A_matrix @ dv).reshape(n, 3)[ids] - b[ids]
            impulse = np.einsum("ij,ij->i", reaction, normal)
            pressed = impulse > 0.0
            self._released = ids[~pressed]
            budget = mu * np.maximum(impulse, 0.0)
            holding = reaction - impulse[:, None] * normal
            held = np.linalg.norm(holding, axis=1)
            # sticking vertices: stick on while the tangential impulse that held them stays within the cone;
            # beyond it they slide, under μλ against the way the sheet pulled them
            still = stick & (held <= budget) & pressed
            broke_away = stick & ~still & pressed & (budget > 0.0)
            rel = v1[ids] - cvel
            slide = rel - np.einsum("ij,ij->i", rel, normal)[:, None] * normal
            speed = np.linalg.norm(slide, axis=1)
            # sliding vertices: stick from the next substep on where friction turned the slide round (Coulomb's
            # stop, a substep late); slide on under this substep's μλ otherwise
            turned = slipping & (np.einsum("ij,ij->i", slide, slip_direction) <= 0.0)
            stops = turned & pressed & (budget > 0.0)
            goes = slipping & ~turned & pressed & (budget > 0.0) & (speed > 0.0)
            going = broke_away | goes
            direction = np.where(broke_away[:, None], -holding, slide)[going]
            direction /= np.linalg.norm(direction, axis=1)[:, None]
            order = np.argsort(ids[going])
            self._kinetic = ids[going][order]
            self._kinetic_impulse = budget[going][order]
            self._impulse_step = h
            self._kinetic_direction = direction[order]
            self._sticking = ids[still | stops]
        x1 = x0 + h * v1
        x1[pins] = pin_now
        if sim.strain_limit:
            x1, v1 = self._limit_strain(x0, x1, v1, h)
        a1 = (v1 - v0) / h
        return x1, v1, a1, n_contacts
