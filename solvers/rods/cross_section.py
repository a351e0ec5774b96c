"""Rod stiffness and density from a cross-section and material (SI units).

Cross-sections, with the first material director m1 along the section's
first axis:

* ``'CIRCLE'`` radius r;
* ``'ELLIPSE'`` semi-axes a = r along m1 and b = aspect·r along m2;
* ``'RIBBON'`` a rectangle of width 2r along m1 and thickness 2r·aspect along m2.

The bending stiffness against curvature *towards* m1 (ω₁, notes ch. 6 eq. 2)
is E·I₁ with ``I₁ = ∫ y₁² dA`` (y₁ the coordinate along m1), against curvature
towards m2 it is E·I₂; the twist stiffness is β = G·J with the torsion
constant J (exact for circle and ellipse, Saint-Venant's series for the
rectangle).
"""

from __future__ import annotations

import numpy as np

__all__ = ["SECTIONS", "section_properties", "rod_stiffness"]

SECTIONS = ("CIRCLE", "ELLIPSE", "RIBBON")


def section_properties(shape: str, radius: float, aspect: float = 1.0) -> dict:
    """``{'area' m², 'I1' m⁴, 'I2' m⁴, 'J' m⁴}`` of a cross-section (see the module docstring)."""
    r = float(radius)
    q = float(aspect)
    if not (np.isfinite(r) and r > 0):
        raise ValueError("the rod radius must be a positive length in metres")
    if not (np.isfinite(q) and 0 < q <= 1):
        raise ValueError("the cross-section aspect must be in (0, 1] (thickness / width)")
    if shape == "CIRCLE":
        a = b = r
        area = np.pi * r * r
        I1 = I2 = np.pi * r**4 / 4
        J = np.pi * r**4 / 2
    elif shape == "ELLIPSE":
        a, b = r, q * r
        area = np.pi * a * b
        I1 = np.pi * a**3 * b / 4
        I2 = np.pi * a * b**3 / 4
        J = np.pi * a**3 * b**3 / (a * a + b * b)
    elif shape == "RIBBON":
        w, t = 2 * r, 2 * r * q
        area = w * t
        I1 = t * w**3 / 12
        I2 = w * t**3 / 12
        # Saint-Venant torsion constant of a w × t rectangle (w ≥ t), series truncated after 5 terms
        k = np.arange(1, 10, 2)
        J = w * t**3 / 3 * (1 - 192 * t / (np.pi**5 * w) * np.sum(np.tanh(k * np.pi * w / (2 * t)) / k**5))
    else:
        raise ValueError(f"unknown cross-section {shape!r}; use one of {', '.join(SECTIONS)}")
    return {"area": float(area), "I1": float(I1), "I2": float(I2), "J": float(J)}


def rod_stiffness(*, youngs_modulus: float, density: float, radius: float, shape: str = "CIRCLE", aspect: float = 1.0,
                  orientation: float = 0.0, shear_modulus: float | None = None, poisson_ratio: float = 0.5) -> dict:
    """Stiffness parameters for :class:`~.model.RodModel` from material and section.

    ``youngs_modulus`` E (Pa), ``density`` ρ (kg/m³), ``radius`` (m), ``orientation``
    (rad) the angle of the section's first axis from the rest Bishop vector u;
    ``shear_modulus`` G (Pa), default ``E / (2(1 + ν))``.
    Returns ``{'bending_stiffness' (2, 2) N·m², 'twist_stiffness' N·m²,
    'linear_density' kg/m, 'stretch_stiffness' N}``.
    """
    E = float(youngs_modulus)
    if not (np.isfinite(E) and E > 0):
        raise ValueError("Young's modulus must be positive (Pa)")
    if not (np.isfinite(density) and density > 0):
        raise ValueError("the density must be positive (kg/m³)")
    G = E / (2.0 * (1.0 + poisson_ratio)) if shear_modulus is None else float(shear_modulus)
    if not (np.isfinite(G) and G > 0):
        raise ValueError("the shear modulus must be positive (Pa)")
    p = section_properties(shape, radius, aspect)
    c, s = np.cos(orientation), np.sin(orientation)
    rot = np.array([[c, -s], [s, c]])
    B = rot @ np.diag([E * p["I1"], E * p["I2"]]) @ rot.T
    return {"bending_stiffness": B, "twist_stiffness": G * p["J"], "linear_density": density * p["area"],
            "stretch_stiffness": E * p["area"]}
