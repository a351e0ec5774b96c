"""Tendril perversion (ch. 6 Fig. 2): a naturally curled ribbon held straight between clamps, then released,
coils into two helices of opposite handedness (sign of the discrete torsion on each half)."""

import numpy as np

from solvers.rods import RodModel, RodSimulation, RodTopology, rod_stiffness


def _ribbon(n, length, coil_radius, wobble, hand_first):
    s = np.linspace(0.0, length, n)
    a = s / coil_radius
    rest = np.c_[coil_radius * np.sin(a), coil_radius * (1 - np.cos(a)), 1e-4 * s]
    el = np.linalg.norm(np.diff(rest, axis=0), axis=1)
    ss = np.r_[0.0, np.cumsum(el)]
    amp = wobble * np.sin(np.pi * ss / ss[-1])
    hand = np.where(ss < ss[-1] / 2, hand_first, -hand_first)
    wob = np.c_[ss, amp * np.cos(ss / coil_radius), hand * amp * np.sin(ss / coil_radius)]
    d = np.diff(wob, axis=0)
    d /= np.linalg.norm(d, axis=1)[:, None]
    return rest, np.vstack([[0.0, 0.0, 0.0], np.cumsum(el[:, None] * d, axis=0)])


def _torsion(x):
    """Discrete torsion per interior edge (1/m): the signed angle between consecutive curvature binormals."""
    e = np.diff(x, axis=0)
    el = np.linalg.norm(e, axis=1)
    t = e / el[:, None]
    kb = np.cross(t[:-1], t[1:])
    ang = np.arctan2(np.einsum("ij,ij->i", np.cross(kb[:-1], kb[1:]), t[1:-1]), np.einsum("ij,ij->i", kb[:-1], kb[1:]))
    return ang / el[1:-1]


def _release(hand_first, n=60, length=0.7, coil_radius=0.03, seconds=4.0):
    rest, start = _ribbon(n, length, coil_radius, 5e-3, hand_first)
    p = rod_stiffness(youngs_modulus=2e6, shear_modulus=2e6 / 3, density=1000.0, radius=0.006, shape="RIBBON", aspect=0.5)
    model = RodModel(RodTopology.from_counts([n]), rest, bending_stiffness=p["bending_stiffness"],
                     twist_stiffness=p["twist_stiffness"], linear_density=p["linear_density"])
    pull = 0.45 * length

    def towards_start(t):
        w = min(t / (0.6 * seconds), 1.0)
        return np.zeros((1, 3)), np.array([[-pull * w * w * (3 - 2 * w), 0.0, 0.0]])

    sim = RodSimulation(model, start, clamp_start=True, clamp_end=True, translation_schedule=towards_start, drag=0.3,
                        dt=1 / 120, substeps=5)
    for _ in range(int(seconds * 24)):
        sim.step()
    return sim, _torsion(sim.x)


def test_released_curled_ribbon_forms_a_perversion():
    for hand in (1.0, -1.0):
        sim, tau = _release(hand)
        h = len(tau) // 2
        first, second = tau[: h - 4], tau[h + 4:]
        # each half is a helix of one hand (the seed's), the two hands are opposite
        assert np.sign(first.mean()) == hand and np.sign(second.mean()) == -hand, (first.mean(), second.mean())
        assert np.mean(np.sign(first) == hand) > 0.9 and np.mean(np.sign(second) == -hand) > 0.9
        assert min(abs(first.mean()), abs(second.mean())) > 10.0  # 1/m: coiled, not straight (natural κ = 33/m)
        # one perversion, near the middle: the smoothed torsion changes sign once, within the middle fifth
        smooth = np.convolve(tau, np.ones(8) / 8, "valid")
        changes = np.flatnonzero(np.sign(smooth[:-1]) != np.sign(smooth[1:])) + 4
        assert len(changes) == 1 and abs(changes[0] - h) < 0.1 * len(tau), changes
        # the link is zero (clamps): the halves' total turning of the binormal cancels within 15 %
        assert abs(first.sum() + second.sum()) < 0.15 * (abs(first.sum()) + abs(second.sum()))
        assert sim.last_strain < 1e-8
