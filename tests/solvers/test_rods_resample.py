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


def test_resampled_points_are_uniform_in_arc_length_and_bad_curves_are_refused():
    """Open: the ends kept and every step the same length along the polyline; closed: ``count`` points round
    the loop, the closing segment included (a repeated end point dropped). NaN, too few distinct points,
    too few vertices and zero length raise with a sentence."""
    pts = np.array([[0, 0, 0], [3, 0, 0], [3, 4, 0]], float)  # length 7
    new = resample_polyline(pts, 8)
    assert np.allclose(new[0], pts[0]) and np.allclose(new[-1], pts[-1])
    s_new = np.array([0, 1, 2, 3, 4, 5, 6, 7.0])
    on_first = s_new <= 3
    assert np.allclose(new[on_first, 0], s_new[on_first]) and np.allclose(new[~on_first, 1], s_new[~on_first] - 3)
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 0]], float)  # closed, end repeated
    ring = resample_polyline(square, 8, closed=True)
    steps = np.linalg.norm(np.diff(np.vstack([ring, ring[:1]]), axis=0), axis=1)
    assert len(ring) == 8 and np.allclose(steps, 0.5)
    for bad, kwargs, message in (
        (np.array([[0, 0, 0], [np.nan, 0, 0]]), {}, "NaN"),
        (np.array([[1, 2, 3], [1, 2, 3]]), {}, "at least 2 distinct points"),
        (np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0]]), dict(closed=True), "at least 3 distinct points"),
        (pts, dict(count=1), "at least 2 vertices"),
        (square, dict(count=2, closed=True), "at least 3 vertices"),
    ):
        with pytest.raises(ValueError, match=message):
            resample_polyline(bad, kwargs.pop("count", 5), **kwargs)
    with pytest.raises(ValueError, match="zero length"):
        resample_values(np.zeros((3, 3)), [1.0, 2.0, 3.0], 4)


def test_tangent_deviation_is_the_angle_of_each_edge_to_the_axis():
    from solvers.rods import tangent_deviation

    x = np.array([[0, 0, 0], [1, 0, 0], [2, 1, 0], [2, 1, -2], [1, 1, -2]], float)
    phi = tangent_deviation(x, [2.0, 0.0, 0.0])  # the axis need not be a unit vector
    assert np.allclose(phi, [0.0, np.pi / 4, np.pi / 2, np.pi])
