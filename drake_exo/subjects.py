"""Subjects of Table I and the human arm segments they add to the exoskeleton links.

Subject data (``models/subjects.yaml``) and segment fractions (``models/anthropometry.yaml``)
are data files; this module only reads and combines them (DESIGN section 2).
"""


import dataclasses
from pathlib import Path

from drake_exo import MODELS_DIR
from drake_exo.config_io import ConfigError, check_nonnegative, check_positive, load_typed

__all__ = [
    "ArmSegment",
    "SegmentFractions",
    "Subject",
    "SubjectConfig",
    "load_subject",
    "resolve_path",
]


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

    def validate(self, source: str) -> None:
        """Checks the files exist, the subject is known and the masses are positive."""
        for field in ("model", "subjects_file", "anthropometry_file"):
            path = resolve_path(getattr(self, field))
            if not path.is_file():
                raise ConfigError(source, f"subject.{field}", f"no such file: {path}")
        load_subject(self, {"upper_arm": 1.0, "forearm": 1.0}, source)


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


def resolve_path(uri: str) -> Path:
    """``package://drake_exo/x`` -> ``models/x``; anything else is a filesystem path."""
    prefix = "package://drake_exo/"
    return MODELS_DIR / uri[len(prefix):] if uri.startswith(prefix) else Path(uri)


def load_subject(config: SubjectConfig, link_lengths: dict[str, float],
                 source: str = "<scenario>") -> list[ArmSegment]:
    """The human segments of ``config``'s subject, sized for the given link lengths [m]."""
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
