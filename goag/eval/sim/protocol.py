"""The physics success test's protocol: every constant that decides whether a grasp holds.

``goag-mj-v1`` is a MuJoCo port of the authors' Isaac Gym test (paper, "Evaluation Metrics").
Its numbers are ours, not the paper's: name the protocol and print :meth:`PhysicsProtocol.describe`
next to every success rate. How the constants were chosen, and what each variant changes, is
measured in docs/results/protocols.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

AXIS_DIRECTIONS: tuple[tuple[float, float, float], ...] = (
    (1.0, 0.0, 0.0),
    (0.0, 1.0, 0.0),
    (0.0, 0.0, 1.0),
    (-1.0, 0.0, 0.0),
    (0.0, -1.0, 0.0),
    (0.0, 0.0, -1.0),
)
"""+x, +y, +z, −x, −y, −z: the order in which the disturbing forces are applied."""

DIRECTION_LABELS: tuple[str, ...] = ("+x", "+y", "+z", "-x", "-y", "-z")
"""Labels of :data:`AXIS_DIRECTIONS`, for reports."""


@dataclass(frozen=True)
class PhysicsProtocol:
    """Constants of the MuJoCo grasp success test (defaults: protocol ``goag-mj-v1``).

    The test, per grasp: the palm is welded at the grasp pose, every optimised joint is held by a
    stiff position servo at Q*, coupled joints follow their leader through equality constraints;
    the object is a free rigid body (its convex decomposition) with no gravity. The state starts
    exactly at the planned grasp (hand at Q*, object at its pose) and settles for
    ``settle_time``; the object's settled pose is the reference. Then a force of
    ``force_per_mass`` × mass is applied at the object's centre of mass for ``force_time`` in
    each of :data:`AXIS_DIRECTIONS` in turn (world axes = the object frame at the start). The
    grasp succeeds iff the object's centre of mass stays within ``max_displacement`` of its
    settled position during the whole force phase (and, where ``max_rotation`` is finite, the
    object turns no more than that from its settled orientation), and the simulator raised no error.
    It succeeds strictly iff it succeeds and the initial hand–object penetration is at most
    ``strict_penetration``.

    Changing a field makes a different protocol: give it a new ``name``.
    """

    name: str = "goag-mj-v1"
    """Identifier printed next to every number measured under this protocol."""

    # Object -------------------------------------------------------------------------------
    density: float = 500.0
    """Object density [kg/m³]; mass = density × volume of the object mesh (of its convex hull
    when the mesh is not watertight)."""
    friction: float = 3.0
    """Sliding friction coefficient of every hand and object geom (MuJoCo takes the pair's
    maximum, so the contact coefficient is this value)."""
    torsional_friction: float = 0.005
    """Torsional friction coefficient [m] (condim 4): a contact resists spinning about its normal
    with a torque up to this × the normal force, like a ~5 mm contact patch. PhysX, which the
    original Isaac Gym test uses, resolves a face contact with a patch of several points, which
    resists such spinning; a single MuJoCo contact point would not."""
    condim: int = 4
    """Contact dimensionality: 4 = normal + 2 tangential + torsional friction. 6 (rolling
    friction) is left out: it resists a ball rolling between fingertips, which real pads and the
    Isaac Gym original do not, and costs solver time."""

    # Test schedule ------------------------------------------------------------------------
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """World gravity [m/s²]: zero, as in the original test."""
    settle_time: float = 2.0
    """Time the grasp settles under the servos before any force is applied [s]."""
    force_per_mass: float = 0.5
    """Disturbing force divided by the object's mass [N/kg]: force = 0.5 × mass [N]."""
    force_time: float = 1.0
    """Time each force direction is applied [s]."""
    directions: tuple[tuple[float, float, float], ...] = AXIS_DIRECTIONS
    """Unit force directions in the world frame (= the object frame at t = 0), applied in order."""
    reset_between_directions: bool = False
    """False: the directions are applied one after the other without reset (the paper's
    "sequential external forces"), so displacements accumulate and success means the cumulative
    displacement from the settled pose stays small over all six seconds. True would restore the
    settled state before each direction (GenDexGrasp's per-direction variant; name it otherwise)."""
    max_displacement: float = 0.02
    """Success threshold on the distance of the object's centre of mass from its settled
    position, checked every ``check_interval`` during the force phase [m]."""
    max_rotation: float = math.inf
    """Success threshold on the angle of the object's rotation away from its settled orientation
    during the force phase [rad]; infinite (no limit) in ``goag-mj-v1`` and ``goag-mj-close``, 15° in
    ``goag-mj-real``. The rotation is measured and reported under every protocol."""
    strict_penetration: float = 0.005
    """A grasp whose initial hand–object penetration exceeds this fails the strict test [m]."""
    check_interval: float = 0.02
    """Period at which the displacement is sampled (and a failure can stop the run early) [s].
    The Isaac Gym original samples once, at the end of each direction; sampling throughout is
    stricter only for an object that drifts more than 2 cm and comes back."""

    quiescent_speed: float = 0.0
    """Shortcut, 0 (off) in ``goag-mj-v1``: a phase (settling, or one force direction) ends early
    once the scene has been at rest for ``quiescent_time``, i.e. at every displacement sample the
    object's linear speed is below this [m/s], its angular speed and every revolute hand joint's
    below ``quiescent_speed`` / 0.01 m [rad/s] (a point 1 cm out moving that fast) and every
    prismatic joint's below it [m/s]. A scene at rest under a constant force is in equilibrium and
    stays there, so the rest of the phase would only repeat the same state: at 0.1 mm/s the object
    could creep at most 0.1 mm over a skipped second, against the 2 cm threshold. A scene can rest
    for a moment and then slip, so this is an approximation: see ``GOAG_MJ_V1_REST``."""
    quiescent_time: float = 0.1
    """How long the scene must stay at rest before the shortcut ends a phase [s]; a force phase
    also always runs at least this long before it may end."""

    # Hand servos --------------------------------------------------------------------------
    kp_revolute: float = 5.0
    """Stiffness of a revolute joint's position servo [N·m/rad] (0.1 rad of squeeze: 0.5 N·m,
    about 10 N at a 5 cm fingertip; unbounded effort, like Isaac Gym's position drives)."""
    kp_prismatic: float = 500.0
    """Stiffness of a prismatic joint's position servo [N/m] (1 cm of squeeze: 5 N)."""
    damping_revolute: float = 0.1
    """Viscous damping of every revolute hand joint [N·m·s/rad]; critically damps a finger of
    a few grams."""
    damping_prismatic: float = 10.0
    """Viscous damping of every prismatic hand joint [N·s/m]."""
    armature: float = 0.001
    """Rotor inertia added to every hand joint [kg·m²] or [kg]: keeps light links stable under
    stiff servos at this timestep."""
    link_density: float = 1000.0
    """Density of the hand links [kg/m³]; only their inertia matters (the palm is welded)."""

    # Solver -------------------------------------------------------------------------------
    timestep: float = 0.002
    """Integration step [s]. The verdicts depend on how stiff the contacts are, and MuJoCo's
    stiffest contact time constant is 2 timesteps: with longer steps contacts stay soft and
    squeezing grasps pass more often (the object sinks into the fingers instead of being pushed
    out). 2 ms with ``contact_solref`` 4 ms agrees with finer steps (docs/results/protocols.md).
    (The Isaac Gym original steps PhysX at 10 ms with 2 substeps.)"""
    integrator: str = "implicitfast"
    """MuJoCo integrator; implicit in joint damping, so the stiff, damped servos stay stable."""
    solver: str = "Newton"
    """Constraint solver."""
    iterations: int = 20
    """Maximum Newton iterations per step (it usually stops after 2–4, at ``tolerance``)."""
    ls_iterations: int = 10
    """Maximum line-search iterations per Newton iteration."""
    tolerance: float = 1e-8
    """Solver stopping tolerance."""
    cone: str = "elliptic"
    """Friction cone: elliptic (exact Coulomb cone) rather than the pyramidal approximation."""
    impratio: float = 10.0
    """Friction-to-normal impedance ratio; > 1 makes friction stiffer than the normal direction,
    which MuJoCo recommends against slip in grasping."""
    contact_solref: tuple[float, float] = (0.004, 1.0)
    """Contact time constant [s] and damping ratio: as stiff as MuJoCo allows (2 timesteps),
    critically damped, closest to PhysX's rigid contacts."""
    contact_solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.001, 0.5, 2.0)
    """Contact impedance: it rises from 0.95 to 0.99 over the first 1 mm of penetration."""
    equality_solref: tuple[float, float] = (0.004, 1.0)
    """Time constant and damping ratio of the coupled-joint (mimic) equality constraints."""
    margin: float = 0.0
    """Contact margin [m]: contacts are generated, and push, from zero distance."""
    multiccd: bool = True
    """Several contact points per convex–convex pair (a face contact gets a patch, not one
    point), closer to PhysX's patch contacts."""

    # Grasp execution ------------------------------------------------------------------------
    close_outer: float = 0.0
    """Closing controller, 0 (off) in ``goag-mj-v1``. When > 0, every joint that moves its finger
    towards the object (per grasp, :func:`goag.eval.sim.controller.closing_signs`) starts at
    ``outer = Q* + close_outer · (opening limit − Q*)``, the hand opened a little, and its servo aims at
    ``inner = Q* + close_inner · (closing limit − Q*)``, past the planned pose, so the finger presses on
    whatever it meets first; the closing limit is the one on the object's side. Joints that the rule
    holds (twists, revolute joints that turn several fingers at once), continuous joints and coupled
    followers stay at Q* (followers follow their leader). The settling phase is then the grasp phase:
    the hand closes while the object is free. This is how DRO-Grasp's evaluation executes a grasp
    (0.25 and 0.15)."""
    close_inner: float = 0.0
    """How far past Q* the closing servo aims, as a share of the way to the closing limit."""
    close_type_only: bool = False
    """Off in ``goag-mj-close`` and ``goag-mj-real``: the closing controller closes every joint
    the rule closes, which wraps the whole hand around the object whatever grasp was planned. On
    (``goag-mj-close-type``, ``goag-mj-real-type``, :meth:`type_closing`), it closes only those of
    them that the grasp's type closes (`goag.hand.taxonomy.Taxonomy.closing_joints`, handed per
    grasp to :meth:`goag.eval.sim.physics.GraspSimulator.simulate` as ``closing_joints``); the
    others are held at Q* like the twists, so that a pinch is tested as the pinch it was planned
    as. A grasp given no joints (planned without a type) closes every joint, as under the base
    protocol. Needs a closing controller."""

    hand_self_collision: bool = True
    """Whether hand links collide with each other (pairs other than parent/child and those
    already touching at the reference poses, which never do). False skips every hand–hand pair:
    with a one-box object those pairs are about half of a step's collision work."""

    # Object collision geometry ------------------------------------------------------------
    coacd_threshold: float = 0.05
    """CoACD concavity threshold of the object's convex decomposition."""
    coacd_max_parts: int = 16
    """Maximum number of convex parts kept by CoACD (more parts: slower contacts)."""
    coacd_timeout: float = 600.0
    """Seconds CoACD may take before the object falls back to its convex hull [s]. A compute
    budget, not a physical constant: CoACD takes about two minutes on a scanned mug with holes on
    one core of a 2-core machine, and a fallback makes the mug a solid cylinder."""

    def __post_init__(self) -> None:
        if self.close_type_only and not self.closes:
            raise ValueError(
                f"protocol {self.name}: close_type_only needs a closing controller (close_outer > 0)"
            )

    @property
    def settle_steps(self) -> int:
        """Number of integration steps of the settling phase."""
        return round(self.settle_time / self.timestep)

    @property
    def force_steps(self) -> int:
        """Number of integration steps of one force direction."""
        return round(self.force_time / self.timestep)

    @property
    def check_steps(self) -> int:
        """Integration steps between two displacement samples."""
        return max(1, round(self.check_interval / self.timestep))

    @property
    def quiescent_checks(self) -> int:
        """Consecutive displacement samples at rest that end a phase early (0: never)."""
        if self.quiescent_speed <= 0:
            return 0
        return max(1, round(self.quiescent_time / (self.check_steps * self.timestep)))

    @property
    def closes(self) -> bool:
        """Whether the hand closes on the object (a closing controller) instead of holding Q*."""
        return self.close_outer > 0 or self.close_inner > 0

    def replace(self, **changes: object) -> PhysicsProtocol:
        """A copy with some fields changed (give it a new ``name``)."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    def type_closing(self) -> PhysicsProtocol:
        """This closing protocol with only each grasp's type's joints closing (``close_type_only``),
        named ``<name>-type``: the success of a grasp type with its own fingers, beside the
        whole-hand wrap of this protocol."""
        if not self.closes:
            raise ValueError(f"protocol {self.name} does not close the hand: it has no type closing")
        if self.close_type_only:
            return self
        return self.replace(name=f"{self.name}-type", close_type_only=True)

    def describe(self) -> str:
        """One paragraph naming the protocol and its constants, for reports."""
        dirs = ", ".join(
            DIRECTION_LABELS[AXIS_DIRECTIONS.index(d)] if d in AXIS_DIRECTIONS else str(d)
            for d in self.directions
        )
        order = (
            "reset to the settled state before each"
            if self.reset_between_directions
            else "sequential, no reset"
        )
        return (
            f"{self.name} (MuJoCo): zero gravity, palm welded at the grasp pose, joints held by position "
            f"servos at Q* (kp {self.kp_revolute:g} N·m/rad, {self.kp_prismatic:g} N/m), coupled joints by "
            f"equality constraints; object free, density {self.density:g} kg/m³, CoACD convex decomposition "
            f"(threshold {self.coacd_threshold:g}, ≤ {self.coacd_max_parts} parts), friction {self.friction:g} "
            f"(torsional {self.torsional_friction:g} m, condim {self.condim}). Settle {self.settle_time:g} s, "
            f"then a force of {self.force_per_mass:g} × mass N for {self.force_time:g} s along {dirs} "
            f"({order}). Success: centre-of-mass displacement from the settled pose ≤ "
            f"{self.max_displacement * 100:g} cm"
            + (
                f" and rotation from the settled orientation ≤ {math.degrees(self.max_rotation):g}°"
                if math.isfinite(self.max_rotation)
                else ""
            )
            + " throughout, no simulator error; strict: also initial penetration ≤ "
            f"{self.strict_penetration * 1000:g} mm. Timestep {self.timestep * 1000:g} ms, {self.integrator}, "
            f"{self.solver} ({self.cone} cone, impratio {self.impratio:g})."
            + (
                f" A phase ends early once the scene has rested (object < {self.quiescent_speed:g} m/s) "
                f"for {self.quiescent_time:g} s."
                if self.quiescent_speed > 0
                else ""
            )
            + (
                f" Grasp execution: each joint that moves its finger towards the object's centre (per "
                f"grasp, from the kinematics) starts at Q* + {self.close_outer:g} (opening limit − Q*) and "
                f"is servoed to Q* + {self.close_inner:g} (closing limit − Q*) during the "
                f"{self.settle_time:g} s grasp phase; twists and joints that turn several fingers at "
                "once stay at Q*."
                + (
                    " Only the joints that the grasp's type closes close (the fingers that move its "
                    "admitted links); the others stay at Q*."
                    if self.close_type_only
                    else ""
                )
                if self.closes
                else ""
            )
            + " Numbers are ours, not the paper's Isaac Gym ones."
        )


GOAG_MJ_V1 = PhysicsProtocol()
"""The reference protocol, ``goag-mj-v1``: every phase runs its full length."""

GOAG_MJ_V1_REST = PhysicsProtocol(name="goag-mj-v1-rest", quiescent_speed=1e-4)
"""``goag-mj-v1`` with the at-rest shortcut (``quiescent_speed`` 0.1 mm/s for 0.1 s): same scene,
forces and threshold; a phase stops once nothing moves. Not quite the same test: a scene can rest
for a moment and then slip (its agreement with ``goag-mj-v1`` and its speed are in
docs/results/protocols.md). Use it for quick comparisons and report numbers under its name."""

GOAG_MJ_V1_NOSELF = PhysicsProtocol(name="goag-mj-v1-noself", hand_self_collision=False)
"""``goag-mj-v1`` without hand–hand collisions. The planner keeps links apart only through its
coarse self-penetration energy (link box centres), so a planned hand can overlap itself by a
fraction of a millimetre in MuJoCo's geometry (the Allegro palm and thumb, typically), which
can kick a finger into the object at t = 0. It is not what fails most grasps
(docs/results/protocols.md)."""

GOAG_MJ_CLOSE = PhysicsProtocol(name="goag-mj-close", close_outer=0.25, close_inner=0.15)
"""``goag-mj-v1``'s scene, forces and threshold with the hand closing on the object as grasps are
executed (DRO-Grasp's evaluation controller, ``utils/controller.py``): per grasp, each joint whose
link the rule of :func:`goag.eval.sim.controller.closing_signs` moves towards the object's centre
starts 25 % of the way from Q* to its opening limit and is servoed 15 % of the way from Q* to its
closing limit during the 2 s grasp phase; the settled pose is taken at its end, then the six
pushes. The strict rate still judges the planned penetration at Q*, not at the opened start. Before
session 15 the signs were one fixed sign per joint from ``gripper.toml``'s ``[closing]`` and every
spread joint was held (docs/results/protocols_session15.md)."""

GOAG_MJ_REAL = GOAG_MJ_CLOSE.replace(
    name="goag-mj-real", friction=0.6, torsional_friction=0.001, max_rotation=math.radians(15.0)
)
"""``goag-mj-close`` at a realistic friction: sliding friction 0.6 (rubber-like pads on a dry
object, instead of 3) and torsional friction scaled with it (0.001 m: the same ~5 mm contact patch
as ``goag-mj-v1``'s 0.005 m at friction 3), and success also needs the object to turn no more than
15° from its settled orientation during the pushes (besides moving ≤ 2 cm). A grasp that holds
only by friction 3, or lets the object swivel in place, fails here. Not comparable with the
anchors' numbers (they use friction 3); read it as the harder test beside them."""

GOAG_MJ_CLOSE_TYPE = GOAG_MJ_CLOSE.type_closing()
"""``goag-mj-close`` closing only the fingers of each grasp's type (``close_type_only``): the joints
that move a link the type admits close as under ``goag-mj-close``, the others stay at Q*. The
success of a grasp type with its own fingers, reported beside the whole-hand wrap."""

GOAG_MJ_REAL_TYPE = GOAG_MJ_REAL.type_closing()
"""``goag-mj-real`` closing only the fingers of each grasp's type, as ``goag-mj-close-type``."""

PROTOCOLS: dict[str, PhysicsProtocol] = {
    p.name: p
    for p in (
        GOAG_MJ_V1,
        GOAG_MJ_CLOSE,
        GOAG_MJ_REAL,
        GOAG_MJ_V1_REST,
        GOAG_MJ_V1_NOSELF,
        GOAG_MJ_CLOSE_TYPE,
        GOAG_MJ_REAL_TYPE,
    )
}
"""Every named protocol, by name."""
