"""The exoskeleton block of Fig. 2: a continuous MultibodyPlant of the arm and its wearer.

The model file (``models/exoskeleton.urdf``) holds the exoskeleton; the subject's upper arm,
forearm and hand are welded to its links as extra rigid bodies, so M(q), C(q, q̇)q̇ and G(q)
of (1) include the human-exoskeleton couple. Joint damping in the model file is M_v(q̇).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.framework import DiagramBuilder

from drake_exo import MODELS_DIR
from drake_exo.config_io import ConfigError
from drake_exo.subjects import ArmSegment, SubjectConfig, load_subject, resolve_path

__all__ = [
    "HANDLE_BODY",
    "JOINTS",
    "LINKS",
    "AddExoskeletonPlant",
    "ArmGeometry",
    "ExoskeletonPlant",
    "arm_geometry",
]

#: Joint names in generalized-coordinate order (shoulder flexion, elbow flexion).
JOINTS = ("shoulder", "elbow")
#: Link names: the upper arm moves with the shoulder, the forearm with the elbow.
LINKS = ("upper_arm", "forearm")
#: The body of the handle frame, where the force sensor measures F_h.
HANDLE_BODY = "handle"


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


def _add_segment(plant: MultibodyPlant, model, segment: ArmSegment) -> None:
    """Welds a human segment to its link: its centre of mass on the link axis (-z)."""
    k = segment.radius_of_gyration
    # A slender segment: radius of gyration k about the two axes normal to the link.
    unit = UnitInertia(k**2, k**2, 1e-3 * k**2 + 1e-9)
    inertia = SpatialInertia(segment.mass, np.zeros(3), unit)
    body = plant.AddRigidBody(f"human_{segment.name}", model, inertia)
    plant.WeldFrames(plant.GetFrameByName(segment.link), body.body_frame(),
                     RigidTransform([0.0, 0.0, -segment.com_distance]))


def AddExoskeletonPlant(builder: DiagramBuilder, subject: SubjectConfig,
                        source: str = "<scenario>") -> ExoskeletonPlant:
    """Adds the continuous (time_step = 0) exoskeleton-plus-subject plant to ``builder``.

    Its ports to connect: ``actuation`` (τ), ``applied_generalized_force`` (−f_dis of (1))
    and ``applied_spatial_force`` (F_h at the handle).
    """
    model_path = resolve_path(subject.model)
    if not model_path.is_file():
        raise ConfigError(source, "subject.model", f"no such file: {model_path}")
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
    parser = Parser(plant)
    parser.package_map().Add("drake_exo", str(MODELS_DIR))
    try:
        (model,) = parser.AddModels(str(model_path))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"))
    except (RuntimeError, ValueError) as e:  # Drake's parser words what is wrong
        reason = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ConfigError(source, "subject.model",
                          f"{model_path} is not a usable exoskeleton model (URDF or SDFormat "
                          f"with a 'base' link): {reason}") from None
    segments = load_subject(subject, _link_lengths(plant), source)
    for segment in segments:
        _add_segment(plant, model, segment)
    plant.Finalize()
    return ExoskeletonPlant(plant=plant, geometry=arm_geometry(plant), segments=segments)
