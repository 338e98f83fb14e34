"""Ground truth by Pinocchio, the MCAP recorder, the offline scorer and the paper's experiments."""
# A node executable gets its start-up SIGINT handler before any other import
# (common_pkg.startup_signals; a no-op in tools and tests).
from common_pkg import startup_signals  # noqa: F401
