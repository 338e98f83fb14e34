"""
A SIGINT while a node is still starting: one line and exit code 130, never a traceback.

Imported first by every package's ``__init__`` (and by `common_pkg.node_kit`), so before each
node's own heavy imports (rclpy, OpenCV, MuJoCo, Pinocchio take 0.1-0.6 s). Until `run_node`
has called `rclpy.init`, SIGINT (a Ctrl-C, or the pipeline's stop) ends the node with
``<node>: interrupted while starting`` and exit code 130; from then on it raises
KeyboardInterrupt as Python's own handler does (rclpy's handler chains to it: the spin ends,
exit 0). Only in a node executable (its name ends in ``_node``): a test or a tool that imports
the kit keeps Python's KeyboardInterrupt. A SIGINT the shell set to ignored (a background job)
stays ignored.

Before this module runs, the interpreter itself starts (its ``site`` module, the venv's
``.pth`` files, the ROS wheels' re-exec: 20-100 ms on a loaded machine), and a SIGINT there
is Python's KeyboardInterrupt with a traceback. A launcher closes that window by starting the
node with SIGINT blocked (`block_sigint_in_child` as a ``preexec_fn``; run_pipeline does): the
mask survives the exec and the re-exec, a SIGINT that arrives meanwhile stays pending, and
`install` unblocks it once its handler is in place, which then ends the node as above. For a
node started directly, ``launch_scripts/setup_env`` writes a ``.pth`` that blocks SIGINT in
this venv's ``*_node`` scripts from the venv's first ``.pth`` line: only the interpreter's
start before it is left (docs/faults.md, "Not covered").
"""
from contextlib import contextmanager
import os
import signal
import sys
from typing import Iterator

EXIT_INTERRUPTED = 130
_state = {'started': False, 'deferring': False, 'pending': False, 'stderr_fd': 2}


def _program() -> str:
    return os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else ''


def _interrupted_while_starting(_signum: int, _frame: object) -> None:
    """End the node quietly while it starts; a KeyboardInterrupt once it runs."""
    if _state['started']:
        if _state['deferring']:
            _state['pending'] = True
            return
        raise KeyboardInterrupt
    try:
        sys.stderr.flush()
        # The stderr of the start (rclpy.init holds fd 2 in a temporary file meanwhile).
        os.write(_state['stderr_fd'], f'{_program()}: interrupted while starting\n'.encode())
    except (OSError, ValueError):
        pass
    # Not SystemExit: raised inside a C extension's import (rclpy's pybind11 module, OpenCV)
    # it came out as an ImportError ("... isn't present on the system", exit 1), or the
    # interpreter's teardown of half-imported modules hung (tracker_node, seen on a loaded
    # machine). Nothing of the node exists yet (no file, no ROS context) to clean up.
    os._exit(EXIT_INTERRUPTED)


def install() -> bool:
    """
    Install the start-up handler in a node executable; return True when it did.

    Then unblock SIGINT if the launcher blocked it (see the module): a pending one is
    delivered now, to the handler, and the node ends with exit code 130.
    """
    installed = False
    if (_program().endswith('_node')
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
        signal.signal(signal.SIGINT, _interrupted_while_starting)
        try:
            _state['stderr_fd'] = os.dup(2)
        except OSError:
            pass
        installed = True
    if signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, ()):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    return installed


@contextmanager
def deferred_sigint() -> Iterator[None]:
    """
    Hold the KeyboardInterrupt of a SIGINT until the block ends, in a started node.

    For an object that must not be left half built: rclpy's executor interrupted in its
    constructor printed an ignored AttributeError from its __del__ (seen 1 in 500 SIGINTs).
    """
    _state['deferring'] = True
    try:
        yield
    finally:
        _state['deferring'] = False
        if _state['pending']:
            _state['pending'] = False
            raise KeyboardInterrupt


def block_sigint_in_child() -> None:
    """
    Block SIGINT in a child before it execs a node (call it from a ``preexec_fn``).

    Only for the project's node executables, whose packages unblock it on import (`install`):
    another program would never see a SIGINT.
    """
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})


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
