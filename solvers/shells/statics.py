"""Static equilibrium of a shell: Newton with line search on the total potential (ch. 4 §4, ch. 5 §6).

Minimises ``Π(x) = E(x) − Σ_i f_i · x_i`` over the free vertices (``E`` any
shell energy of :mod:`solvers.shells`, ``f`` a constant external force, N),
for rest states under load and the cantilever validation.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["static_solve"]


def static_solve(energy, x0: np.ndarray, fixed_mask: np.ndarray | None = None,
                 external_force: np.ndarray | None = None, tol: float = 1e-8, max_iter: int = 50,
                 step_tol: float = 1e-12, max_step: float = 0.1):
    """Solve ``∇E(x) = f`` on the free vertices by damped Newton.

    Parameters
    ----------
    energy : object with ``energy_and_gradient(x)`` and ``hessian(x)`` (exact, csr ``(3n, 3n)``).
    x0 : ``(n, 3)`` start positions (fixed vertices stay where they are here).
    fixed_mask : ``(n,)`` bool, True = clamped (default: none).
    external_force : ``(n, 3)`` N, constant (default zero).
    tol : convergence when ``‖∇Π‖₂`` on the free DOFs is at most ``tol`` times
        ``max(‖f‖₂, ‖∇Π(x0)‖₂)`` (relative; an already balanced start returns at once).
    max_iter : Newton iterations at most.
    step_tol : also converged when a Newton step moves no vertex by more than
        ``step_tol`` times the diagonal ``L`` of ``x0``'s bounding box. The
        gradient of a stiff membrane has a round-off floor ``~ k L ε``: a
        gradient below ``1e-13 max(diag H) L √(free DOFs)`` also counts as
        converged (``info['roundoff_floor']``).

    Each iteration solves ``H_ff d = −g_f``; if ``d`` is not a descent
    direction (indefinite ``H`` under compression) the solve is repeated with
    ``H_ff + τ I``, ``τ`` growing tenfold from ``1e-8 max|diag H|``. The step
    length is backtracked (Armijo, halving) on ``Π``; when ``Π`` no longer
    changes within round-off, a step that lowers ``‖∇Π‖`` is accepted.

    max_step : trust region: no vertex moves more than ``max_step L`` in one
        iteration (a pinned sheet can rotate about its pins at no first-order
        cost, so its Newton step there is unbounded).

    Returns
    -------
    x : ``(n, 3)`` positions.
    info : dict with ``converged``, ``iterations``, ``gradient_norm`` (N),
        ``reference_norm``, ``potential`` (J) and ``history`` (gradient norms).
    """
    x = np.array(x0, dtype=float)
    n = len(x)
    fixed = np.zeros(n, bool) if fixed_mask is None else np.asarray(fixed_mask, bool)
    if fixed.shape != (n,):
        raise ValueError(f"fixed_mask must be ({n},)")
    f = np.zeros((n, 3)) if external_force is None else np.asarray(external_force, float)
    if f.shape != (n, 3):
        raise ValueError(f"external_force must be ({n}, 3)")
    free = np.repeat(~fixed, 3)
    free_idx = np.flatnonzero(free)
    extent = float(np.linalg.norm(x.max(axis=0) - x.min(axis=0))) if n else 1.0

    def potential(y):
        e, g = energy.energy_and_gradient(y)
        return e - float(np.sum(f * y)), (g - f).ravel()

    pi, g = potential(x)
    gnorm = float(np.linalg.norm(g[free]))
    ref = max(float(np.linalg.norm(f[~fixed])), gnorm, 1e-300)
    history = [gnorm]
    converged = gnorm <= tol * ref or not len(free_idx)
    floor = 0.0
    it = 0
    while not converged and it < max_iter:
        H = energy.hessian(x)
        Hff = sp.csc_matrix(H[free_idx][:, free_idx])
        gf = g[free]
        diag_max = float(np.abs(Hff.diagonal()).max()) if Hff.shape[0] else 1.0
        # round-off floor of the gradient: stiffness × size × machine precision
        floor = 1e-13 * diag_max * extent * np.sqrt(len(free_idx))
        if gnorm <= floor:
            converged = True
            break
        it += 1
        tau = 0.0
        d = None
        for _ in range(12):
            A = Hff if tau == 0.0 else Hff + tau * sp.identity(Hff.shape[0], format="csc")
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("error", spla.MatrixRankWarning)
                    cand = spla.spsolve(A, -gf)
            except (RuntimeError, spla.MatrixRankWarning):
                cand = None
            if cand is not None and np.isfinite(cand).all() and float(np.dot(cand, gf)) < 0:
                d = cand
                break
            tau = 1e-8 * diag_max if tau == 0.0 else 10.0 * tau
        if d is None:
            d = -gf / max(diag_max, 1e-300)
        slope = float(np.dot(d, gf))
        dmax = float(np.abs(d).max()) if len(d) else 0.0
        alpha = min(1.0, max_step * extent / dmax) if dmax > 0 else 1.0
        accepted = False
        for _ in range(40):
            y = x.copy().ravel()
            y[free_idx] += alpha * d
            y = y.reshape(n, 3)
            pi_new, g_new = potential(y)
            if np.isfinite(pi_new):
                if pi_new <= pi + 1e-4 * alpha * slope:
                    accepted = True
                elif abs(pi_new - pi) <= 1e-12 * (abs(pi) + abs(float(np.sum(f * y)))) + 1e-300 \
                        and np.linalg.norm(g_new[free]) < gnorm:
                    accepted = True
            if accepted:
                break
            alpha *= 0.5
        if not accepted:
            break
        x, pi, g = y, pi_new, g_new
        gnorm = float(np.linalg.norm(g[free]))
        history.append(gnorm)
        step = alpha * float(np.abs(d).max()) if len(d) else 0.0
        converged = gnorm <= tol * ref or gnorm <= floor or (alpha == 1.0 and step <= step_tol * extent)
    info = {"converged": bool(converged), "iterations": it, "gradient_norm": gnorm, "reference_norm": ref,
            "roundoff_floor": floor, "potential": float(pi), "history": history}
    return x, info
