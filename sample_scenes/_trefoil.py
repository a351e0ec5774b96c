"""Trefoil-knot geometry and shape measures for the knot sample scenes (numpy only, no bpy).

Used by ``rods_trefoil.py`` (the knot twisted until it jumps, course notes ch. 6 §9.2, Fig. 1),
``rods_trefoil_pull.py`` (the knot pulled tight) and their tests. Not a scene itself (``make demo``
skips ``_*.py``).
"""

from __future__ import annotations

import numpy as np

RADIUS = 0.005
KNOT_SCALE = 0.03
TAIL = 0.25
HEIGHT = 0.7


def _rotation(a, b):
    """Rotation matrix (3, 3) taking the unit vector ``a`` to the unit vector ``b`` (not antiparallel)."""
    v, c = np.cross(a, b), float(a @ b)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def open_trefoil(scale=KNOT_SCALE, tail=TAIL, height=HEIGHT, gap=0.2, n_dense=3000):
    """Points ``(k, 3)`` (m) of a loose overhand knot: the standard trefoil
    ``(sin t + 2 sin 2t, cos t − 2 cos 2t, −sin 3t)·scale`` cut open at its outermost point and continued by two
    straight tails of length ``tail`` leaving along the tip's tangent, slightly outwards (so they cross nothing).
    The tails run from x < 0 (start) to x > 0 (end) at ``z = height``, symmetric about x = 0; the knot's plane
    faces −y (the camera)."""
    t = np.linspace(0, 2 * np.pi, n_dense, endpoint=False)

    def trefoil(u):
        return np.c_[np.sin(u) + 2 * np.sin(2 * u), np.cos(u) - 2 * np.cos(2 * u), -np.sin(3 * u)]

    t0 = t[int(np.argmax((trefoil(t)[:, :2] ** 2).sum(1)))]  # outermost point: cut the loop open there
    q = trefoil(np.linspace(t0 + gap, t0 + 2 * np.pi - gap, n_dense)) * scale
    tip = trefoil(np.array([t0 - 1e-4, t0, t0 + 1e-4]))
    tangent = np.array([tip[2, 0] - tip[0, 0], tip[2, 1] - tip[0, 1], 0.0])  # in the shadow's plane
    tangent /= np.linalg.norm(tangent)
    outward = np.array([tip[1, 0], tip[1, 1], 0.0]) / np.linalg.norm(tip[1, :2])
    outward -= (outward @ tangent) * tangent
    # the tails leave along the tip's tangent (a supporting line of the knot's shadow), bent slightly outwards
    d0 = tangent + 0.3 * outward  # the start (just past the tip) leaves ahead, the end behind
    d1 = -tangent + 0.3 * outward
    d0, d1 = d0 / np.linalg.norm(d0), d1 / np.linalg.norm(d1)
    s = np.linspace(0, tail, 100)[1:, None]
    pts = np.vstack([(q[0] + s * d0)[::-1], q, q[-1] + s * d1])
    # turn the end-to-end chord to +x, then the knot's plane normal (z of the trefoil) about x towards −y
    chord = (pts[-1] - pts[0]) / np.linalg.norm(pts[-1] - pts[0])
    rot = _rotation(chord, np.array([1.0, 0.0, 0.0]))
    n = rot @ np.array([0.0, 0.0, 1.0])
    a = np.arctan2(n[2], n[1]) - np.arctan2(0.0, -1.0)
    rx = np.array([[1, 0, 0], [0, np.cos(a), np.sin(a)], [0, -np.sin(a), np.cos(a)]])
    pts = pts @ (rx @ rot).T
    mid = 0.5 * (pts[0] + pts[-1])
    return pts - mid + [0.0, 0.0, height]


def min_nonadjacent_distance(x, exclude=2):
    """Smallest distance (m) between edges of the polyline ``x`` (k, 3) that are ≥ ``exclude`` edges apart."""
    a, b = np.triu_indices(len(x) - 1, exclude)
    p0, p1, q0, q1 = x[a], x[a + 1], x[b], x[b + 1]
    # segment–segment distance by dense sampling of one segment against the other's closest point
    u = np.linspace(0.0, 1.0, 9)[:, None, None]
    P = p0 + u * (p1 - p0)
    dq = q1 - q0
    t = np.clip(np.einsum("skj,kj->sk", P - q0, dq) / np.maximum(np.einsum("kj,kj->k", dq, dq), 1e-30), 0, 1)
    Q = q0 + t[..., None] * dq
    return float(np.linalg.norm(P - Q, axis=-1).min())


def _unit_rows(v):
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 1e-300)


def segment_pair_gauss(p1, p2, p3, p4):
    """Exact Gauss integral ``(1/4π) ∮∮ (dr₁ × dr₂)·(r₁ − r₂)/|r₁ − r₂|³`` over segment pairs (K,) — the signed
    solid angle the segment p3→p4 spans seen from p1→p2, over 4π (Klenin & Langowski 2000, eq. 15–16).
    ``p1 … p4`` are ``(K, 3)``; segments sharing an end point give 0."""
    r13, r14, r23, r24 = p3 - p1, p4 - p1, p3 - p2, p4 - p2
    n1, n2 = _unit_rows(np.cross(r13, r14)), _unit_rows(np.cross(r14, r24))
    n3, n4 = _unit_rows(np.cross(r24, r23)), _unit_rows(np.cross(r23, r13))

    def asin_dot(u, v):
        return np.arcsin(np.clip(np.einsum("ij,ij->i", u, v), -1.0, 1.0))

    omega = asin_dot(n1, n2) + asin_dot(n2, n3) + asin_dot(n3, n4) + asin_dot(n4, n1)
    sign = np.sign(np.einsum("ij,ij->i", np.cross(p4 - p3, p2 - p1), r13))
    return omega * sign / (4 * np.pi)


def linking_number(a, b):
    """Gauss linking number of two closed polygons ``a`` (k, 3), ``b`` (m, 3) (last vertex joins the first):
    an integer up to round-off for disjoint polygons."""
    a1, a2 = a, np.roll(a, -1, axis=0)
    b1, b2 = b, np.roll(b, -1, axis=0)
    i, j = np.meshgrid(np.arange(len(a)), np.arange(len(b)), indexing="ij")
    i, j = i.ravel(), j.ravel()
    return float(np.sum(segment_pair_gauss(a1[i], a2[i], b1[j], b2[j])))


def closed_writhe(c):
    """Writhe Wr (dimensionless) of the closed polygon ``c`` (k, 3) (last vertex joins the first): the Gauss
    double integral summed exactly over pairs of non-adjacent segments."""
    p1, p2 = c, np.roll(c, -1, axis=0)
    k = len(c)
    i, j = np.triu_indices(k, 2)
    keep = ~((i == 0) & (j == k - 1))  # the last segment is adjacent to the first
    i, j = i[keep], j[keep]
    return float(2.0 * np.sum(segment_pair_gauss(p1[i], p2[i], p1[j], p2[j])))


def knot_writhe(x):
    """Writhe of the open rope ``x`` (k, 3) closed far away: from its end out along +x, a large rectangle
    above, and back in along −x to its start (the rope's ends leave along ±x, so the closure crosses nothing
    and stays out of the knot's way). The writhe changes continuously with the rope's shape while no strands
    pass through each other; a strand crossing would change it by ±2."""
    a, b = x[0], x[-1]
    d = 3.0 * float(np.linalg.norm(b - a)) + 1.0
    ex, ez = np.array([d, 0.0, 0.0]), np.array([0.0, 0.0, d])
    return closed_writhe(np.vstack([x, b + ex, b + ex + ez, a - ex + ez, a - ex]))


def find_jump(measure, start=0):
    """The largest frame-to-frame change of ``measure`` (F,) from index ``start`` on, and how many times the
    typical (median) change over the same frames it is.

    Returns ``(i, change, ratio)``: the change happens between ``measure[i]`` and ``measure[i + 1]``."""
    d = np.abs(np.diff(np.asarray(measure, float)[start:]))
    i = int(np.argmax(d))
    return start + i, float(d[i]), float(d[i] / max(np.median(d), 1e-300))
