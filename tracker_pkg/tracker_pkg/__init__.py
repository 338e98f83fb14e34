"""Vision tracker of the instrument band: the paper's V-RBR / V-FL method and the tracker node."""
# A node executable gets its start-up SIGINT handler before any other import
# (common_pkg.startup_signals; a no-op in tools and tests).
from common_pkg import startup_signals  # noqa: F401
