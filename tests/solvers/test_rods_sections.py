"""Cross-sections, resampling and the envelope fit used by the helical-buckling benchmark."""

import numpy as np
import pytest

from solvers.rods import fit_tanh_envelope, resample_polyline, rod_stiffness, section_properties


def test_section_properties():
    c = section_properties("CIRCLE", 0.01)
    assert c["area"] == pytest.approx(np.pi * 1e-4) and c["I1"] == c["I2"] == pytest.approx(np.pi * 1e-8 / 4)
    assert c["J"] == pytest.approx(2 * c["I1"])
    e = section_properties("ELLIPSE", 0.02, 0.5)
    assert e["I1"] / e["I2"] == pytest.approx(4.0)  # (a/b)²
    r = section_properties("RIBBON", 0.01, 0.1)  # 2 cm × 2 mm strip
    assert r["I1"] == pytest.approx(0.002 * 0.02**3 / 12) and r["I2"] == pytest.approx(0.02 * 0.002**3 / 12)
    assert r["J"] == pytest.approx(0.02 * 0.002**3 / 3 * (1 - 0.63 * 0.1), rel=5e-3)  # thin-strip formula
    with pytest.raises(ValueError, match="unknown cross-section"):
        section_properties("SQUARE", 0.01)
    with pytest.raises(ValueError, match="radius"):
        section_properties("CIRCLE", -1)


def test_rod_stiffness_soft_rope_and_orientation():
    p = rod_stiffness(youngs_modulus=1e6, density=1000.0, radius=0.005)
    assert p["bending_stiffness"] == pytest.approx(1e6 * np.pi * 0.005**4 / 4 * np.eye(2))
    assert p["twist_stiffness"] == pytest.approx(1e6 / 3 * np.pi * 0.005**4 / 2)  # ν = 0.5
    assert p["linear_density"] == pytest.approx(1000 * np.pi * 0.005**2)
    q = rod_stiffness(youngs_modulus=1.0, density=1.0, radius=1.0, shape="RIBBON", aspect=0.2, orientation=np.pi / 2)
    B = q["bending_stiffness"]
    assert B[0, 0] < B[1, 1] and abs(B[0, 1]) < 1e-12  # the wide axis turned onto v


def test_resample_polyline():
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0.0]])
    out = resample_polyline(pts, 5)
    assert np.allclose(out, [[0, 0, 0], [0.5, 0, 0], [1, 0, 0], [1, 0.5, 0], [1, 1, 0]])
    ring = resample_polyline(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]]), 8, closed=True)
    assert np.allclose(np.linalg.norm(np.diff(np.vstack([ring, ring[:1]]), axis=0), axis=1), 0.5)
    with pytest.raises(ValueError, match="at least 2 distinct points"):
        resample_polyline(np.zeros((3, 3)), 10)


def test_tanh_envelope_fit_recovers_s_star():
    s = np.linspace(0, 9.29, 300)
    f = np.tanh((s - 4.7) / 0.38165) ** 2
    s_star, centre, linf = fit_tanh_envelope(s, f)
    assert s_star == pytest.approx(0.38165, rel=1e-6) and centre == pytest.approx(4.7, abs=1e-6) and linf < 1e-6
