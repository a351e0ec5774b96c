"""Dynamics of discrete shells and cubic shells (course notes ch. 4 §4–5, ch. 5 §6, ch. 12).

:class:`ShellSimulation` is the stateful solver behind the DDG Shell bake: it validates everything in
its constructor, keeps the factorised Jacobian, and exposes :meth:`~ShellSimulation.step` (one frame of
``substeps`` inner steps) and :meth:`~ShellSimulation.iter_frames`.

Per inner step of length ``h = frame_dt / substeps`` (state ``x, v, a`` at time ``t``):

1. prescribed motion at ``t + h``: pinned vertices on their track (linear interpolation of
   ``pin_track``), colliders on theirs (``collider_track``);
2. external forces ``M g`` and wind (:class:`~.forces.WindField`, evaluated at the step's start);
3. the integrator (:mod:`.integrators`): Newmark β = ¼, γ = ½ (ch. 4 §4) solved by inexact Newton with
   the constant prefactored Jacobian (ch. 5 §6.2), explicit Newmark (β = 0), or backward Euler. Air
   damping ``−c_air m_i v_i`` and hinge Rayleigh damping ``−c θ̇ ∇θ`` (ch. 4 §4) are implicit. With
   Newmark, two kinds of step are taken with backward Euler instead (counted in
   ``stats['backward_euler_steps']``): steps with contact (average acceleration has no numerical
   dissipation, so the stiff membrane modes a contact excites — ω h ≈ 40 for cotton at 48 steps/s — ring
   on and, through the spring nonlinearity, gain energy: measured 0.8 J → 300 J on a cotton drape; backward
   Euler damps them like the inelastic contact it models), and the first step when the initial state is far
   from equilibrium (the elastic part of ``a_0``, ``−M⁻¹∇E(x_0)`` — gravity and wind do not count —, would
   move a vertex by more than a tenth of the mean edge in the predictor, e.g. a flat start with a curved
   rest shape: Newmark's predictor is then folded over and Newton does not converge). Backward Euler
   leaves ``a = M⁻¹ f(x)`` consistent for the Newmark steps that follow. **Fallback.** A step without
   contact whose Newton solve stops unconverged with a residual displacement ``max|G_i|/m_i`` above ``1e-5 L`` (stiff cotton in motion, whose nearly inextensible
   membrane buckles into wrinkles the inexact Newton iteration creeps towards: on the benchmark's 40 × 40
   flag in wind 45 of 46 Newmark steps) is redone by the linearly implicit backward Euler step of
   :mod:`.linear_implicit` (``step_fallback='LINEARLY_IMPLICIT'``, the default: one factorisation, always
   complete, first order and damped like that integrator; ``stats['linear_fallback_steps']``), or, with
   ``step_fallback='BACKWARD_EULER'``, a failed Newmark step by backward Euler with Newton (which on cotton
   mostly stops unconverged too). Steps with contact keep their backward Euler Newton result even
   unconverged: on an 8 × 8 cotton sheet landing on a sphere the linear step stretched the membrane to
   2.3 J of elastic energy where the unconverged Newton step held 0.015 J. After a step was redone the
   next 1, 2, 4, … steps that could fall back, doubling with each failure in a row up to
   ``fallback_skip_limit`` (32, or 8 for the backward Euler fallback), go to the fallback directly
   (``stats['fallback_skipped_steps']``); a Newton step that is kept resets it. Measured on the
   benchmark's 40 × 40 cotton flag, Newmark at 2 substeps, 24 frames: 1.0 s per frame with the backward
   Euler fallback (2,449 Newton iterations, 45 steps unconverged) against 67 ms with the linear one (170,
   none unconverged). Scenes whose Newton solves converge (the hat, the beams and the rubber tubes of
   ``sample_scenes/``) bake bit for bit as before;
4. contact (:mod:`.contact`), ground plane and collider meshes: with an implicit integrator *inside* the
   step — a one-sided penalty on the distance to the nearest collider triangle (or the ground) and IPC's
   lagged, smoothed Coulomb friction potential are part of the incremental potential that Newton
   minimises (:class:`~.contact.ContactPotential`, candidates from a cKDTree once per step), followed by an
   inelastic velocity filter (separating normal velocity and outward acceleration removed at contacts);
   a vertex that still ends inside the clearance, and every contact of the explicit integrator, is
   pushed out with the inelastic Coulomb-frictional projection; self-collision (optional) is always
   resolved after the step by projection;
5. plasticity (ch. 4 §5): where ``|θ − θ̄| > plastic_yield_angle`` the rest angle moves toward ``θ``,
   ``θ̄ ← θ̄ + min(1, plastic_rate h) (θ − θ̄ − yield · sign(θ − θ̄))`` (``set_rest_angles``), so creases
   stay after release;
6. NaN/∞ anywhere stops the simulation with :class:`ShellSimulationError` (the state stays at the last
   good step, so a bake keeps its frames).

Momenta (ch. 5 §8): with no gravity, wind, pins, contact or damping the elastic forces are rigid-motion
invariant, Newmark conserves linear momentum exactly (after the first Newton iteration already) and,
for linear forces (plates with the IBM), energy and angular momentum too.

Times: ``time`` starts at 0 with the initial state; ``pin_track`` and ``collider_track`` times are
seconds on that clock. SI units throughout (m, s, kg, N).
"""

from __future__ import annotations

import numpy as np

from .. import geometry as geo
from ..sparse_cholesky import NotPositiveDefiniteError
from .contact import (SelfCollision, ShellColliders, apply_contact_response, build_contact_potential,
                      ground_contacts)
from .forces import WindField, isotropic_damping_matrix, lumped_masses, wind_forces
from .integrators import ImplicitSolver, predict, scheme_coefficients
from .linear_implicit import LinearlyImplicitStepper

__all__ = ["ShellSimulation", "ShellInputError", "ShellSimulationError", "interpolate_track"]

MODELS = ("CUBIC_SHELLS", "DISCRETE_SHELLS")
MEMBRANES = ("SPRINGS", "STVK", "NONE")
JACOBIANS = ("CONSTANT", "EXACT")
STEP_FALLBACKS = ("LINEARLY_IMPLICIT", "BACKWARD_EULER")


class ShellInputError(ValueError):
    """Bad input to a shell simulation; the message is a sentence for the user."""


class ShellSimulationError(RuntimeError):
    """The simulation became unstable (NaN or infinite values); the state is the last good step."""


def interpolate_track(times: np.ndarray, positions: np.ndarray, t: float) -> np.ndarray:
    """Positions ``(k, 3)`` at time ``t`` by linear interpolation of ``positions`` ``(F, k, 3)`` at ``times``
    ``(F,)`` (held constant before the first and after the last time)."""
    if len(times) == 1 or t <= times[0]:
        return positions[0].copy()
    if t >= times[-1]:
        return positions[-1].copy()
    j = int(np.searchsorted(times, t, side="right")) - 1
    w = (t - times[j]) / (times[j + 1] - times[j])
    return (1.0 - w) * positions[j] + w * positions[j + 1]


def _array(value, shape, name, dtype=float):
    try:
        a = np.array(value, dtype=dtype)
    except (TypeError, ValueError):
        raise ShellInputError(f"{name} must be a numeric array of shape {shape}") from None
    if a.shape != shape:
        raise ShellInputError(f"{name} must have shape {shape}, not {a.shape}")
    if dtype is float and not np.isfinite(a).all():
        raise ShellInputError(f"{name} has NaN or infinite values")
    return a


def _number(value, name, minimum=None, strictly=False):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ShellInputError(f"{name} must be a number") from None
    if not np.isfinite(x):
        raise ShellInputError(f"{name} must be finite")
    if minimum is not None and (x < minimum or (strictly and x == minimum)):
        raise ShellInputError(f"{name} must be {'greater than' if strictly else 'at least'} {minimum}")
    return x


def _track(track, k, name):
    if track is None:
        return None
    try:
        times, positions = track
    except (TypeError, ValueError):
        raise ShellInputError(f"{name} must be a pair (times, positions)") from None
    try:
        times = np.asarray(times, float).reshape(-1)
        positions = np.asarray(positions, float)
    except (TypeError, ValueError):
        raise ShellInputError(f"{name} must be a pair (times, positions) of numeric arrays") from None
    F = len(times)
    if F == 0:
        raise ShellInputError(f"{name} needs at least one time")
    if positions.shape != (F, k, 3):
        raise ShellInputError(f"{name} positions must have shape ({F}, {k}, 3), not {positions.shape}")
    if not (np.isfinite(times).all() and np.isfinite(positions).all()):
        raise ShellInputError(f"{name} has NaN or infinite values")
    if F > 1 and not np.all(np.diff(times) > 0):
        raise ShellInputError(f"{name} times must be strictly increasing")
    return times, positions


def _bending_term(energy):
    terms = getattr(energy, "terms", None)
    for term in ([energy] if terms is None else list(terms)):
        if hasattr(term, "hinge_angle_gradients") and hasattr(term, "set_rest_angles"):
            return term
    return None


class ShellSimulation:
    """A shell (cloth, paper, a hat, a can) moving under gravity, wind, pins and contact.

    Parameters
    ----------
    rest_vertices : ``(n, 3)`` m, the rest (stress-free) shape — curved for a shell.
    faces : ``(m, 3)`` int triangles.
    initial_vertices, initial_velocities : ``(n, 3)`` m, m/s; default the rest shape at rest.
    model : ``'CUBIC_SHELLS'`` (isometric bending model, ch. 5) or ``'DISCRETE_SHELLS'`` (nonlinear hinge,
        ch. 4 eq. 2).
    material : a :class:`~.materials.ShellMaterial` (``area_density`` kg/m² gives the lumped masses).
    membrane : ``'SPRINGS'``, ``'STVK'`` or ``'NONE'`` (bending only).
    material_axis : ``(3,)`` or per face ``(m, 3)`` first material direction (orthotropy), or ``None``.
    pinned : ``(n,)`` bool; ``pin_track`` ``(times (F,), positions (F, k, 3))`` for the ``k`` pinned
        vertices in index order (``None``: they stay where they start).
    gravity : ``(3,)`` m/s². ``air_damping`` 1/s (force ``−c m_i v_i``; 0 = exact free fall).
    bending_damping : Rayleigh hinge damping ``c`` in N·m·s (force ``−c θ̇ ∇θ``, ch. 4 §4).
    wind : sequence of :class:`~.forces.WindField`.
    colliders : :class:`~.contact.ShellColliders` or ``None``; ``collider_track`` ``(times (F,),
        positions (F, V, 3))`` of its input vertices for animated colliders.
    ground_height : z (m) of a ground plane or ``None``.
    collision_thickness : m, the sheet's half thickness kept from colliders (and ``thickness`` of
        self-contact); ``friction`` Coulomb coefficient (ground, and colliders without their own).
    self_collision : vertex–triangle self-contact (:class:`~.contact.SelfCollision`).
    implicit_contact : ground and collider contact inside the implicit solve (default; ``False`` = the
        projection after the step). ``contact_stiffness`` the penalty ``κ_i c_x h²/m_i`` (dimensionless);
        ``friction_velocity`` m/s the slip speed below which friction acts as static (IPC's ε_v);
        ``contact_max_newton`` the iterations of a backward Euler step (contact, a stiff Newmark start and,
        with ``step_fallback='BACKWARD_EULER'``, the retry of an unconverged Newmark step), whose tolerance
        is ``max(newton_tol, 1e-6)``.
    plastic_yield_angle : rad or ``None`` (no plasticity); ``plastic_rate`` 1/s.
    integrator : ``'NEWMARK'`` (β = ¼, γ = ½), ``'EXPLICIT'`` (β = 0, γ = ½), ``'BACKWARD_EULER'``, or
        ``'LINEARLY_IMPLICIT'`` (backward Euler with one Newton step on the current SPD Jacobian and contact
        as velocity constraints in the solve, :mod:`.linear_implicit`: one factorisation per substep, no
        Newton loop — fast for stiff cloth in contact, first order and damped).
    jacobian : ``'CONSTANT'`` (inexact Newton, prefactored, exact fallback on stalls) or ``'EXACT'``.
    frame_dt : s per frame; ``substeps`` inner steps per frame.
    newton_tol : Newton stops when ``max|Δx| ≤ newton_tol × L`` (``L`` the rest bounding-box diagonal).
    max_newton : iterations per step.
    step_fallback : what redoes an implicit step whose Newton solve failed (module docstring, step 3):
        ``'LINEARLY_IMPLICIT'`` (default; steps without contact) or ``'BACKWARD_EULER'`` (Newton; Newmark
        steps only).
    strain_limit : linearly implicit steps (that integrator and the fallback): no edge ends a step stretched or
        shrunk by more than this fraction of its rest length (:mod:`.strain_limit`; 0 = off, the default here;
        the bake's cloth presets 0.1).
    substep_halvings : Linearly Implicit with a ``strain_limit``: a substep whose linear step left more than
        ``halving_fraction`` (5 %) of the edges beyond the limit — a landing or a gust faster than the substep
        resolves, whose stretch friction then holds — is taken again as two of half the length, each again up
        to this many times (0 = never, the default here; the bake's *Adaptive Substeps* 2). Counted in
        ``stats['halved_substeps']``; a substep that is not halved is the same as without.
    linear_tolerance, linear_max_iterations : Linearly Implicit's linear solve (conjugate gradients on the
        edge-pattern factor, :meth:`.linear_implicit.LinearlyImplicitStepper._solve`) stops when its error
        estimate is ``≤ linear_tolerance`` of ``Δv`` (relative), or after ``linear_max_iterations`` and then
        solves directly.
    stall_ratio : the constant-Jacobian iteration refactorises when ``‖G_k‖ > stall_ratio ‖G_{k−1}‖``.
    energy : optional prebuilt energy (``.gradient``, ``.hessian``, ``.rest_hessian``, ``.energy``) used
        instead of ``build_shell_energy`` (tests, custom models).

    Attributes
    ----------
    x, v, a : ``(n, 3)`` state; ``time`` s; ``masses`` ``(n,)`` kg; ``stats`` dict of counters.
    fallback_skip_limit : the most steps taken directly by the fallback after Newton solves that failed
        (module docstring, step 3); 0 tries Newton on every step.
    """

    def __init__(self, rest_vertices, faces, *, initial_vertices=None, initial_velocities=None,
                 model="CUBIC_SHELLS", material=None, membrane="SPRINGS", material_axis=None,
                 pinned=None, pin_track=None, gravity=(0.0, 0.0, -9.81), air_damping=0.0,
                 bending_damping=0.0, wind=(), colliders=None, collider_track=None, ground_height=None,
                 collision_thickness=0.002, friction=0.3, self_collision=False,
                 plastic_yield_angle=None, plastic_rate=0.0, integrator="NEWMARK", jacobian="CONSTANT",
                 frame_dt=1.0 / 24.0, substeps=1, newton_tol=1e-8, max_newton=20, energy=None,
                 stall_ratio=0.9, implicit_contact=True, contact_stiffness=1.0e4, friction_velocity=4.0e-3,
                 contact_max_newton=60, linear_tolerance=1e-3, linear_max_iterations=20,
                 step_fallback="LINEARLY_IMPLICIT", strain_limit=0.0, substep_halvings=0):
        # --- mesh ---------------------------------------------------------------------------
        try:
            rest = np.array(rest_vertices, float)
            tri = np.array(faces)
        except (TypeError, ValueError):
            raise ShellInputError("the mesh must be numeric arrays of vertices (n, 3) and triangles (m, 3)") from None
        if rest.ndim != 2 or rest.shape[1] != 3 or len(rest) < 3:
            raise ShellInputError("the rest vertices must be an (n, 3) array with at least 3 vertices")
        if not np.isfinite(rest).all():
            raise ShellInputError("the rest shape has NaN or infinite coordinates")
        if tri.ndim != 2 or tri.shape[1] != 3 or len(tri) == 0:
            raise ShellInputError("the faces must be an (m, 3) array of triangles (triangulate n-gons first)")
        if not np.issubdtype(tri.dtype, np.integer):
            if not np.all(np.isfinite(tri)) or not np.all(tri == np.round(tri)):
                raise ShellInputError("face indices must be integers")
        tri = tri.astype(np.int64)
        n = len(rest)
        if tri.min() < 0 or tri.max() >= n:
            raise ShellInputError("faces refer to vertices that do not exist")
        if np.any((tri[:, 0] == tri[:, 1]) | (tri[:, 1] == tri[:, 2]) | (tri[:, 0] == tri[:, 2])):
            raise ShellInputError("some faces repeat a vertex (degenerate triangles)")
        area = 0.5 * np.linalg.norm(np.cross(rest[tri[:, 1]] - rest[tri[:, 0]], rest[tri[:, 2]] - rest[tri[:, 0]]), axis=1)
        extent = float(np.linalg.norm(rest.max(axis=0) - rest.min(axis=0)))
        if extent == 0.0:
            raise ShellInputError("the rest shape has zero size")
        if np.any(area <= 1e-14 * extent ** 2):
            raise ShellInputError(f"{int(np.sum(area <= 1e-14 * extent ** 2))} faces have zero area in the rest shape")
        self.rest_vertices = rest
        self.faces = tri
        self.n = n
        self.length_scale = extent
        e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
        self.mean_edge = float(np.mean(np.linalg.norm(rest[e[:, 0]] - rest[e[:, 1]], axis=1)))

        # --- options ------------------------------------------------------------------------
        if model not in MODELS:
            raise ShellInputError(f"model must be one of {', '.join(MODELS)}")
        if membrane not in MEMBRANES:
            raise ShellInputError(f"membrane must be one of {', '.join(MEMBRANES)}")
        if jacobian not in JACOBIANS:
            raise ShellInputError(f"jacobian must be one of {', '.join(JACOBIANS)}")
        try:
            self.c_x, self.c_v = scheme_coefficients(integrator)
        except ValueError as exc:
            raise ShellInputError(str(exc)) from None
        self.model, self.membrane, self.integrator, self.jacobian = model, membrane, integrator, jacobian
        if step_fallback not in STEP_FALLBACKS:
            raise ShellInputError(f"step_fallback must be one of {', '.join(STEP_FALLBACKS)}")
        self.step_fallback = step_fallback
        self.frame_dt = _number(frame_dt, "frame_dt", 0.0, strictly=True)
        try:
            substeps_int = int(substeps)
        except (TypeError, ValueError):
            raise ShellInputError("substeps must be a whole number") from None
        if substeps_int < 1 or substeps_int != substeps:
            raise ShellInputError("substeps must be a whole number of at least 1")
        self.substeps = substeps_int
        self.dt = self.frame_dt / self.substeps
        self.gravity = _array(gravity, (3,), "gravity")
        self.air_damping = _number(air_damping, "air_damping", 0.0)
        self.bending_damping = _number(bending_damping, "bending_damping", 0.0)
        self.collision_thickness = _number(collision_thickness, "collision_thickness", 0.0)
        self.friction = _number(friction, "friction", 0.0)
        self.newton_tol = _number(newton_tol, "newton_tol", 0.0, strictly=True)
        self.max_newton = int(_number(max_newton, "max_newton", 1))
        self.ground_height = None if ground_height is None else _number(ground_height, "ground_height")
        self.implicit_contact = bool(implicit_contact)
        self.contact_max_newton = int(_number(contact_max_newton, "contact_max_newton", 1))
        self.linear_tolerance = _number(linear_tolerance, "linear_tolerance", 0.0)
        self.linear_max_iterations = int(_number(linear_max_iterations, "linear_max_iterations", 0))
        self.strain_limit = _number(strain_limit, "strain_limit", 0.0)
        if self.strain_limit >= 1.0:
            raise ShellInputError("strain_limit is a fraction of the rest length below 1 (0.1 = 10 %; 0 = off)")
        self.substep_halvings = int(_number(substep_halvings, "substep_halvings", 0.0))
        self.halving_fraction = 0.05  # of the edges, pulled back by the strain limit in one substep
        self._n_edges = None  # the mesh's edge count (on first use)
        self.retry_tol = 1e-5  # × L: a Newmark step left further from its solution is redone
        # after a step had to be redone by the fallback, the next steps go to the fallback directly: 1, then
        # 2, 4, … up to this many after each further failure in a row (stiff cloth in motion fails the
        # Newton solve step after step); a Newton step that is kept resets it
        self.fallback_skip_limit = 8 if step_fallback == "BACKWARD_EULER" else 32
        self._fallback_skip = self._fallback_backoff = 0
        self._last_linear_step = -2  # the index of the last step the linear fallback took
        self.contact_stiffness = _number(contact_stiffness, "contact_stiffness", 0.0, strictly=True)
        self.friction_velocity = _number(friction_velocity, "friction_velocity", 0.0, strictly=True)
        self.plastic_yield_angle = None if plastic_yield_angle is None else _number(
            plastic_yield_angle, "plastic_yield_angle", 0.0)
        self.plastic_rate = _number(plastic_rate, "plastic_rate", 0.0)
        wind = tuple(wind or ())
        if not all(isinstance(w, WindField) for w in wind):
            raise ShellInputError("wind must be a sequence of WindField")
        self.wind = wind
        if colliders is not None and not isinstance(colliders, ShellColliders):
            raise ShellInputError("colliders must be a ShellColliders or None")
        self.colliders = colliders
        self.collider_track = _track(collider_track, colliders.n_input_vertices, "collider_track") \
            if (colliders is not None and collider_track is not None) else None
        if collider_track is not None and colliders is None:
            raise ShellInputError("collider_track needs colliders")

        # --- state --------------------------------------------------------------------------
        self.x = rest.copy() if initial_vertices is None else _array(initial_vertices, (n, 3), "initial_vertices")
        self.v = np.zeros((n, 3)) if initial_velocities is None else _array(initial_velocities, (n, 3), "initial_velocities")
        self.pinned = np.zeros(n, bool) if pinned is None else _array(pinned, (n,), "pinned", dtype=bool)
        self.free = ~self.pinned
        self.pinned_index = np.flatnonzero(self.pinned)
        self.pin_track = _track(pin_track, len(self.pinned_index), "pin_track") if pin_track is not None else None
        self.pin_rest = self.x[self.pinned_index].copy()
        if self.pin_track is not None:
            self.x[self.pinned_index] = interpolate_track(*self.pin_track, 0.0)

        # --- material and energy --------------------------------------------------------------
        if material is None:
            raise ShellInputError("a material is needed (area density, thickness, Young's modulus)")
        density = getattr(material, "area_density", None)
        if density is None:
            raise ShellInputError("the material has no area density")
        density = _number(density, "the material's area density", 0.0, strictly=True)
        self.material = material
        self.masses = lumped_masses(rest, tri, density)
        loose = self.masses <= 0
        if loose.any():
            raise ShellInputError(f"{int(loose.sum())} vertices belong to no face (loose vertices have no mass); "
                                  "delete them first")
        if energy is None:
            try:
                from .materials import build_shell_energy
            except ImportError as exc:  # pragma: no cover - until the energies exist
                raise ShellInputError(f"the shell energies are not available: {exc}") from None
            axis = None if material_axis is None else np.asarray(material_axis, float)
            if axis is not None and axis.shape not in ((3,), (len(tri), 3)):
                raise ShellInputError(f"material_axis must be (3,) or ({len(tri)}, 3)")
            if axis is not None and not np.isfinite(axis).all():
                raise ShellInputError("material_axis has NaN or infinite values")
            energy = build_shell_energy(rest, tri, material, model=model, membrane=membrane, axis=axis)
        self.energy = energy
        self.bending = _bending_term(energy)
        if self.bending_damping > 0 and self.bending is None:
            raise ShellInputError("bending damping needs a bending energy with hinges")
        if self.plastic_yield_angle is not None and self.bending is None:
            raise ShellInputError("plasticity needs a bending energy with hinges")

        # --- solver ---------------------------------------------------------------------------
        self.warnings: list[str] = []  # sentences for the user about accepted but doubtful input
        if integrator == "EXPLICIT" and self.solver_hint_unstable(density):
            self.warnings.append("the explicit integrator needs small steps for this material; "
                                 "use more substeps (or NEWMARK) if the bake stops with an instability")
        self.a = np.zeros((n, 3))
        self.time = 0.0
        self.stats = {"steps": 0, "frames": 0, "newton_iterations": 0, "max_newton_iterations": 0,
                      "jacobian_refactorisations": 0, "unconverged_steps": 0, "collisions_resolved": 0,
                      "ground_contacts": 0, "self_collisions_resolved": 0, "plastic_hinges": 0,
                      "contacts_in_solve": 0, "contact_fallbacks": 0, "backward_euler_steps": 0,
                      "linear_iterations": 0, "linear_direct_fallbacks": 0, "fallback_skipped_steps": 0,
                      "linear_fallback_steps": 0, "strain_limited_edges": 0,
                      # the frame whose substeps pulled back the most edges (its index from 0, -1 if none) and how many
                      "peak_frame_strain_limited_edges": 0, "peak_strain_limited_frame": -1, "halved_substeps": 0}
        rest_damping = None
        if self.bending is not None and self.bending_damping > 0:
            _, g, ids = self.bending.hinge_angle_gradients(rest)
            rest_damping = isotropic_damping_matrix(self.bending_damping, g, ids, n)
        self.solver = None
        self.linear_stepper = LinearlyImplicitStepper(self) if integrator == "LINEARLY_IMPLICIT" else None
        self._fallback_stepper = None  # the linear fallback's LinearlyImplicitStepper, made on first use
        if integrator not in ("EXPLICIT", "LINEARLY_IMPLICIT"):
            order = None  # SuperLU's own orderings (measured as fast as nested dissection here)
            self.solver = ImplicitSolver(
                energy, self.masses, self.free, self.dt, self.c_x, self.c_v, air_damping=self.air_damping,
                bending=self.bending, bending_damping=self.bending_damping, rest_damping=rest_damping,
                jacobian=jacobian, order=order, length_scale=extent, newton_tol=self.newton_tol,
                max_newton=self.max_newton, stall_ratio=stall_ratio, rest_vertices=rest)
        # backward Euler steps (module docstring, step 3) with more Newton iterations: contact steps, and
        # Newmark's start transient and the retry of a Newmark step that did not converge
        self.damped_solver = None
        if integrator not in ("EXPLICIT", "LINEARLY_IMPLICIT"):
            if integrator == "BACKWARD_EULER" and self.contact_max_newton == self.max_newton and self.newton_tol >= 1e-6:
                self.damped_solver = self.solver
            else:
                self.damped_solver = ImplicitSolver(
                    energy, self.masses, self.free, self.dt, 1.0, 1.0, air_damping=self.air_damping,
                    bending=self.bending, bending_damping=self.bending_damping, rest_damping=rest_damping,
                    jacobian=jacobian, order=order, length_scale=extent, newton_tol=max(self.newton_tol, 1e-6),
                    max_newton=self.contact_max_newton, stall_ratio=stall_ratio, rest_vertices=rest)
        self.self_collision = SelfCollision(rest, tri, np.where(self.free, 1.0 / self.masses, 0.0),
                                            self.collision_thickness) if self_collision else None
        # initial acceleration a_0 = M⁻¹ f(x_0, v_0, 0) (Newmark needs it)
        self.a = self._accelerations(self.x, self.v, self._external(self.x, self.v, 0.0))
        if not np.isfinite(self.a).all():
            raise ShellInputError("the initial forces are not finite (check the material and the initial shape)")

    # --- helpers ---------------------------------------------------------------------------------
    def solver_hint_unstable(self, density) -> bool:
        """Whether an explicit step ``dt`` is beyond the stable limit ``≈ 2/ω_max`` of the edge springs
        (a rough estimate from the stiffest spring and the lightest vertex)."""
        terms = getattr(self.energy, "terms", [self.energy])
        k = max((float(np.max(t.stiffness)) for t in terms if hasattr(t, "rest_lengths") and hasattr(t, "stiffness")),
                default=0.0)
        if k == 0.0:
            return False
        omega = np.sqrt(8.0 * k / float(self.masses.min()))  # 2 vertices, 2k per spring, several springs
        return self.dt * omega > 2.0

    def _external(self, x, v, t):
        f = self.masses[:, None] * self.gravity
        if self.wind:
            f = f + wind_forces(self.wind, t, x, self.faces, v)
        return f

    def _forces(self, x, v, external):
        from .forces import bending_damping_forces

        f = external - np.asarray(self.energy.gradient(x), float).reshape(-1, 3)
        if self.air_damping:
            f = f - self.air_damping * self.masses[:, None] * v
        if self.bending is not None and self.bending_damping > 0:
            _, g, ids = self.bending.hinge_angle_gradients(x)
            f = f + bending_damping_forces(self.bending_damping, g, ids, v)[0]
        return f

    def _residual_displacement(self, res, x_hat, external) -> float:
        """``max_i |G_i| / m_i`` (m) of an implicit step's result: how far its remaining force imbalance would
        move a vertex (the measure of the Newton tolerance)."""
        f = self._forces(res.x, res.v, external)
        G = self.masses[:, None] * (res.x - x_hat) - self.c_x * self.dt ** 2 * f
        return float(np.abs(G[self.free] / self.masses[self.free, None]).max(initial=0.0))

    def _stiff_start(self, x0, h) -> bool:
        """Whether the elastic part of the initial acceleration, ``−M⁻¹∇E(x₀)``, would move a vertex by more
        than a tenth of the mean edge in Newmark's first predictor (a start far from equilibrium, e.g. flat
        with a curved rest shape: the stiff membrane's transient is then damped by a backward Euler first
        step). External forces do not count: a sheet at rest in its rest shape that a strong wind meets is
        in equilibrium elastically, and its first step is an ordinary Newmark step (it was taken for a stiff
        start, whose backward Euler solve — up to ``contact_max_newton`` iterations — then failed on the
        benchmark's 40 × 40 cotton flag: 0.5 s of a 2.3 s bake)."""
        if self.integrator != "NEWMARK":
            return False
        elastic = -np.asarray(self.energy.gradient(x0), float).reshape(-1, 3) / self.masses[:, None]
        elastic = elastic * self.free[:, None]
        return self.c_x * h * h * float(np.abs(elastic).max(initial=0.0)) > 0.1 * self.mean_edge

    def _contact_potential(self, x0, guess):
        return build_contact_potential(
            x0, guess, self.free, self.masses, self.dt, 1.0, ground_height=self.ground_height,
            colliders=self.colliders, sheet_thickness=self.collision_thickness, friction=self.friction,
            stiffness_ratio=self.contact_stiffness, band_fraction=0.1, band_floor=1e-4 * self.mean_edge,
            friction_velocity=self.friction_velocity)

    def _accelerations(self, x, v, external):
        a = self._forces(x, v, external) / self.masses[:, None]
        a[self.pinned] = 0.0
        return a

    def pinned_positions(self, t: float) -> np.ndarray:
        """Positions ``(k, 3)`` of the pinned vertices at time ``t``."""
        if self.pin_track is None:
            return self.pin_rest
        return interpolate_track(*self.pin_track, t)

    @property
    def rest_angles(self):
        """The bending term's rest dihedral angles ``θ̄`` ``(h,)`` rad (``None`` without hinges)."""
        return None if self.bending is None else np.array(self.bending.rest_angles, float)

    def set_rest_angles(self, theta_bar) -> None:
        """Set the rest angles ``θ̄`` ``(h,)`` (e.g. carry a crease over from another simulation)."""
        if self.bending is None:
            raise ShellInputError("this energy has no hinges")
        self.bending.set_rest_angles(np.asarray(theta_bar, float))

    # --- stepping --------------------------------------------------------------------------------
    def _linear_step(self, stepper, x0, v0, t1, pin_now, external):
        """``(x, v, a)`` of one linearly implicit substep by ``stepper`` (:mod:`.linear_implicit`), its contacts
        counted."""
        try:
            x, v, a, touching = stepper.step(x0, v0, t1, pin_now, external)
        except NotPositiveDefiniteError:  # M + h²K with K ⪰ 0 is SPD unless something is NaN or infinite
            raise ShellSimulationError(
                f"the shell simulation became unstable at t = {t1:.4g} s (NaN or infinite forces); "
                "try more substeps, more damping or a stiffer membrane") from None
        self.stats["contacts_in_solve"] += touching
        self.stats["collisions_resolved"] += touching
        return x, v, a

    def _backward_euler_solve(self, x0, v0, a0, pin_now, v_pinned, external, contact):
        """A backward Euler step with Newton (:attr:`damped_solver`) from the guess ``x₀ + h v₀``; the contact
        potential, if any, rebuilt for that guess. Returns ``(StepState, x̂, contact)``."""
        h = self.dt
        x_hat, v_hat = predict("BACKWARD_EULER", h, x0, v0, a0)
        guess = x0 + h * v0
        guess[self.pinned_index] = pin_now
        if contact is not None:
            contact = self._contact_potential(x0, guess)
        return self.damped_solver.solve(x_hat, v_hat, guess, v_pinned, external, contact=contact), x_hat, contact

    def _substep(self):
        """One substep of ``dt`` — with Linearly Implicit, a strain limit and ``substep_halvings``, halved where
        its linear step left too many edges beyond the limit (:meth:`_halving_substep`)."""
        if self.linear_stepper is not None and self.strain_limit and self.substep_halvings:
            self._halving_substep(self.dt, self.substep_halvings)
        else:
            self._single_substep()

    def _halving_substep(self, h: float, halvings: int) -> None:
        """A substep of length ``h`` from the current state; taken again as two of ``h / 2`` (each again up to
        ``halvings − 1`` times) when its strain limit pulled back more than ``halving_fraction`` of the edges.
        Everything the discarded try changed is put back first: the state, the counters, the linear step's
        lagged contacts, the colliders' placement and plastic rest angles."""
        configured = self.dt
        saved = self._saved_state() if halvings else None
        before = self.stats["strain_limited_edges"]
        self.dt = h  # what the substep and the linear stepper take as its length
        try:
            self._single_substep()
        finally:
            self.dt = configured
        if saved is None or self.stats["strain_limited_edges"] - before <= self.halving_fraction * self._edge_count():
            return
        self._restore_state(saved)
        self.stats["halved_substeps"] += 1
        for _ in range(2):
            self._halving_substep(0.5 * h, halvings - 1)

    def _edge_count(self) -> int:
        if self._n_edges is None:
            self._n_edges = len(geo.unique_edges(self.faces)[0])
        return self._n_edges

    def _saved_state(self):
        st = self.linear_stepper
        return (self.x.copy(), self.v.copy(), self.a.copy(), self.time, dict(self.stats), st.lagged_state(),
                None if self.colliders is None else dict(self.colliders.__dict__),
                None if self.plastic_yield_angle is None else self.rest_angles)

    def _restore_state(self, saved) -> None:
        x, v, a, time, stats, lagged, colliders, rest_angles = saved
        self.x, self.v, self.a, self.time = x, v, a, time
        self.stats.clear()
        self.stats.update(stats)
        self.linear_stepper.set_lagged_state(lagged)
        if colliders is not None:
            self.colliders.__dict__.update(colliders)
        if rest_angles is not None and not np.array_equal(rest_angles, self.rest_angles):
            self.set_rest_angles(rest_angles)

    def _single_substep(self):
        h = self.dt
        t1 = self.time + h
        x0, v0, a0 = self.x, self.v, self.a
        pin_now = self.pinned_positions(t1)
        v_pinned = np.zeros_like(x0)
        v_pinned[self.pinned_index] = (pin_now - x0[self.pinned_index]) / h
        colliders = self.colliders
        if colliders is not None and self.collider_track is not None:
            colliders.set_vertices(interpolate_track(*self.collider_track, t1))
        external = self._external(x0, v0, t1)
        x_hat, v_hat = predict(self.integrator, h, x0, v0, a0)
        if self.integrator == "LINEARLY_IMPLICIT":
            x, v, a = self._linear_step(self.linear_stepper, x0, v0, t1, pin_now, external)
            iterations, refac, converged = 1, 1, True
        elif self.integrator == "EXPLICIT":
            x = x_hat
            x[self.pinned_index] = pin_now
            # M a = f(x, v̂ + γ h a): air damping exactly, hinge damping with v̂ (explicit)
            v_est = np.where(self.free[:, None], v_hat, v_pinned)
            a = self._forces(x, v_est, external) + self.air_damping * self.masses[:, None] * v_est
            a = a / (self.masses[:, None] * (1.0 + self.c_v * h * self.air_damping))
            a[self.pinned] = 0.0
            v = np.where(self.free[:, None], v_hat + self.c_v * h * a, v_pinned)
            iterations, refac, converged = 0, 0, True
        else:
            guess = x_hat + self.c_x * h * h * a0
            guess[self.pinned_index] = pin_now
            contact = None
            if self.implicit_contact and (self.ground_height is not None or colliders is not None):
                contact = self._contact_potential(x0, guess)
            damped = contact is not None or (self.stats["steps"] == 0 and self._stiff_start(x0, h))
            linear = self.step_fallback == "LINEARLY_IMPLICIT"
            # the steps a failed Newton solve hands to the fallback: with the linear one every step without
            # contact (module docstring, step 3), with backward Euler the Newmark steps
            can_fall_back = contact is None if linear else (not damped and self.damped_solver is not self.solver)
            iterations = refac = 0
            res = None
            failed = False
            if can_fall_back and self._fallback_skip:  # the last Newton solve failed: this step directly
                self._fallback_skip -= 1
                self.stats["fallback_skipped_steps"] += 1
                failed = True
            else:
                if damped:  # backward Euler: contact or a stiff start
                    res, x_hat, contact = self._backward_euler_solve(x0, v0, a0, pin_now, v_pinned, external, contact)
                    self.stats["backward_euler_steps"] += int(self.damped_solver is not self.solver)
                else:
                    res = self.solver.solve(x_hat, v_hat, guess, v_pinned, external)
                iterations, refac = res.iterations, res.refactorisations
                if can_fall_back:  # left further from its solution than retry_tol: redone by the fallback
                    failed = (not res.converged and self._residual_displacement(res, x_hat, external)
                              > self.retry_tol * self.length_scale)
                    if failed:
                        self._fallback_backoff = min(2 * self._fallback_backoff or 1, self.fallback_skip_limit)
                        self._fallback_skip = self._fallback_backoff
                    else:
                        self._fallback_backoff = 0
            if failed and linear:  # linearly implicit backward Euler: one factorisation, always complete
                stepper = self._fallback_stepper
                if stepper is None:
                    stepper = self._fallback_stepper = LinearlyImplicitStepper(self)
                if self._last_linear_step != self.stats["steps"] - 1:
                    stepper.forget_contacts()  # its lagged contact state is from an earlier run of fallbacks
                x, v, a = self._linear_step(stepper, x0, v0, t1, pin_now, external)
                self._last_linear_step = self.stats["steps"]
                iterations, refac, converged = iterations + 1, refac + 1, True
                self.stats["linear_fallback_steps"] += 1
            else:
                if failed:  # the backward Euler fallback of a Newmark step
                    res, x_hat, _ = self._backward_euler_solve(x0, v0, a0, pin_now, v_pinned, external, None)
                    iterations, refac = iterations + res.iterations, refac + res.refactorisations
                    self.stats["backward_euler_steps"] += 1
                x, v, a, converged = res.x, res.v, res.a, res.converged
            if contact is not None and np.isfinite(x).all():
                on_ground, on_colliders = contact.filter_response(x, v, a)
                self.stats["ground_contacts"] += on_ground
                self.stats["collisions_resolved"] += on_colliders
                self.stats["contacts_in_solve"] += on_ground + on_colliders
        if not (np.isfinite(x).all() and np.isfinite(v).all()):
            raise ShellSimulationError(
                f"the shell simulation became unstable at t = {t1:.4g} s (NaN or infinite positions); "
                + ("the explicit integrator needs a smaller step: use more substeps or NEWMARK"
                   if self.integrator == "EXPLICIT" else "try more substeps, more damping or a stiffer membrane"))
        # contact by projection: every contact with the explicit integrator; with an implicit one only the
        # rare vertex that still ends inside the clearance (counted in stats['contact_fallbacks'])
        movable = self.free
        projected = (self.solver is None and self.linear_stepper is None) or not self.implicit_contact
        # the fallback only catches vertices behind the collider surface itself (the penalty of the next
        # step pushes one that merely ended inside the clearance back out, without an energy kick)
        # (the linearly implicit step has no penalty to do that: its fallback keeps the clearance)
        keep_clearance = projected or self.linear_stepper is not None or self._last_linear_step == self.stats["steps"]
        gap = self.collision_thickness * (1.0 if projected else 1.0 - 1e-6) if keep_clearance else 0.0
        if self.ground_height is not None:
            c = ground_contacts(x, movable, self.ground_height, gap, self.friction)
            k = apply_contact_response(x0, x, v, a, c, h)
            self.stats["ground_contacts" if projected else "contact_fallbacks"] += k
        if colliders is not None:
            c = colliders.contacts(x0, x, movable, gap if keep_clearance else -float(colliders.thickness.min()), h,
                                   self.friction)
            k = apply_contact_response(x0, x, v, a, c, h)
            self.stats["collisions_resolved" if projected else "contact_fallbacks"] += k
        if self.self_collision is not None:
            self.stats["self_collisions_resolved"] += self.self_collision.resolve(x0, x, v)
        # plasticity
        if self.plastic_yield_angle is not None and self.plastic_rate > 0:
            theta = np.asarray(self.bending.hinge_angles(x), float)
            bar = np.array(self.bending.rest_angles, float)
            diff = theta - bar
            excess = diff - np.clip(diff, -self.plastic_yield_angle, self.plastic_yield_angle)
            moving = excess != 0
            if moving.any():
                bar = bar + min(1.0, self.plastic_rate * h) * excess
                self.bending.set_rest_angles(bar)
                self.stats["plastic_hinges"] += int(moving.sum())
        if not (np.isfinite(x).all() and np.isfinite(v).all() and np.isfinite(a).all()):
            raise ShellSimulationError(f"the shell simulation became unstable at t = {t1:.4g} s (NaN in the state)")
        self.x, self.v, self.a = x, v, a
        self.time = t1
        st = self.stats
        st["steps"] += 1
        st["newton_iterations"] += iterations
        st["max_newton_iterations"] = max(st["max_newton_iterations"], iterations)
        st["jacobian_refactorisations"] += refac
        st["unconverged_steps"] += int(not converged)

    def step(self) -> np.ndarray:
        """Advance one frame (``substeps`` inner steps of ``frame_dt / substeps``); returns ``x`` ``(n, 3)``.

        Raises :class:`ShellSimulationError` (state kept at the last good step) if it blows up."""
        limited_before = self.stats["strain_limited_edges"]
        for _ in range(self.substeps):
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                self._substep()
        st = self.stats
        limited = st["strain_limited_edges"] - limited_before
        if limited > st["peak_frame_strain_limited_edges"]:
            st["peak_frame_strain_limited_edges"], st["peak_strain_limited_frame"] = limited, st["frames"]
        st["frames"] += 1
        return self.x.copy()

    def iter_frames(self, n_frames: int):
        """Yield the positions ``(n, 3)`` after each of the next ``n_frames`` frames."""
        for _ in range(int(n_frames)):
            yield self.step()

    # --- diagnostics -----------------------------------------------------------------------------
    def kinetic_energy(self) -> float:
        """``½ Σ m_i |v_i|²`` J."""
        return 0.5 * float(np.sum(self.masses[:, None] * self.v ** 2))

    def potential_energy(self) -> float:
        """Elastic energy ``E(x)`` minus the work of gravity, ``E − Σ m_i g·x_i`` J."""
        return float(self.energy.energy(self.x)) - float(np.sum(self.masses[:, None] * self.gravity * self.x))

    def linear_momentum(self) -> np.ndarray:
        """``Σ m_i v_i`` ``(3,)`` kg·m/s."""
        return (self.masses[:, None] * self.v).sum(axis=0)

    def angular_momentum(self, origin=(0.0, 0.0, 0.0)) -> np.ndarray:
        """``Σ m_i (x_i − o) × v_i`` ``(3,)`` kg·m²/s."""
        return (self.masses[:, None] * np.cross(self.x - np.asarray(origin, float), self.v)).sum(axis=0)
