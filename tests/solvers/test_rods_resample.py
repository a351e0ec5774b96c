"""Per-point values resampled with the centerline (radius per point) and per-edge contact radii."""

import numpy as np
import pytest

from solvers.rods import RodModel, RodSimulation, RodTopology, resample_polyline, resample_values


def test_values_follow_the_resampled_points():
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0], [1, 2, 0]], float)  # a duplicate point is dropped
    radius = np.array([1.0, 2.0, 2.0, 4.0])
    new = resample_polyline(pts, 7)
    vals = resample_values(pts, radius, 7)
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(new, axis=0), axis=1))])  # arc length 0..3
    expected = np.where(s <= 1, 1 + s, 2 + (s - 1))  # linear in arc length on each segment
    assert np.allclose(vals, expected, atol=1e-12)
    ring = resample_values(pts[[0, 1, 3]], [1.0, 3.0, 5.0], 6, closed=True)
    assert ring[0] == pytest.approx(1.0) and ring.max() <= 5.0 and ring.min() >= 1.0
    with pytest.raises(ValueError, match="values for"):
        resample_values(pts, [1.0, 2.0], 5)


def test_contact_radius_per_edge():
    n = 8
    rest = np.c_[np.linspace(0, 1, n), np.zeros(n), np.zeros(n)]
    model = RodModel(RodTopology.from_counts([n]), rest, bending_stiffness=1e-3, twist_stiffness=1e-3)
    per_edge = np.linspace(0.01, 0.02, n - 1)
    sim = RodSimulation(model, contact_radius=per_edge)
    assert np.allclose(sim.contact_radius, per_edge)
    assert sim.contact_exclude == int(np.ceil(2 * 0.02 / (1 / 7))) + 1
    uniform = RodSimulation(model, contact_radius=0.01)
    assert np.allclose(uniform.contact_radius, 0.01)
