"""
Faults: SIGINT at any moment of a node's start, as run_pipeline starts its nodes.

run_pipeline's supervisor starts every node executable with SIGINT blocked
(`common_pkg.startup_signals.block_sigint_in_child`); the node's package unblocks it once its
handler is in (`startup_signals.install`). A SIGINT during the interpreter's own start (its
``site`` module, the ROS wheels' re-exec) is then held, not a KeyboardInterrupt traceback. Each
node's console script gets SIGINT at 0, 5, ..., 200 ms after the spawn, three times each: every
run ends with exit 130 and exactly ``<node>: interrupted while starting``, or (once rclpy runs)
exit 0; no traceback, nothing else on stderr.
"""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from common_pkg.startup_signals import EXIT_INTERRUPTED
import pytest
from validation_pkg.pipeline.supervisor import stop_when_parent_dies

BIN = Path(sys.executable).parent
NODES = ('sim_node', 'tracker_node', 'kinematics_node', 'recorder_node')
DELAYS_MS = tuple(range(0, 201, 5))
REPEATS = 3


def interrupt_at(node: str, delay_ms: int, out: Path, *,
                 as_supervisor: bool = True) -> tuple[int, str]:
    """
    Start a node, SIGINT it after delay_ms; return its exit code and stderr.

    As the supervisor starts it (SIGINT blocked in the child), or as a shell would.
    """
    args = [str(BIN / node), '--ros-args']
    if node == 'recorder_node':
        args += ['-p', f'output:={out}']
    preexec = stop_when_parent_dies(os.getpid(), block_sigint=True) if as_supervisor else None
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=os.environ.copy(), start_new_session=True, preexec_fn=preexec)
    time.sleep(delay_ms / 1000.0)
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, err


def sweep(node: str, folder: Path) -> list[tuple[int, int, str]]:
    """Return (delay, exit code, stderr) of every run of one node that is not as documented."""
    wrong = []
    for repeat in range(REPEATS):
        for delay_ms in DELAYS_MS:
            code, err = interrupt_at(node, delay_ms, folder / f'bag_{repeat}_{delay_ms}')
            line = f'{node}: interrupted while starting'
            if 'Traceback' in err or not (
                    (code == EXIT_INTERRUPTED and err.strip() == line) or code == 0):
                wrong.append((delay_ms, code, err[-2000:]))
    return wrong


@pytest.mark.ros
@pytest.mark.slow
def test_sigint_at_any_moment_of_a_node_start_is_one_line_and_130(tmp_path: Path) -> None:
    # One node after the other: a preexec_fn in a process with threads may deadlock.
    results = {node: sweep(node, tmp_path) for node in NODES}
    assert results == {node: [] for node in NODES}


def test_a_sigint_held_by_the_launcher_is_delivered_once_the_handler_is_in(
        tmp_path: Path) -> None:
    # The earliest moment: SIGINT sent before the child even execs (pending from the start).
    script = tmp_path / 'early_node'
    script.write_text(f'#!{sys.executable}\n'
                      'import common_pkg.startup_signals\n'
                      'print("not reached", flush=True)\n')
    script.chmod(0o755)

    def block_and_signal_self() -> None:
        stop_when_parent_dies(os.getppid(), block_sigint=True)()
        os.kill(os.getpid(), signal.SIGINT)   # pending: blocked

    proc = subprocess.run([str(script)], capture_output=True, text=True, timeout=60,
                          preexec_fn=block_and_signal_self)
    assert (proc.returncode, proc.stdout, proc.stderr) == (
        EXIT_INTERRUPTED, '', 'early_node: interrupted while starting\n')


def test_a_program_that_is_not_a_node_gets_sigint_unblocked(tmp_path: Path) -> None:
    # A tool importing the kit keeps Python's KeyboardInterrupt, and a blocked SIGINT is
    # unblocked for it too (else it would never see a Ctrl-C).
    script = tmp_path / 'a_tool'
    script.write_text(f'#!{sys.executable}\n'
                      'import signal\n'
                      'import common_pkg.startup_signals\n'
                      'print(signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, ()),\n'
                      '      signal.getsignal(signal.SIGINT) is signal.default_int_handler)\n')
    script.chmod(0o755)
    proc = subprocess.run([str(script)], capture_output=True, text=True, timeout=60,
                          preexec_fn=stop_when_parent_dies(os.getpid(), block_sigint=True))
    assert (proc.returncode, proc.stdout) == (0, 'False True\n'), proc.stderr


# Launched straight from a shell (no supervisor to block SIGINT): the window a user's Ctrl-C
# hits is the interpreter's own start, where the .pth line has not run yet. setup_env gives
# the node scripts a shebang through GNU env's --block-signal, which closes it.
DIRECT_DELAYS_MS = (0, 2, 5, 10, 15, 20, 30, 40, 50, 70)


@pytest.mark.ros
def test_sigint_early_in_a_node_started_from_a_shell_is_one_line_and_130(
        tmp_path: Path) -> None:
    wrong = []
    for node in NODES:
        for delay_ms in DIRECT_DELAYS_MS:
            code, err = interrupt_at(node, delay_ms, tmp_path / f'bag_{node}_{delay_ms}',
                                     as_supervisor=False)
            line = f'{node}: interrupted while starting'
            # Or, a signal sent before env has blocked it (the first ~1 ms): the default
            # action ends the process before any of it ran, silently (a shell says 130).
            killed_before_start = code == -signal.SIGINT and err == ''
            if 'Traceback' in err or not (
                    (code == EXIT_INTERRUPTED and err.strip() == line) or code == 0
                    or killed_before_start):
                wrong.append((node, delay_ms, code, err[-1500:]))
    assert wrong == []
