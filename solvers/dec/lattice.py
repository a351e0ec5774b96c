"""Well-centred lattice meshes: body-centred-cubic tets and periodic triangle grids.

Body-centred-cubic (BCC) tets
-----------------------------
Take a grid of cubes of side ``h`` and add a vertex at every cube centre. For
every pair of face-adjacent cubes ``(c1, c2)`` and every edge ``(a, b)`` of
their shared square, ``(c1, c2, a, b)`` is a BCC tet: two edges of length
``h`` (``c1c2`` and ``ab``, skew and orthogonal) and four of length
``h·√3/2``. Its circumcentre is its centroid and all four faces are acute
isosceles triangles, so every simplex contains its circumcentre
(well-centred): every signed circumcentric dual volume is positive,
boundary-truncated cells included (ch. 8 §6.2.1). The union of these tets
covers the cubes minus a square pyramid at every boundary square (the
domain's boundary is made of BCC faces, so it stays well-centred).

This is the mesh for positivity tests: jittered Delaunay meshes have slivers
whose circumcentres lie outside, and the 6-tet Freudenthal split of a cube is
degenerate (circumcentre on the shared diagonal, zero dual areas).

Periodic triangle grids
-----------------------
:func:`periodic_triangle_grid` builds the inputs of
:meth:`solvers.dec.complex.SimplicialComplex.from_periodic` for a flat torus
(Taylor–Green tests): ``"staggered"`` rows (acute isosceles triangles when
the cells are square, all ``⋆1 > 0``) or ``"right"`` triangles (whose
diagonals have ``⋆1 = 0``).
"""

from __future__ import annotations

import numpy as np

from .complex import orient_tets

__all__ = ["bcc_tets", "periodic_triangle_grid", "torus_surface"]


def bcc_tets(shape, spacing: float = 1.0, origin=(0.0, 0.0, 0.0), mask=None):
    """BCC tet mesh of a block of ``nx × ny × nz`` cubes (or of a subset of them).

    Parameters
    ----------
    shape : (nx, ny, nz) number of cubes per axis.
    spacing : cube side ``h`` (scene units).
    origin : position of the grid corner with the smallest coordinates.
    mask : optional ``(nx, ny, nz)`` bool array, or a callable taking cube
        centres ``(m, 3)`` and returning a bool ``(m,)``: which cubes take
        part. Tets are made for face-adjacent pairs of kept cubes only.
        Masks whose cubes touch only along an edge or at a corner give
        non-manifold meshes (rejected by the complex).

    Returns
    -------
    vertices : ``(n, 3)`` float, only the lattice points used by some tet.
    tets : ``(T, 4)`` int, positively oriented; ``T = 4 ×`` (number of adjacent kept pairs).
    """
    nx, ny, nz = (int(s) for s in shape)
    origin = np.asarray(origin, dtype=float)
    h = float(spacing)
    ii, jj, kk = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    centres = origin + h * (np.stack([ii, jj, kk], axis=-1) + 0.5)
    if mask is None:
        keep = np.ones((nx, ny, nz), dtype=bool)
    elif callable(mask):
        keep = np.asarray(mask(centres.reshape(-1, 3)), dtype=bool).reshape(nx, ny, nz)
    else:
        keep = np.asarray(mask, dtype=bool)
        if keep.shape != (nx, ny, nz):
            raise ValueError("mask must have the grid shape")

    def corner(i, j, k):
        return (i * (ny + 1) + j) * (nz + 1) + k

    n_corner = (nx + 1) * (ny + 1) * (nz + 1)

    def centre(i, j, k):
        return n_corner + (i * ny + j) * nz + k

    gi, gj, gk = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), np.arange(nz + 1), indexing="ij")
    corner_pos = origin + h * np.stack([gi, gj, gk], axis=-1).reshape(-1, 3)
    points = np.concatenate([corner_pos, centres.reshape(-1, 3)])

    tets = []
    for axis in range(3):
        step = np.zeros(3, dtype=int)
        step[axis] = 1
        lim = np.array([nx, ny, nz]) - step
        a, b, c = np.meshgrid(np.arange(lim[0]), np.arange(lim[1]), np.arange(lim[2]), indexing="ij")
        a, b, c = a.ravel(), b.ravel(), c.ravel()
        both = keep[a, b, c] & keep[a + step[0], b + step[1], c + step[2]]
        a, b, c = a[both], b[both], c[both]
        c1 = centre(a, b, c)
        c2 = centre(a + step[0], b + step[1], c + step[2])
        # the shared square lies in the plane (index + 1) along `axis`; its corners:
        u, v = [d for d in range(3) if d != axis]
        base = np.stack([a, b, c], axis=1)
        base[:, axis] += 1
        sq = []
        for du, dv in ((0, 0), (1, 0), (1, 1), (0, 1)):
            q = base.copy()
            q[:, u] += du
            q[:, v] += dv
            sq.append(corner(q[:, 0], q[:, 1], q[:, 2]))
        for s in range(4):
            tets.append(np.stack([c1, c2, sq[s], sq[(s + 1) % 4]], axis=1))
    tets = np.concatenate(tets) if tets else np.zeros((0, 4), dtype=np.int64)
    used, inverse = np.unique(tets, return_inverse=True)
    tets = inverse.reshape(tets.shape)
    vertices = points[used]
    return vertices, orient_tets(vertices, tets)


def periodic_triangle_grid(nx: int, ny: int, size=(1.0, 1.0), pattern: str = "staggered"):
    """Triangulated ``nx × ny`` grid of a periodic box, for :meth:`SimplicialComplex.from_periodic`.

    Parameters
    ----------
    nx, ny : vertices per period along x and y (``>= 3``; ``ny`` even for ``"staggered"``).
    size : (Lx, Ly) the periods.
    pattern : ``"staggered"`` — odd rows shifted by half a cell, two
        triangles per cell (acute when ``Lx/nx ≈ Ly/ny``); ``"right"`` — each
        cell split along its diagonal (right triangles, ``⋆1 = 0`` on diagonals).

    Returns
    -------
    positions : ``(nx·ny, 2)`` in ``[0, Lx) × [0, Ly)``.
    faces : ``(2·nx·ny, 3)`` counter-clockwise once unwrapped.
    offsets : ``(2·nx·ny, 3, 2)`` int wrap-around offsets (in periods).
    period : ``(2,)`` = size.
    """
    if nx < 3 or ny < 3:
        raise ValueError("need at least 3 vertices per period (the torus must be a simplicial complex)")
    if pattern == "staggered" and ny % 2:
        raise ValueError("staggered pattern needs an even ny")
    lx, ly = float(size[0]), float(size[1])
    hx, hy = lx / nx, ly / ny
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    i, j = i.ravel(), j.ravel()
    shift = (0.5 * (j % 2)) if pattern == "staggered" else np.zeros_like(i, dtype=float)
    positions = np.stack([(i + shift) * hx, j * hy], axis=1)

    def vid(a, b):
        return (a % nx) * ny + (b % ny)

    def off(a, b):
        return np.stack([a // nx, b // ny], axis=1)

    # corners as unwrapped integer lattice coordinates (a, b) before reduction
    if pattern == "right":
        quads = [((i, j), (i + 1, j), (i + 1, j + 1)), ((i, j), (i + 1, j + 1), (i, j + 1))]
    elif pattern == "staggered":
        even = (j % 2) == 0
        # even row j: row j+1 is shifted right by half a cell
        t1_even = ((i, j), (i + 1, j), (i, j + 1))
        t2_even = ((i + 1, j), (i + 1, j + 1), (i, j + 1))
        # odd row j: row j+1 is shifted left relative to it
        t1_odd = ((i, j), (i + 1, j + 1), (i, j + 1))
        t2_odd = ((i, j), (i + 1, j), (i + 1, j + 1))
        quads = []
        for te, to in ((t1_even, t1_odd), (t2_even, t2_odd)):
            quads.append(tuple((np.where(even, ce[0], co[0]), np.where(even, ce[1], co[1])) for ce, co in zip(te, to)))
    else:
        raise ValueError("pattern must be 'staggered' or 'right'")
    faces, offsets = [], []
    for tri in quads:
        faces.append(np.stack([vid(a, b) for a, b in tri], axis=1))
        offsets.append(np.stack([off(a, b) for a, b in tri], axis=1))
    faces = np.concatenate(faces)
    offsets = np.concatenate(offsets)
    return positions, faces, offsets, np.array([lx, ly])


def torus_surface(n_major: int = 24, n_minor: int = 8, major_radius: float = 3.0, minor_radius: float = 1.0):
    """Embedded torus of revolution triangulated with staggered rows (genus 1, closed).

    The periodic ``"staggered"`` grid of :func:`periodic_triangle_grid`
    (``n_major`` around the axis, ``n_minor`` around the tube, even) mapped to
    ``((R + r cos v) cos u, (R + r cos v) sin u, r sin v)``. With the default
    proportions every triangle is acute (all circumcentric duals positive).
    Returns ``vertices (n, 3)`` and outward-wound ``faces (2n, 3)``.
    """
    pos, faces, offsets, period = periodic_triangle_grid(n_major, n_minor, (2 * np.pi, 2 * np.pi))
    u, v = pos[:, 0], pos[:, 1]
    R, r = float(major_radius), float(minor_radius)
    vertices = np.stack([(R + r * np.cos(v)) * np.cos(u), (R + r * np.cos(v)) * np.sin(u), r * np.sin(v)], axis=1)
    # (u, v) counter-clockwise maps to the outward normal (∂u × ∂v points outward)
    return vertices, faces
