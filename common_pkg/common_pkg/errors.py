"""
The root of the project's error families.

Each package has one base exception (`BagError`, `SimError`, `TrackerError`,
`ValidationError`, ...) derived from `ProjectError`, and one subclass per area. The CLI runner
and the node runner turn a `ProjectError` into one line on stderr and exit code 1.
"""


class ProjectError(Exception):
    """Base of every error this project raises on purpose (a known, reportable problem)."""


class CommonError(ProjectError):
    """Base of common_pkg's own errors."""


class ParameterError(CommonError):
    """A node parameter (or a params-file value) has a bad type or value."""


class YamlInputError(CommonError):
    """A YAML file cannot be read, or is nested deeper than the project accepts."""
