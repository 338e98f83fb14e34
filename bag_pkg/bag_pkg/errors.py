"""Exceptions of bag_pkg: one base class, one subclass per problem area."""
from common_pkg.errors import ProjectError


class BagError(ProjectError):
    """Base class of every error raised by bag_pkg."""


class BagNotFoundError(BagError):
    """The path given does not exist."""


class BagFormatError(BagError):
    """The path exists but is not a readable rosbag2 MCAP bag (not MCAP, corrupt, empty)."""


class BagWriteError(BagError):
    """Writing the bag failed (disk full, permission, closed writer, unknown topic)."""


class BagExistsError(BagWriteError):
    """The bag directory to create exists already; bags are never overwritten."""


class MessageDefinitionError(BagError):
    """A message type's .msg definition or type hash cannot be found."""


class ChunkCrcError(BagFormatError):
    """A chunk decompresses but its CRC does not match: its payloads cannot be trusted."""
