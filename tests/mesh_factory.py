"""Small analytic meshes for tests (no files, no network)."""

from __future__ import annotations

import numpy as np
import trimesh


def icosphere(level: int, radius: float = 1.0):
    m = trimesh.creation.icosphere(subdivisions=level, radius=radius)
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def torus(major: float, minor: float, n_major: int, n_minor: int):
    """Parametric torus grid, each quad split along one diagonal; outward winding.

    Vertex (i, j) sits at u = 2πi/n_major (around the z axis), v = 2πj/n_minor
    (around the tube). Returns (vertices, faces, v_angles).
    """
    u = 2 * np.pi * np.arange(n_major) / n_major
    v = 2 * np.pi * np.arange(n_minor) / n_minor
    uu, vv = np.meshgrid(u, v, indexing="ij")
    r = major + minor * np.cos(vv)
    verts = np.stack([r * np.cos(uu), r * np.sin(uu), minor * np.sin(vv)], axis=-1).reshape(-1, 3)
    idx = np.arange(n_major * n_minor).reshape(n_major, n_minor)
    a = idx
    b = np.roll(idx, -1, axis=0)
    c = np.roll(np.roll(idx, -1, axis=0), -1, axis=1)
    d = np.roll(idx, -1, axis=1)
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return verts, faces, vv.ravel()


def torus_curvatures(major: float, minor: float, v_angles: np.ndarray):
    """Analytic (H, K) of the torus at tube angle v, outward normal, H = mean."""
    c = np.cos(v_angles)
    K = c / (minor * (major + minor * c))
    H = (major + 2 * minor * c) / (2 * minor * (major + minor * c))
    return H, K


def voxel_surface(filled: np.ndarray, size: float = 1.0):
    """Closed outward-wound triangle surface of a boolean voxel array (x, y, z)."""
    filled = np.asarray(filled, bool)
    pad = np.pad(filled, 1)
    quads = []
    # For each axis and direction, faces where a filled voxel meets an empty one.
    for axis in range(3):
        for sign in (1, -1):
            nb = np.roll(pad, -sign, axis=axis)
            cells = np.argwhere(pad & ~nb) - 1  # voxel coordinates (unpadded)
            for cell in cells:
                base = cell.astype(float)
                offs = np.zeros(3)
                offs[axis] = 1.0 if sign > 0 else 0.0
                o1, o2 = [(axis + 1) % 3, (axis + 2) % 3]
                e1 = np.zeros(3)
                e1[o1] = 1
                e2 = np.zeros(3)
                e2[o2] = 1
                p0 = base + offs
                quad = [p0, p0 + e1, p0 + e1 + e2, p0 + e2]
                if sign < 0:
                    quad = quad[::-1]
                quads.append(quad)
    pts = np.array(quads).reshape(-1, 3)
    uniq, inv = np.unique(np.round(pts, 6), axis=0, return_inverse=True)
    q = inv.reshape(-1, 4)
    faces = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    return uniq * size, faces.astype(np.int64)


def grid_disk(n: int = 8, size: float = 1.0, z_func=None):
    """Flat (or height-field) square grid with boundary: (n+1)² vertices."""
    x = np.linspace(0, size, n + 1)
    xx, yy = np.meshgrid(x, x, indexing="ij")
    zz = np.zeros_like(xx) if z_func is None else z_func(xx, yy)
    verts = np.stack([xx, yy, zz], -1).reshape(-1, 3)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return verts, faces.astype(np.int64)


def random_rotation(seed: int = 0) -> np.ndarray:
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


def grid_rectangle(nx: int, ny: int, length_x: float = 1.0, length_y: float = 1.0, z_func=None):
    """Flat (or height-field) ``nx × ny``-vertex grid on ``[0, length_x] × [0, length_y]``.

    Vertex ``(i, j)`` is index ``i * ny + j`` at ``(i length_x/(nx−1), j length_y/(ny−1))``;
    each quad is split along its ``(i, j)–(i+1, j+1)`` diagonal, counter-clockwise seen from +z.
    """
    x = np.linspace(0, length_x, nx)
    y = np.linspace(0, length_y, ny)
    xx, yy = np.meshgrid(x, y, indexing="ij")
    zz = np.zeros_like(xx) if z_func is None else z_func(xx, yy)
    verts = np.stack([xx, yy, zz], -1).reshape(-1, 3)
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return verts, faces.astype(np.int64)


def sheet(n: int = 8, size: float = 1.0, z: float = 0.0, centre: bool = False):
    """An ``n × n``-vertex flat sheet (:func:`grid_disk`) at height ``z``, centred on the z axis if asked."""
    v, f = grid_disk(n - 1, size)
    if centre:
        v[:, :2] -= 0.5 * size
    v[:, 2] += z
    return v, f


def inclined_plane(angle: float, half_size: float = 2.0):
    """A square plane (two triangles) rising along +x by ``angle`` rad, through the origin: ``(4, 3), (2, 3)``."""
    c, s, r = np.cos(angle), np.sin(angle), half_size
    v = np.array([[-r * c, -r, -r * s], [r * c, -r, r * s], [r * c, r, r * s], [-r * c, r, -r * s]])
    return v, np.array([[0, 1, 2], [0, 2, 3]])
