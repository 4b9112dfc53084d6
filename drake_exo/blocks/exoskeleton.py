"""The exoskeleton block of Fig. 2: a continuous MultibodyPlant of the arm and its wearer.

The model file (``models/exoskeleton.urdf``) holds the exoskeleton; the subject's upper arm,
forearm and hand are welded to its links as extra rigid bodies, so M(q), C(q, q̇)q̇ and G(q)
of (1) include the human-exoskeleton couple. Joint damping in the model file is M_v(q̇).

A continuous MultibodyPlant ignores the model's joint position limits, which are the
exoskeleton's mechanical stops: ``JointStops`` models them as a stiff one-sided
spring-damper acting as generalized force (``stop_torque``), zero inside the range.
"""


import dataclasses
from pathlib import Path

import numpy as np
from pydrake.geometry import Capsule, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.symbolic import MakeVectorVariable, if_then_else
from pydrake.symbolic import max as symbolic_max
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import SymbolicVectorSystem

from drake_exo.config_io import (
    MAX_CONFIG_BYTES,
    ConfigError,
    check_input_file,
    check_nonnegative,
    check_positive,
    load_typed,
)
from drake_exo.laws.kinematics import ArmKinematics
from drake_exo.resources import MODELS_DIR, resolve_path

__all__ = [
    "HANDLE_BODY",
    "JOINTS",
    "LINKS",
    "STOP_DAMPING",
    "STOP_STIFFNESS",
    "AddExoskeletonPlant",
    "ArmGeometry",
    "ArmSegment",
    "ExoskeletonPlant",
    "JointStops",
    "PlantModel",
    "SegmentFractions",
    "Subject",
    "SubjectConfig",
    "arm_geometry",
    "load_subject",
    "stop_torque",
    "stop_torque_expressions",
]

#: Joint names in generalized-coordinate order (shoulder flexion, elbow flexion).
JOINTS = ("shoulder", "elbow")
#: Link names: the upper arm moves with the shoulder, the forearm with the elbow.
LINKS = ("upper_arm", "forearm")
#: The body of the handle frame, where the force sensor measures F_h.
HANDLE_BODY = "handle"


@dataclasses.dataclass
class SubjectConfig:
    """Scenario section ``subject``: who wears the exoskeleton."""

    #: A key of ``subjects_file`` (Table I: subject1, subject2, subject3).
    name: str = "subject1"
    #: Overrides the body mass of ``subjects_file`` [kg] (a custom subject); None keeps it.
    body_mass: float | None = None
    #: Multiplies the subject's body mass (e.g. 1.3 for "30 % heavier"; Monte Carlo).
    mass_scale: float = 1.0
    #: The exoskeleton model file (URDF or SDFormat).
    model: str = "package://drake_exo/exoskeleton.urdf"
    subjects_file: str = "package://drake_exo/subjects.yaml"
    anthropometry_file: str = "package://drake_exo/anthropometry.yaml"

    def validate(self, source: str) -> "ArmGeometry":
        """Checks the files exist, the model parses into a 2-link arm with a handle, the
        subject is known and the masses are positive; returns the model's geometry (for the
        scenario's cross-section checks)."""
        for field in ("model", "subjects_file", "anthropometry_file"):
            check_input_file(resolve_path(getattr(self, field)), source, f"subject.{field}",
                             MAX_CONFIG_BYTES if field != "model" else None)
        plant = MultibodyPlant(time_step=0.0)
        model_path = resolve_path(self.model)
        try:
            _parse_model(plant, model_path)
            lengths = _link_lengths(plant)
        except (RuntimeError, ValueError, StopIteration) as e:  # Drake words what is wrong
            reason = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise ConfigError(source, "subject.model",
                              f"{model_path} is not a usable exoskeleton model (URDF or "
                              f"SDFormat with a 'base' link, joints {', '.join(JOINTS)} and "
                              f"a '{HANDLE_BODY}' body): {reason}") from None
        load_subject(self, lengths, source)
        plant.Finalize()
        return arm_geometry(plant)


@dataclasses.dataclass
class Subject:
    """One entry of ``subjects.yaml``."""

    age: int = 0
    sex: str = ""
    body_mass: float = 0.0  # [kg]


@dataclasses.dataclass
class SegmentFractions:
    """One entry of ``anthropometry.yaml`` (fractions of body mass and link length)."""

    link: str = ""
    mass_fraction: float = 0.0
    com_fraction: float = 0.0
    gyration_fraction: float = 0.0


@dataclasses.dataclass(frozen=True)
class ArmSegment:
    """A human segment strapped to an exoskeleton link: mass [kg], centre of mass distance
    from the link's proximal joint along the link [m], radius of gyration about it [m]."""

    name: str
    link: str
    mass: float
    com_distance: float
    radius_of_gyration: float


def load_subject(config: SubjectConfig, link_lengths: dict[str, float],
                 source: str = "<scenario>") -> list[ArmSegment]:
    """The human segments of ``config``'s subject, sized for the given link lengths [m].

    Raises:
        ConfigError: naming ``source`` (the scenario) or the data file, the field and the
            reason (unknown subject, a non-positive mass, an unknown link).
    """
    check_positive(source, "subject.mass_scale", config.mass_scale)
    subjects_path = resolve_path(config.subjects_file)
    subjects = load_typed(dict[str, Subject], filename=subjects_path)
    if config.name not in subjects:
        raise ConfigError(source, "subject.name",
                          f"unknown subject '{config.name}' (known in {subjects_path}: "
                          f"{', '.join(sorted(subjects))})")
    subject = subjects[config.name]
    check_positive(str(subjects_path), f"{config.name}.body_mass", subject.body_mass)
    body_mass = subject.body_mass
    if config.body_mass is not None:
        check_positive(source, "subject.body_mass", config.body_mass)
        body_mass = config.body_mass
    fractions_path = resolve_path(config.anthropometry_file)
    fractions = load_typed(dict[str, SegmentFractions], filename=fractions_path)
    segments = []
    for name, f in fractions.items():
        where = str(fractions_path)
        if f.link not in link_lengths:
            raise ConfigError(where, f"{name}.link",
                              f"unknown link '{f.link}' (known: {', '.join(link_lengths)})")
        check_positive(where, f"{name}.mass_fraction", f.mass_fraction)
        for field in ("com_fraction", "gyration_fraction"):
            check_nonnegative(where, f"{name}.{field}", getattr(f, field))
        length = link_lengths[f.link]
        segments.append(ArmSegment(
            name=name, link=f.link,
            mass=f.mass_fraction * body_mass * config.mass_scale,
            com_distance=f.com_fraction * length,
            radius_of_gyration=f.gyration_fraction * length))
    return segments


@dataclasses.dataclass(frozen=True)
class ArmGeometry:
    """Kinematic parameters read from the built plant (the one source of truth).

    ``lengths`` are shoulder-elbow and elbow-handle [m]; the plane of motion is world
    x (forward) and world z (up); angles are zero with the arm hanging down.
    """

    lengths: tuple[float, float]
    position_lower: np.ndarray
    position_upper: np.ndarray
    damping: np.ndarray
    effort_limits: np.ndarray


@dataclasses.dataclass
class ExoskeletonPlant:
    """What ``AddExoskeletonPlant`` returns: the plant and the facts later blocks need."""

    plant: MultibodyPlant
    geometry: ArmGeometry
    segments: list[ArmSegment]


def _link_lengths(plant: MultibodyPlant) -> dict[str, float]:
    elbow = plant.GetJointByName(JOINTS[1])
    handle = plant.GetBodyByName(HANDLE_BODY)
    l1 = -elbow.frame_on_parent().GetFixedPoseInBodyFrame().translation()[2]
    weld = next(j for j in (plant.get_joint(i) for i in plant.GetJointIndices())
                if j.child_body().index() == handle.index())
    l2 = -weld.frame_on_parent().GetFixedPoseInBodyFrame().translation()[2]
    return {LINKS[0]: float(l1), LINKS[1]: float(l2)}


def arm_geometry(plant: MultibodyPlant) -> ArmGeometry:
    """Link lengths, joint limits, damping and effort limits of a parsed exoskeleton plant."""
    lengths = _link_lengths(plant)
    joints = [plant.GetJointByName(n) for n in JOINTS]
    actuators = [plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices()]
    effort = np.zeros(len(JOINTS))
    for a in actuators:
        effort[JOINTS.index(a.joint().name())] = a.effort_limit()
    return ArmGeometry(
        lengths=(lengths[LINKS[0]], lengths[LINKS[1]]),
        position_lower=np.array([j.position_lower_limits()[0] for j in joints]),
        position_upper=np.array([j.position_upper_limits()[0] for j in joints]),
        damping=np.array([j.default_damping() for j in joints]),
        effort_limits=effort,
    )


#: Density [kg/m³] that sizes the subject's visual shapes (water, about that of a limb).
_VISUAL_DENSITY = 1000.0
#: Colour of the subject's segments (skin, translucent so the exoskeleton shows through).
_SKIN = np.array([0.93, 0.75, 0.62, 0.45])


def _add_segment(plant: MultibodyPlant, model, segment: ArmSegment,
                 link_length: float) -> None:
    """Welds a human segment to its link: its centre of mass on the link axis (-z).

    Visual only (no collision, no effect on the dynamics): a segment whose centre of mass
    lies inside the link is a capsule along the whole link, a segment at its end (the hand
    on the handle) a sphere at its centre of mass, each sized from the segment's mass at
    ``_VISUAL_DENSITY`` (so a heavier subject looks thicker).
    """
    k = segment.radius_of_gyration
    # A slender segment: radius of gyration k about the two axes normal to the link.
    unit = UnitInertia(k**2, k**2, 1e-3 * k**2 + 1e-9)
    inertia = SpatialInertia(segment.mass, np.zeros(3), unit)
    body = plant.AddRigidBody(f"human_{segment.name}", model, inertia)
    X_link_body = RigidTransform([0.0, 0.0, -segment.com_distance])
    plant.WeldFrames(plant.GetFrameByName(segment.link), body.body_frame(), X_link_body)
    if segment.com_distance < link_length - 1e-9:
        radius = np.sqrt(segment.mass / (_VISUAL_DENSITY * np.pi * link_length))
        # Capsule centred on the link's midpoint, in the segment body's frame.
        X_body_shape = RigidTransform([0.0, 0.0, segment.com_distance - 0.5 * link_length])
        shape = Capsule(radius, link_length)
    else:
        radius = (3.0 * segment.mass / (4.0 * np.pi * _VISUAL_DENSITY)) ** (1.0 / 3.0)
        X_body_shape, shape = RigidTransform(), Sphere(radius)
    plant.RegisterVisualGeometry(body, X_body_shape, shape, f"human_{segment.name}_visual",
                                 _SKIN)


def _parse_model(plant: MultibodyPlant, model_path: Path):
    """Adds the exoskeleton model file to ``plant``, its ``base`` welded to the world;
    returns the model instance."""
    parser = Parser(plant)
    parser.package_map().Add("drake_exo", str(MODELS_DIR))
    (model,) = parser.AddModels(str(model_path))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"))
    return model


def AddExoskeletonPlant(builder: DiagramBuilder, subject: SubjectConfig) -> ExoskeletonPlant:
    """Adds the continuous (time_step = 0) exoskeleton-plus-subject plant of a validated
    ``subject`` section to ``builder``.

    Its ports to connect: ``actuation`` (τ), ``applied_generalized_force`` (−f_dis of (1))
    and ``applied_spatial_force`` (F_h at the handle).
    """
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
    model = _parse_model(plant, resolve_path(subject.model))
    lengths = _link_lengths(plant)
    segments = load_subject(subject, lengths)
    for segment in segments:
        _add_segment(plant, model, segment, lengths[segment.link])
    plant.Finalize()
    return ExoskeletonPlant(plant=plant, geometry=arm_geometry(plant), segments=segments)


class PlantModel:
    """M(q), C(q, q̇) (Christoffel form), C(q, q̇)q̇ and G = M_g + M_v of (1) evaluated on a
    built exoskeleton plant (one scratch context of its own): the nominal subject for the
    controller's prior fit, the simulated subject (ground truth, with ``mass_scale``) for
    verification. Units: kg·m², N·m·s, N·m."""

    def __init__(self, exo: ExoskeletonPlant):
        self.exo, self.plant = exo, exo.plant
        self.context = self.plant.CreateDefaultContext()
        self.damping = np.asarray(exo.geometry.damping, dtype=float)
        self.kinematics = ArmKinematics(*exo.geometry.lengths)

    @classmethod
    def of_subject(cls, subject: SubjectConfig) -> "PlantModel":
        """The model of ``subject``'s plant, built on its own."""
        return cls(AddExoskeletonPlant(DiagramBuilder(), subject))

    def _set(self, q, qd=None) -> None:
        self.plant.SetPositions(self.context, q)
        self.plant.SetVelocities(self.context, np.zeros(len(JOINTS)) if qd is None else qd)

    def mass(self, q: np.ndarray) -> np.ndarray:
        """M(q) (n × n)."""
        self._set(q)
        return self.plant.CalcMassMatrix(self.context)

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray, h: float = 1e-6) -> np.ndarray:
        """C(q, q̇) with Ṁ − 2C skew (Property 1): C_ij = Σ_k c_ijk q̇_k,
        c_ijk = ½(∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i), ∂M/∂q by central differences."""
        dM = np.array([(self.mass(q + h * e) - self.mass(q - h * e)) / (2 * h)
                       for e in np.eye(len(JOINTS))])  # dM[k] = ∂M/∂q_k
        c = 0.5 * (np.einsum("kij->ijk", dM) + np.einsum("jik->ijk", dM) - dM)
        return c @ qd

    def bias(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, q̇) q̇ from Drake's CalcBiasTerm."""
        self._set(q, qd)
        return self.plant.CalcBiasTerm(self.context)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """M_g(q) = −τ_g(q), the gravity term of (1) without the damping."""
        self._set(q)
        return -self.plant.CalcGravityGeneralizedForces(self.context)

    def gravity_damping(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """G = M_g(q) + M_v(q̇) = −τ_g(q) + diag(damping) q̇ (1), (29)."""
        return self.gravity(q) + self.damping * qd


#: Stiffness k of the mechanical stops [N·m/rad]: the largest effort limit (60 N·m) pushes
#: 0.012 rad past a stop, gravity on the elbow (≈ 3 N·m) 0.6 mrad. With λmin(M) ≈ 0.04 kg·m²
#: the contact mode is ≈ √(k/λmin(M)) ≈ 340 rad/s: runge_kutta3 needs steps of a few ms
#: only while a stop is touched (no force, so no stiffness, inside the range).
STOP_STIFFNESS = 5000.0
#: Hunt–Crossley damping c [s/rad] of the stops: τ = −k δ (1 + c δ̇) (δ the penetration),
#: continuous at contact (no force jump) and dissipative on impact.
STOP_DAMPING = 1.0


def stop_torque(q: np.ndarray, qdot: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                k: float = STOP_STIFFNESS, c: float = STOP_DAMPING) -> np.ndarray:
    """Generalized force of the mechanical stops [N·m]: for a penetration δ = q − q_upper > 0
    (or q_lower − q > 0), τ = ∓max(0, k δ (1 + c δ̇)); exactly 0 inside [lower, upper]."""
    out = np.zeros_like(np.asarray(q, dtype=float))
    above, below = q - upper, lower - q
    hi, lo = above > 0, below > 0
    out[hi] = -np.maximum(0.0, k * above[hi] * (1.0 + c * qdot[hi]))
    out[lo] = np.maximum(0.0, k * below[lo] * (1.0 - c * qdot[lo]))
    return out


def stop_torque_expressions(x, lower: np.ndarray, upper: np.ndarray,
                            k: float = STOP_STIFFNESS, c: float = STOP_DAMPING) -> list:
    """``stop_torque`` as symbolic expressions of x = [q; q̇] (a vector of Variables)."""
    n = len(lower)
    zero = 0.0 * x[0]
    out = []
    for i in range(n):
        q, qdot = x[i], x[n + i]
        above, below = q - upper[i], lower[i] - q
        out.append(if_then_else(
            above > 0, -symbolic_max(zero, k * above * (1.0 + c * qdot)),
            if_then_else(below > 0, symbolic_max(zero, k * below * (1.0 - c * qdot)), zero)))
    return out


class JointStops(SymbolicVectorSystem):
    """The mechanical stops (``stop_torque``) at the model's joint limits: input [q; q̇],
    output the generalized force τ_s (n) [N·m], to be summed into the plant's applied
    generalized force. Its one continuous state is the work the arm has done on the stops,
    ∫ −τ_sᵀq̇ dt [J] (zero until a stop is touched; what is left of it after a contact is
    the energy the stops' damping dissipated).

    A ``SymbolicVectorSystem`` of ``stop_torque_expressions``: Drake evaluates it in C++ at
    every derivative evaluation, with no Python callback. (The state is also what lets it sit
    in a continuous diagram: Drake 1.51's SymbolicVectorSystem without state aborts when a
    Diagram asks it for its time derivatives.)"""

    def __init__(self, geometry: ArmGeometry, stiffness: float = STOP_STIFFNESS,
                 damping: float = STOP_DAMPING):
        n = len(JOINTS)
        lower = np.asarray(geometry.position_lower, dtype=float)
        upper = np.asarray(geometry.position_upper, dtype=float)
        x = MakeVectorVariable(2 * n, "x")
        work = MakeVectorVariable(1, "stop_work")
        torque = stop_torque_expressions(x, lower, upper, float(stiffness), float(damping))
        power = -sum(torque[i] * x[n + i] for i in range(n))
        super().__init__(state=work, input=x, dynamics=[power], output=torque)
        self._lower, self._upper = lower, upper
        self._k, self._c = float(stiffness), float(damping)

    def torque(self, x: np.ndarray) -> np.ndarray:
        """``stop_torque`` at x = [q; q̇] (numpy; what the system outputs)."""
        n = len(JOINTS)
        return stop_torque(x[:n], x[n:], self._lower, self._upper, self._k, self._c)
