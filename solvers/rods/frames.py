"""Frames on discrete curves: parallel transport, Bishop frames, curvature binormal (ch. 6 §4.2).

All functions are vectorised over leading axes; vectors are ``(..., 3)``
float64. Tangents passed in must be unit length.
"""

from __future__ import annotations

import numpy as np

from .topology import RodTopology

__all__ = [
    "dot",
    "cross",
    "normalize",
    "parallel_transport",
    "transport_matrices",
    "signed_angle",
    "curvature_binormal",
    "bishop_frames",
    "bishop_from_reference",
    "material_frames",
    "perpendicular_unit",
]


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product ``(...)``."""
    return np.einsum("...i,...i->...", a, b)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product ``(..., 3)`` (numpy's ``np.cross`` is several times slower on short arrays)."""
    a, b = np.broadcast_arrays(a, b)
    out = np.empty(a.shape)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def normalize(a: np.ndarray) -> np.ndarray:
    """Rows scaled to unit length (zero rows stay zero)."""
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    return a / np.where(n > 0, n, 1.0)


def parallel_transport(t_from: np.ndarray, t_to: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """Apply the discrete parallel transport P (§4.2.2) that maps unit ``t_from`` to unit ``t_to``.

    P is the rotation about ``b = t_from × t_to`` by the angle between the
    tangents (the identity when they are equal; undefined for opposite
    tangents). Rodrigues' form: ``P v = c v + b × v + (b·v) b / (1 + c)`` with
    ``c = t_from · t_to``.
    """
    b = cross(t_from, t_to)
    c = dot(t_from, t_to)
    return c[..., None] * vec + cross(b, vec) + (dot(b, vec) / (1.0 + c))[..., None] * b


def transport_matrices(t_from: np.ndarray, t_to: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` matrices of :func:`parallel_transport`: ``c I + [b]× + b bᵀ/(1+c)``."""
    b = cross(t_from, t_to)
    c = dot(t_from, t_to)
    m = np.zeros(b.shape[:-1] + (3, 3))
    m[..., 0, 0] = m[..., 1, 1] = m[..., 2, 2] = c
    m[..., 0, 1], m[..., 0, 2] = -b[..., 2], b[..., 1]
    m[..., 1, 0], m[..., 1, 2] = b[..., 2], -b[..., 0]
    m[..., 2, 0], m[..., 2, 1] = -b[..., 1], b[..., 0]
    m += b[..., :, None] * b[..., None, :] / (1.0 + c)[..., None, None]
    return m


def signed_angle(a: np.ndarray, b: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Angle (radians, in (−π, π]) rotating ``a`` to ``b`` counter-clockwise about ``axis``."""
    return np.arctan2(dot(cross(a, b), axis), dot(a, b))


def curvature_binormal(e_prev: np.ndarray, e_next: np.ndarray) -> np.ndarray:
    """Integrated curvature binormal (eq. 1): ``(κb)_i = 2 e^{i−1} × e^i / (|e^{i−1}||e^i| + e^{i−1}·e^i)``.

    Dimensionless, magnitude ``2 tan(φ_i/2)`` for the turning angle φ_i;
    ``(J, 3)`` for ``(J, 3)`` edges.
    """
    denom = np.linalg.norm(e_prev, axis=-1) * np.linalg.norm(e_next, axis=-1) + dot(e_prev, e_next)
    return 2.0 * cross(e_prev, e_next) / denom[..., None]


def perpendicular_unit(t: np.ndarray, hint: np.ndarray | None = None) -> np.ndarray:
    """A unit vector ⊥ each unit tangent ``t`` ``(..., 3)``: ``hint`` (default world +Z, or +X when
    the tangent is nearly vertical) with its tangential component removed."""
    t = np.asarray(t, float)
    if hint is None:
        z = np.broadcast_to([0.0, 0.0, 1.0], t.shape)
        x = np.broadcast_to([1.0, 0.0, 0.0], t.shape)
        hint = np.where((np.abs(t[..., 2]) > 0.9)[..., None], x, z)
    hint = np.broadcast_to(np.asarray(hint, float), t.shape)
    u = hint - dot(hint, t)[..., None] * t
    bad = np.linalg.norm(u, axis=-1) < 1e-6
    if np.any(bad):
        alt = np.where((np.abs(t[..., 0]) < 0.9)[..., None], np.broadcast_to([1.0, 0, 0], t.shape),
                       np.broadcast_to([0, 1.0, 0], t.shape))
        alt = alt - dot(alt, t)[..., None] * t
        u = np.where(bad[..., None], alt, u)
    return normalize(u)


def bishop_frames(topo: RodTopology, tangents: np.ndarray, u_first: np.ndarray) -> np.ndarray:
    """Bishop vectors ``u^j`` ``(E, 3)``: ``u^0`` of each rod transported along its chain, ``u^j = P_j(u^{j−1})``.

    ``tangents`` ``(E, 3)`` unit edge tangents; ``u_first`` ``(R, 3)`` unit
    vectors ⊥ each rod's first tangent. The products ``P_j ⋯ P_1`` are formed
    for all rods at once by a segmented doubling scan (⌈log₂ k⌉ batched 3×3
    matrix products), so the cost has no Python loop over vertices. The
    third Bishop axis is ``v^j = t^j × u^j``.
    """
    E = len(tangents)
    q = np.broadcast_to(np.eye(3), (E, 3, 3)).copy()
    inner = topo.edge_local > 0
    idx = np.flatnonzero(inner)
    q[idx] = transport_matrices(tangents[idx - 1], tangents[idx])
    d = 1
    longest = int(topo.edge_local.max(initial=0)) + 1
    while d < longest:
        sel = np.flatnonzero(topo.edge_local >= d)
        if len(sel) == 0:
            break
        new = q.copy()
        new[sel] = np.matmul(q[sel], q[sel - d])
        q = new
        d *= 2
    u = np.einsum("eij,ej->ei", q, u_first[topo.edge_rod])
    u -= dot(u, tangents)[:, None] * tangents  # roundoff only
    return normalize(u)


def bishop_from_reference(topo: RodTopology, tangents: np.ndarray, reference: np.ndarray):
    """Bishop vectors from per-edge reference vectors in O(E) (the fast path of §4.2.2 in time).

    ``reference`` ``(E, 3)`` unit vectors ⊥ ``tangents`` — in the time stepper
    the previous step's Bishop vectors parallel-transported in time onto the
    new tangents; the first edge's reference is the new ``u^0``. With the
    reference twist ``ρ_i`` = angle from ``P_i(a^{i−1})`` to ``a^i`` about ``t^i``,
    and since parallel transport commutes with rotations about the tangents,
    the chain ``u^j = P_j(u^{j−1})`` is ``u^j = rot_{t^j}(a^j, β^j)`` with
    ``β^j = −Σ_{k≤j} ρ_k`` — a segmented prefix sum of scalars instead of a
    product of rotations. Returns ``(u (E, 3), beta (E,))``; β^j is the angle
    from the reference to the Bishop vector (ΔΨ^j when the reference is the
    time-transported old frame).
    """
    E = len(tangents)
    idx = np.flatnonzero(topo.edge_local > 0)
    rho = np.zeros(E)
    moved = parallel_transport(tangents[idx - 1], tangents[idx], reference[idx - 1])
    rho[idx] = signed_angle(moved, reference[idx], tangents[idx])
    beta = -topo.edge_prefix_sum(rho)
    c, s = np.cos(beta)[:, None], np.sin(beta)[:, None]
    u = c * reference + s * cross(tangents, reference)
    u -= dot(u, tangents)[:, None] * tangents
    return normalize(u), beta


def material_frames(tangents: np.ndarray, u: np.ndarray, theta: np.ndarray):
    """Material directors ``(m1, m2)`` ``(E, 3)`` each: ``m1 = cos θ u + sin θ v``, ``m2 = −sin θ u + cos θ v``, ``v = t × u``."""
    v = cross(tangents, u)
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    return c * u + s * v, -s * u + c * v
