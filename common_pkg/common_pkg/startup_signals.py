"""
A SIGINT while a node is still starting: one line and exit code 130, never a traceback.

Imported by `common_pkg.node_kit` before rclpy (and so before each node's own heavy imports:
rclpy, OpenCV, MuJoCo, Pinocchio take 0.1-0.6 s). Until `run_node` has called `rclpy.init`,
SIGINT (a Ctrl-C, or the pipeline's stop) ends the node with ``<node>: interrupted while
starting`` and exit code 130; from then on it raises KeyboardInterrupt as Python's own
handler does (rclpy's handler chains to it: the spin ends, exit 0). Only in a node executable
(its name ends in ``_node``): a test or a tool that imports the kit keeps Python's
KeyboardInterrupt. A SIGINT the shell set to ignored (a background job) stays ignored.
"""
import os
import signal
import sys

EXIT_INTERRUPTED = 130
_state = {'started': False}


def _program() -> str:
    return os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else ''


def _interrupted_while_starting(_signum: int, _frame: object) -> None:
    """End the node quietly while it starts; a KeyboardInterrupt once it runs."""
    if _state['started']:
        raise KeyboardInterrupt
    try:
        sys.stderr.write(f'{_program()}: interrupted while starting\n')
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
    raise SystemExit(EXIT_INTERRUPTED)


def install() -> bool:
    """Install the start-up handler in a node executable; return True when it did."""
    if not _program().endswith('_node'):
        return False
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        return False
    signal.signal(signal.SIGINT, _interrupted_while_starting)
    return True


def started() -> None:
    """
    Make SIGINT a KeyboardInterrupt again, as Python's own handler does, from now on.

    Called by `run_node` once rclpy is initialized. The handler is not replaced: rclpy's C
    handler, installed by rclpy.init, chains to the one Python had before it; installing a
    Python handler now would overwrite rclpy's, and a node blocked in its executor's wait
    would then never see the signal.
    """
    _state['started'] = True


install()
