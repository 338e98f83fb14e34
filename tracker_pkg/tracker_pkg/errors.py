"""
Exceptions of tracker_pkg: one base class, one subclass per area.

Command-line tools turn a TrackerError into one line on stderr and exit code 1; nodes log it
(throttled) and keep running.
"""
from common_pkg.errors import ParameterError, ProjectError


class TrackerError(ProjectError):
    """Base class of every error tracker_pkg raises on purpose."""


class TrackerConfigError(TrackerError, ParameterError):
    """A parameter of the tracker or the node is invalid (names the parameter and the value)."""


class ImageFormatError(TrackerError):
    """An image message cannot be turned into an RGB array (encoding, sizes, step, data)."""


class CameraInfoError(TrackerError):
    """A camera info message is missing or unusable (NaN, zero or negative focal length)."""


class CalibrationError(TrackerError):
    """A calibration file is missing, unreadable or holds invalid values."""


class RetrackError(TrackerError):
    """Re-tracking a recording failed (input bag unusable, no images, output not writable)."""
