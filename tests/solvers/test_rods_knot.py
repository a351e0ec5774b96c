"""A trefoil knot twisted until it jumps (course notes ch. 6 §9.2, Fig. 1), and the writhe that measures it.

The knot and the shape measures live in ``sample_scenes/_trefoil.py`` (numpy only; the scene
``rods_trefoil.py`` uses them). The writhe is the exact segment-pair Gauss integral (Klenin & Langowski 2000),
checked here against an independent midpoint-rule quadrature and exact linking numbers.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "sample_scenes"))

import _trefoil  # noqa: E402

from solvers.rods import RodModel, RodSimulation, RodTopology, resample_polyline, rod_stiffness  # noqa: E402


def _circle(n, center=(0, 0, 0), axes=((1, 0, 0), (0, 1, 0)), r=1.0):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)[:, None]
    return np.asarray(center) + r * (np.cos(t) * np.asarray(axes[0]) + np.sin(t) * np.asarray(axes[1]))


def _midpoint_writhe(c):
    """Midpoint-rule Gauss double integral over a closed polygon (an independent, first-order quadrature)."""
    e = np.roll(c, -1, axis=0) - c
    m = c + 0.5 * e
    d = m[:, None] - m[None]
    r = np.linalg.norm(d, axis=-1)
    np.fill_diagonal(r, np.inf)
    return float(np.sum(np.einsum("ijk,ijk->ij", np.cross(e[:, None], e[None]), d) / r**3) / (4 * np.pi))


def test_linking_number_is_exact_for_polygons():
    a = _circle(40)
    hopf = _circle(37, center=(1, 0, 0), axes=((1, 0, 0), (0, 0, 1)))
    apart = _circle(37, center=(3, 0, 0), axes=((1, 0, 0), (0, 0, 1)))
    assert abs(abs(_trefoil.linking_number(a, hopf)) - 1.0) < 1e-9
    assert abs(_trefoil.linking_number(a, apart)) < 1e-9
    # reversing one component flips the sign
    assert abs(_trefoil.linking_number(a, hopf) + _trefoil.linking_number(a, hopf[::-1])) < 1e-9


def test_writhe_of_trefoil_matches_quadrature_and_symmetries():
    t = np.linspace(0, 2 * np.pi, 800, endpoint=False)
    k = np.c_[np.sin(t) + 2 * np.sin(2 * t), np.cos(t) - 2 * np.cos(2 * t), -np.sin(3 * t)]
    wr = _trefoil.closed_writhe(k)
    assert abs(wr - _midpoint_writhe(k)) < 1e-3
    assert 3.0 < abs(wr) < 3.6  # the standard trefoil curve's writhe is about ±3.35
    assert abs(_trefoil.closed_writhe(k * [1, 1, -1]) + wr) < 1e-9  # a mirror image has the opposite writhe
    q, _ = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    assert abs(_trefoil.closed_writhe(2.5 * k @ q.T + 1.0) - wr) < 1e-9  # rigid motions and scale leave it
    planar = np.c_[np.cos(t), np.sin(t) + 0.3 * np.sin(2 * t), 0 * t]
    assert abs(_trefoil.closed_writhe(planar)) < 1e-12


def test_open_knot_writhe_and_a_strand_crossing_steps_by_two():
    rope = resample_polyline(_trefoil.open_trefoil(tail=0.15), 80, False)
    assert abs(_trefoil.knot_writhe(rope) + 3.0) < 0.4  # the loose knot keeps most of the trefoil's writhe
    straight = np.c_[np.linspace(-0.2, 0.2, 30), np.zeros(30), np.zeros(30)]
    assert abs(_trefoil.knot_writhe(straight)) < 1e-12
    # a crossing change: a strand passing ±h over another changes the closed curve's writhe by ≈ 2 as h → 0
    s = np.linspace(-1, 1, 60)

    def loop(h):
        a = np.c_[s, 0 * s, 0 * s]
        b = np.c_[0 * s[::-1], s[::-1], h + 0 * s]
        return np.vstack([a, [1, 1, 0], b, [-1, -1, h]])

    assert abs(abs(_trefoil.closed_writhe(loop(1e-4)) - _trefoil.closed_writhe(loop(-1e-4))) - 2.0) < 1e-3


def test_find_jump_reports_the_largest_step():
    m = np.r_[np.linspace(0, 1, 20), np.linspace(3, 3.5, 10)]
    i, change, ratio = _trefoil.find_jump(m, start=2)
    assert i == 19 and change == pytest.approx(2.0) and ratio > 20


def test_twisted_trefoil_knot_jumps():
    """The knot of the sample scene (80 vertices, 5 mm rope, E = 1 MPa, G = E/3, gravity off, self-contact with 8
    passes, 10 substeps at 24 fps), relaxed untwisted for 0.5 s and then twisted negatively at 0.1 turn per frame:
    its writhe first drifts slowly and then, at a critical twist, changes many times faster in a few frames
    while the twist hardly changes — the jump. Measured here: the knot relaxes to writhe −3.04; the largest
    step is −0.375 per frame at −4.15 turns against a median step of 0.0146 (26×), the writhe moves by −1.98
    over the 9 frames around it (−0.35 over the 9 frames before those), and the strands stay in contact (still a knot: an untied rope has no close strands) with no
    step near ±2 (no strand passing through another)."""
    radius, n, fps, sub = _trefoil.RADIUS, 80, 24, 10
    relax, ramp_frames, turns = 12, 46, 4.6  # 0.1 turn per frame
    frames = relax + ramp_frames + 2
    rest = resample_polyline(_trefoil.open_trefoil(tail=0.15), n, False)
    topo = RodTopology.from_counts([n], [False])
    p = rod_stiffness(youngs_modulus=1e6, shear_modulus=1e6 / 3, density=1000.0, radius=radius)
    model = RodModel(topo, rest, bending_stiffness=p["bending_stiffness"][None],
                     twist_stiffness=np.array([p["twist_stiffness"]]), linear_density=np.array([p["linear_density"]]),
                     naturally_straight=np.array([True]))

    def twist(t):  # relative turns at time t (s); frame f is at (f − 1)/fps
        return -turns * float(np.clip((t * fps - relax) / ramp_frames, 0.0, 1.0))

    def schedule(t):  # the clamps turn in opposite directions, half each
        return np.array([-np.pi * twist(t)]), np.array([np.pi * twist(t)])

    sim = RodSimulation(model, rest, clamp_start=True, clamp_end=True, twist_schedule=schedule, contact_radius=radius,
                        contact_iterations=8, gravity=np.zeros(3), drag=0.15, dt=1.0 / (fps * sub), substeps=sub)
    shapes = [rest] + [sim.step().copy() for _ in range(frames - 1)]
    wr = np.array([_trefoil.knot_writhe(x) for x in shapes])
    closest = np.array([_trefoil.min_nonadjacent_distance(x, exclude=3) for x in shapes]) / radius
    assert abs(wr[relax] + 3.0) < 0.3  # relaxed, untwisted: still the trefoil's writhe
    i, change, ratio = _trefoil.find_jump(wr, start=relax)
    twist_at_jump = twist((i + 0.5) / fps)
    assert ratio > 10 and change > 0.2, (i, change, ratio)
    assert -4.6 < twist_at_jump < -3.0, twist_at_jump
    # the jump moves the knot far: over ±4 frames around it the writhe changes by more than 1
    assert abs(wr[min(i + 5, frames - 1)] - wr[i - 4]) > 1.0
    # while before it, over the same twist increment, the shape hardly changed
    assert abs(wr[i - 6] - wr[i - 15]) < 0.3 * abs(wr[min(i + 5, frames - 1)] - wr[i - 4])
    # no strand passed through another (a crossing steps the writhe by ±2) and the knot is still tied
    assert np.abs(np.diff(wr)).max() < 1.0
    assert closest[-10:].max() < 2.3
