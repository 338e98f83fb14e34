"""Exceptions of sim_pkg: one base class, one subclass per area."""
from common_pkg.errors import ParameterError as CommonParameterError
from common_pkg.errors import ProjectError


class SimError(ProjectError):
    """Base class of every error sim_pkg raises on purpose."""


class ModelError(SimError):
    """The MJCF model is missing, does not load, or lacks a named element."""


class ScenarioError(SimError):
    """A scenario file is missing, malformed, or has an unknown key or a wrong type."""


class TrajectoryError(SimError):
    """A trajectory preset is unknown or its parameters are invalid."""


class ParameterError(SimError, CommonParameterError):
    """A node or simulator parameter has a bad value (also a common_pkg ParameterError)."""


class RenderError(SimError):
    """Off-screen rendering could not be set up or failed."""
