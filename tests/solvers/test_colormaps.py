"""The diverging colour map of the curvature tools (solvers/colormaps.py): sRGB decoding, the robust symmetric
clip range and the map's ends, middle, clipping and NaN handling, in the linear RGBA Blender stores."""

import numpy as np
import pytest

from solvers.colormaps import diverging_colors, srgb_to_linear, symmetric_limit


def test_srgb_decoding_matches_iec_61966_2_1():
    """0 and 1 are fixed, the linear toe below 0.04045 is c/12.92, mid grey 0.5 decodes to 0.2140, and the
    two branches meet continuously at the threshold."""
    c = np.array([0.0, 0.04045, 0.5, 1.0])
    lin = srgb_to_linear(c)
    assert lin[0] == 0.0 and lin[3] == pytest.approx(1.0, abs=1e-15)
    assert lin[1] == pytest.approx(0.04045 / 12.92, rel=1e-12)
    assert lin[2] == pytest.approx(0.21404, abs=1e-5)
    above = srgb_to_linear(np.nextafter(0.04045, 1.0))
    assert abs(above - lin[1]) < 1e-7
    assert np.all(np.diff(srgb_to_linear(np.linspace(0, 1, 101))) > 0)


def test_symmetric_limit_ignores_outliers_and_non_finite_values():
    """The larger of |2nd| and |98th| percentile: a few spikes do not set the range; NaN and ±inf are left out;
    an empty or all-zero field gives 1 (no division by zero)."""
    v = np.r_[np.linspace(-1.0, 2.0, 1000), [1e6, -1e6, np.nan, np.inf]]
    lim = symmetric_limit(v)
    finite = v[np.isfinite(v)]
    assert lim == pytest.approx(max(abs(np.percentile(finite, 2)), abs(np.percentile(finite, 98))), rel=1e-12)
    assert 1.9 < lim < 2.1
    assert symmetric_limit(np.array([])) == 1.0
    assert symmetric_limit(np.zeros(10)) == 1.0
    assert symmetric_limit(np.array([np.nan, np.inf])) == 1.0


def test_diverging_map_ends_middle_clipping_and_nan():
    """−limit is the map's blue end, 0 its grey middle, +limit its red end (sRGB table decoded to linear);
    values beyond ±limit clip to the ends; NaN is drawn as 0; alpha is 1; the red channel rises and the blue
    falls monotonically across the range."""
    col = diverging_colors(np.array([-3.0, -1.0, 0.0, 1.0, 5.0, np.nan]), limit=1.0)
    assert col.shape == (6, 4) and np.all(col[:, 3] == 1.0)
    blue, grey, red = srgb_to_linear([0.230, 0.299, 0.754]), srgb_to_linear([0.865] * 3), srgb_to_linear([0.706, 0.016, 0.150])
    assert np.allclose(col[1, :3], blue) and np.allclose(col[0, :3], blue)  # clipped below
    assert np.allclose(col[2, :3], grey) and np.allclose(col[5, :3], grey)  # NaN → 0
    assert np.allclose(col[3, :3], red) and np.allclose(col[4, :3], red)  # clipped above
    ramp = diverging_colors(np.linspace(-1, 1, 201), limit=1.0)
    assert np.all(np.diff(ramp[:100, 0]) > 0) and np.all(np.diff(ramp[100:, 2]) < 0)
    # the default limit is the robust one: one spike does not grey out the rest
    v = np.r_[np.linspace(-1, 1, 99), 1e3]
    assert np.allclose(diverging_colors(v), diverging_colors(v, limit=symmetric_limit(v)))
    assert np.allclose(diverging_colors(v)[-2, :3], red, atol=0.02)
