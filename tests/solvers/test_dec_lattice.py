"""Lattice generators: BCC tets (well-centred) and periodic triangle grids."""

import numpy as np
import pytest

from solvers.dec import SimplicialComplex, bcc_tets, circumcenters, periodic_triangle_grid, signed_tet_volumes


@pytest.mark.parametrize("shape", [(1, 1, 2), (3, 2, 2), (4, 4, 4)])
def test_bcc_counts_orientation_and_centres(shape):
    V, T = bcc_tets(shape, spacing=0.25)
    nx, ny, nz = shape
    pairs = (nx - 1) * ny * nz + nx * (ny - 1) * nz + nx * ny * (nz - 1)
    assert len(T) == 4 * pairs
    assert len(np.unique(V, axis=0)) == len(V)
    assert np.unique(T).tolist() == list(range(len(V)))  # no unreferenced lattice points
    vol = signed_tet_volumes(V, T)
    assert np.allclose(vol, 0.25**3 / 12)  # every BCC tet has volume h³/12
    assert np.abs(circumcenters(V[T]) - V[T].mean(axis=1)).max() < 1e-13
    cx = SimplicialComplex.from_tets(V, T)
    assert cx.hodge().nonpositive_counts == [0, 0, 0, 0]


def test_bcc_masks():
    full = bcc_tets((4, 4, 2))[1]
    half = bcc_tets((4, 4, 2), mask=lambda c: c[:, 0] < 2.0)[1]
    assert len(half) == 4 * (1 * 4 * 2 + 2 * 3 * 2 + 2 * 4 * 1)
    assert len(half) < len(full)
    with pytest.raises(ValueError):
        bcc_tets((2, 2, 2), mask=np.ones((3, 3, 3), bool))


@pytest.mark.parametrize("pattern", ["staggered", "right"])
def test_periodic_grid(pattern):
    pos, faces, offsets, period = periodic_triangle_grid(6, 4, size=(3.0, 2.0), pattern=pattern)
    assert pos.shape == (24, 2) and faces.shape == (48, 3) and offsets.shape == (48, 3, 2)
    corners = pos[faces] + offsets * period
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    assert np.all(cross > 0)
    assert 0.5 * cross.sum() == pytest.approx(6.0)  # the triangles tile the box
    cx = SimplicialComplex.from_periodic(pos, faces, offsets, period)
    assert cx.counts == (24, 72, 48) and cx.euler_characteristic == 0
    with pytest.raises(ValueError):
        periodic_triangle_grid(2, 4)
