"""Exceptions of validation_pkg: one base class, one subclass per area."""
from common_pkg.errors import ProjectError


class ValidationError(ProjectError):
    """Base class of every error validation_pkg raises on purpose."""


class KinematicsError(ValidationError):
    """The ground-truth model cannot be built or evaluated (model file, frames, joints)."""


class JointStateError(KinematicsError):
    """A joint state is malformed: missing, unknown or duplicated names, bad values."""


class ScoringError(ValidationError):
    """A recording cannot be scored (missing topic, no overlapping stamps, bad bag)."""


class CalibrationFitError(ValidationError):
    """The paper's calibration cannot be fitted or written (too few samples, degenerate data)."""


class PipelineError(ValidationError):
    """The pipeline cannot start or a node of it failed (executable, parameters, crash)."""


class RecorderError(ValidationError):
    """The recorder cannot record (bag exists, bad topic list, unknown type, write failure)."""


class RegistrationError(ValidationError):
    """The camera cannot be registered (too few frames, degenerate motion, bad file)."""
