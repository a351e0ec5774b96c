"""Implicit (conformalized) mean-curvature flow."""

import numpy as np
import pytest

from mesh_factory import grid_disk, icosphere, torus
from solvers import curvature, measures
from solvers.curvature_flow import CurvatureFlow
from solvers.mesh_checks import MeshError


def _noisy_sphere(level=3, amp=0.03, seed=0):
    v, f = icosphere(level)
    rng = np.random.default_rng(seed)
    return v * (1 + amp * rng.standard_normal(len(v)))[:, None], f


def test_flow_smooths_and_keeps_volume():
    v, f = _noisy_sphere()
    flow = CurvatureFlow(v, f, step=1.0)
    w0 = curvature.willmore_energy(v, f)
    vol0 = measures.enclosed_volume(v, f)
    energies = [w0]
    for x in flow.iter_frames(5):
        energies.append(curvature.willmore_energy(x, f))
        assert measures.enclosed_volume(x, f) == pytest.approx(vol0, rel=1e-12)
    assert energies[-1] < 0.5 * w0  # noise removed
    assert energies[-1] == pytest.approx(4 * np.pi, rel=0.02)  # towards a round sphere
    assert np.all(np.diff(energies) < 0)


def test_round_sphere_is_a_fixed_point_with_volume_preservation():
    v, f = icosphere(3)
    x = CurvatureFlow(v, f, step=2.0).step()
    # a round sphere only shrinks uniformly; rescaling restores it
    assert np.abs(np.linalg.norm(x, axis=1) - 1).max() < 2e-3


def test_scale_invariance_of_dimensionless_step():
    v, f = _noisy_sphere(2)
    a = CurvatureFlow(v, f, step=0.5).step()
    b = CurvatureFlow(v * 1e3, f, step=0.5).step()
    assert np.allclose(b, a * 1e3, rtol=1e-9, atol=1e-9)


def test_open_mesh_keeps_boundary_and_pins():
    v, f = grid_disk(10, 1.0, z_func=lambda x, y: 0.05 * np.sin(12 * x) * np.sin(9 * y))
    pinned = np.zeros(len(v), bool)
    pinned[60] = True
    flow = CurvatureFlow(v, f, step=1.0, pinned=pinned)
    x = flow.step()
    boundary = curvature.boundary_vertex_mask(f, len(v))
    assert np.array_equal(x[boundary], v[boundary])
    assert np.array_equal(x[60], v[60])
    assert np.abs(x[~boundary, 2]).max() < np.abs(v[~boundary, 2]).max()


def test_bad_input_rejected_before_state():
    v, f = icosphere(1)
    with pytest.raises(ValueError, match="positive"):
        CurvatureFlow(v, f, step=-1)
    bad = v.copy()
    bad[0] = np.nan
    with pytest.raises(MeshError):
        CurvatureFlow(bad, f)


def test_torus_flow_stays_finite():
    v, f, _ = torus(2.0, 0.5, 40, 16)
    flow = CurvatureFlow(v, f, step=5.0, substeps=2)
    for x in flow.iter_frames(3):
        assert np.isfinite(x).all()
    assert measures.genus(f, len(v)) == 1


def test_each_step_solves_the_backward_euler_system_with_one_analysis():
    """(M_t + τ L₀) x_{t+1} = M_t x_t to round-off at every step (against SuperLU); the sparse Cholesky's
    analysis is done once — only the mass diagonal changes, the pattern stays — and one numeric
    factorisation per step."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from solvers import geometry as geo

    v, f = _noisy_sphere(3)
    flow = CurvatureFlow(v, f, step=1.0, preserve_volume=False)
    L = geo.cotan_laplacian(v, f)
    for _ in range(3):
        x = flow.positions
        mass = geo.mixed_voronoi_areas(x, f)
        expected = spla.splu((sp.diags(mass) + flow.tau * L).tocsc()).solve(mass[:, None] * x)
        flow.step()
        assert np.abs(flow.positions - expected).max() < 1e-12 * np.abs(expected).max()
    assert flow._cholesky.analyses == 1
    assert flow._cholesky.factorisations == 3
