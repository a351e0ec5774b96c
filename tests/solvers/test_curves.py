"""Plane-curve measures (course notes ch. 1): turning number theorem, lengths."""

import math

import numpy as np
import pytest

from mesh_factory import random_rotation
from solvers.curves import CurveError, curve_measures


def _circle(n, r=1.0, ccw=True):
    t = 2 * np.pi * np.arange(n) / n
    if not ccw:
        t = -t
    return np.stack([r * np.cos(t), r * np.sin(t), np.zeros(n)], axis=1)


def test_circle_turning_number_and_length():
    m = curve_measures(_circle(64), closed=True)
    assert abs(m["turning_number"]) == 1
    assert abs(m["total_signed_curvature"]) == pytest.approx(2 * math.pi, abs=1e-12)
    assert m["length"] == pytest.approx(64 * 2 * math.sin(math.pi / 64))
    assert m["total_curvature"] == pytest.approx(2 * math.pi, abs=1e-12)
    # reversing the traversal flips the sign
    r = curve_measures(_circle(64, ccw=False), closed=True)
    assert r["turning_number"] == -m["turning_number"]


def test_figure_eight_turning_number_zero():
    t = 2 * np.pi * np.arange(200) / 200
    pts = np.stack([np.sin(t), np.sin(t) * np.cos(t), np.zeros_like(t)], axis=1)
    m = curve_measures(pts, closed=True)
    assert m["turning_number"] == 0
    assert abs(m["total_signed_curvature"]) < 1e-9
    assert m["total_curvature"] > 2 * math.pi


def test_double_loop_and_rotated_plane():
    t = 2 * np.pi * np.arange(300) / 300
    # limaçon with inner loop: turning number ±2
    rr = 0.5 + np.cos(t)
    pts = np.stack([rr * np.cos(t), rr * np.sin(t), np.zeros_like(t)], axis=1)
    pts = pts @ random_rotation(5).T * 1e3 + 7.0
    m = curve_measures(pts, closed=True)
    assert abs(m["turning_number"]) == 2
    assert m["planarity"] < 1e-12


def test_open_curve_and_bad_input():
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 0]], float)  # duplicate end point
    m = curve_measures(pts, closed=False)
    assert m["points"] == 3 and m["length"] == pytest.approx(2.0)
    assert m["turning_number"] is None
    assert m["total_curvature"] == pytest.approx(math.pi / 2)
    with pytest.raises(CurveError, match="at least 2"):
        curve_measures(np.zeros((1, 3)), closed=False)
    with pytest.raises(CurveError, match="NaN"):
        curve_measures(np.array([[0, 0, 0], [np.nan, 0, 0]]), closed=False)
