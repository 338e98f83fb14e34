"""
Start the pipeline's nodes as separate processes, watch them, and stop them cleanly.

No rclpy here: processes, signals and log files only. The progress display and the readiness
check over the ROS graph are passed in as callables by the caller (see `pipeline_cli`).
"""
from __future__ import annotations

from collections import deque
import ctypes
from dataclasses import dataclass, field
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time
from typing import Callable, Iterable, Sequence

from ament_index_python.packages import get_package_prefix, get_package_share_directory
from common_pkg.startup_signals import block_sigint_in_child
from validation_pkg.errors import PipelineError
from validation_pkg.pipeline.graph import NodeSpec

# The signals that stop a run as Ctrl-C does: a closed terminal (SIGHUP) and `timeout`, `kill`
# or a CI cancel (SIGTERM) as well.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_PR_SET_PDEATHSIG = 1


class StopRequested(KeyboardInterrupt):
    """A stop signal arrived while the run went on (a KeyboardInterrupt, so Ctrl-C alike)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def stop_when_parent_dies(parent_pid: int, block_sigint: bool = False) -> Callable[[], None]:
    """
    Return a preexec_fn that makes the child get SIGINT when this process dies.

    Linux `prctl(PR_SET_PDEATHSIG, SIGINT)`: if run_pipeline is SIGKILLed, the kernel sends
    every node SIGINT, so each stops as on Ctrl-C and the recorder finishes its bag. The flag
    survives the exec of the node's executable. A parent already gone by then (the race
    between fork and prctl) ends the child before it execs.

    :param block_sigint: start the child with SIGINT blocked, for the project's nodes: a stop
        in the interpreter's first milliseconds is then held until the node's handler is in
        place (`common_pkg.startup_signals`), never a KeyboardInterrupt traceback.
    """
    def preexec() -> None:
        if block_sigint:
            block_sigint_in_child()
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGINT), 0, 0, 0)
        except (OSError, AttributeError):
            return   # not Linux: the nodes then outlive a SIGKILLed run_pipeline
        if os.getppid() != parent_pid:
            os._exit(1)
    return preexec


def resolve_executable(package: str, executable: str) -> Path:
    """
    Find a node's executable as `ros2 run` would, or in this Python environment.

    Looks in `<prefix>/lib/<package>/` of the package's ament prefix first (colcon installs),
    then next to this interpreter (the venv's console scripts), then on PATH.
    """
    candidates: list[Path] = []
    try:
        candidates.append(Path(get_package_prefix(package)) / 'lib' / package / executable)
    except (LookupError, ValueError):
        pass
    candidates.append(Path(sys.executable).parent / executable)
    which = shutil.which(executable)
    if which:
        candidates.append(Path(which))
    for path in candidates:
        if path.is_file() and os.access(path, os.X_OK):
            return path
    raise PipelineError(f'executable {executable!r} of package {package!r} not found '
                        f'(looked in {", ".join(str(c) for c in candidates)}); '
                        'run launch_scripts/setup_env')


def resolve_share_file(relative: str) -> Path:
    """Return the installed path of '<package>/<path inside share>'."""
    package, _, rest = relative.partition('/')
    try:
        path = Path(get_package_share_directory(package)) / rest
    except (LookupError, ValueError) as err:
        raise PipelineError(f'package {package!r} is not installed: {err}') from None
    if not path.is_file():
        raise PipelineError(f'parameter file {path} is missing')
    return path


def format_param_value(value: object) -> str:
    """Format a parameter value for `-p name:=value` (YAML syntax, as ros2 run takes it)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(format_param_value(v) for v in value) + ']'
    text = str(value)
    return "'" + text.replace("'", "''") + "'"


def node_command(spec: NodeSpec) -> list[str]:
    """Return the command line that starts one node with its parameter files and overrides."""
    cmd = [str(resolve_executable(spec.package, spec.executable)), '--ros-args',
           '-r', f'__node:={spec.name}']
    for relative in spec.params_files:
        cmd += ['--params-file', str(resolve_share_file(relative))]
    for key, value in spec.overrides.items():
        cmd += ['-p', f'{key}:={format_param_value(value)}']
    return cmd


@dataclass
class NodeProcess:
    """A running node: its process, its log file and how it ended."""

    spec: NodeSpec
    command: list[str]
    log_path: Path
    process: subprocess.Popen | None = None
    stopped_by_us: bool = False
    killed: bool = False
    # Started with SIGINT blocked until its handler is in (the project's node executables).
    block_sigint: bool = False

    @property
    def name(self) -> str:
        """Return the node's name."""
        return self.spec.name

    def start(self, env: dict[str, str]) -> None:
        """
        Start the process in its own session, output appended to the log file.

        Its own session: a Ctrl-C in the terminal reaches only run_pipeline, which stops the
        nodes in order; the node gets SIGINT from the kernel if run_pipeline dies.
        """
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log_path, 'ab') as log:
            self.process = subprocess.Popen(
                self.command, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                env=env, start_new_session=True,
                preexec_fn=stop_when_parent_dies(os.getpid(), self.block_sigint))

    def returncode(self) -> int | None:
        """Return the exit code, or None while it runs."""
        return None if self.process is None else self.process.poll()

    def signal(self, sig: int) -> None:
        """Send a signal to the node's whole process group (the ROS wheels re-exec once)."""
        if self.process is not None and self.process.poll() is None:
            try:
                os.killpg(self.process.pid, sig)
            except ProcessLookupError:
                pass

    def tail(self, lines: int = 15) -> list[str]:
        """Return the last lines of the node's log."""
        try:
            with open(self.log_path, 'r', errors='replace') as log:
                return list(deque(log, maxlen=lines))
        except OSError:
            return []


@dataclass
class RunOutcome:
    """How a pipeline run ended."""

    completed: bool
    interrupted: bool = False
    # The stop signal that interrupted the run (SIGINT, SIGTERM, SIGHUP), if one did.
    signal_number: int | None = None
    # Stop signals received while stopping (a second Ctrl-C escalates).
    escalated: bool = False
    failed_node: str | None = None
    failure: str = ''
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    killed: list[str] = field(default_factory=list)
    # Nodes the run never started (interrupted or failed before their turn): no exit code.
    not_started: list[str] = field(default_factory=list)
    restarts: dict[str, int] = field(default_factory=dict)
    wall_time_s: float = 0.0

    @property
    def clean(self) -> bool:
        """Return True when every node exited 0 by itself or on our SIGINT."""
        return self.completed and not self.killed and all(
            code == 0 for code in self.exit_codes.values())


class Supervisor:
    """Start nodes in order, wait for the run to end, and stop them cleanly."""

    def __init__(self, specs: Sequence[NodeSpec], log_dir: Path, env: dict[str, str],
                 stop_timeout_s: float = 15.0, drain_s: float = 1.0,
                 commands: dict[str, list[str]] | None = None,
                 respawn: Iterable[str] = (), max_restarts: int = 3,
                 escalate_grace_s: float = 3.0) -> None:
        """
        Prepare the processes; nothing starts before run().

        :param commands: command lines by node name that replace the resolved executables
            (tests run stand-in processes this way).
        :param respawn: nodes restarted when they exit by themselves during the run (as
            launch's respawn), at most max_restarts times each; any other node that exits
            early fails the run.
        """
        self._respawn = set(respawn)
        self._max_restarts = max_restarts
        self._restarts: dict[str, int] = {}
        self._env = env
        self._stop_timeout_s = stop_timeout_s
        self._drain_s = drain_s
        self._escalate_grace_s = escalate_grace_s
        self._signals: list[int] = []
        self._stopping = False
        self.escalated = False
        commands = commands or {}
        # A stand-in command (tests) is not one of the node executables that unblock SIGINT.
        self.nodes = [NodeProcess(s, commands.get(s.name) or node_command(s),
                                  log_dir / f'{s.name}.log', block_sigint=s.name not in commands)
                      for s in specs]

    def _running(self, nodes: Iterable[NodeProcess]) -> list[NodeProcess]:
        return [n for n in nodes if n.process is not None and n.returncode() is None]

    def _on_stop_signal(self, signum: int, _frame: object) -> None:
        self._signals.append(signum)
        if not self._stopping:
            raise StopRequested(signum)

    def install_signal_handlers(self) -> Callable[[], None]:
        """
        Make SIGINT, SIGTERM and SIGHUP stop the run alike; return what restores the old ones.

        The first one interrupts the run (`StopRequested`); one while stopping escalates the
        stop (see `stop_all`) instead of interrupting it.
        """
        old = {sig: signal.signal(sig, self._on_stop_signal) for sig in STOP_SIGNALS}

        def restore() -> None:
            for sig, handler in old.items():
                signal.signal(sig, handler)
        return restore

    def _wait(self, nodes: list[NodeProcess], timeout_s: float, seen_signals: int) -> bool:
        """Wait until the nodes exit or time is up; False as soon as a new signal arrives."""
        deadline = time.monotonic() + timeout_s
        while self._running(nodes) and time.monotonic() < deadline:
            if len(self._signals) > seen_signals:
                return False
            time.sleep(0.05)
        return True

    def _stop(self, nodes: list[NodeProcess]) -> list[str]:
        """
        SIGINT the nodes and wait; SIGKILL what does not stop in time.

        A stop signal during the wait escalates per node: SIGTERM, then SIGKILL after
        `escalate_grace_s`. Every node had its SIGINT before anything harder.
        """
        for node in nodes:
            node.stopped_by_us = True
            node.signal(signal.SIGINT)
        if not self._wait(nodes, self._stop_timeout_s, len(self._signals)):
            self.escalated = True
            for node in self._running(nodes):
                node.signal(signal.SIGTERM)
            self._wait(nodes, self._escalate_grace_s, len(self._signals))
        killed = []
        for node in self._running(nodes):
            node.signal(signal.SIGKILL)
            node.killed = True
            killed.append(node.name)
        for node in nodes:
            if node.process is not None:
                node.process.wait()
        return killed

    def stop_all(self) -> list[str]:
        """
        Stop every node: the producers first, then the recorder (stop_last) after a drain.

        The recorder gets its SIGINT only once the others have exited, so that it records what
        they sent while stopping, and it always gets SIGINT before any harder signal; a second
        Ctrl-C gives it `escalate_grace_s` more (its finishing ignores SIGTERM) before SIGKILL.
        """
        self._stopping = True
        first = [n for n in self.nodes if not n.spec.stop_last]
        last = [n for n in self.nodes if n.spec.stop_last]
        killed = self._stop(self._running(first))
        if self._running(last) and not self.escalated:
            # The drain: what the producers sent last reaches the recorder; a stop signal
            # cuts it short.
            seen, deadline = len(self._signals), time.monotonic() + self._drain_s
            while time.monotonic() < deadline and len(self._signals) == seen:
                time.sleep(0.05)
        killed += self._stop(self._running(last))
        # From here a stop signal interrupts what follows (scoring) as during the run.
        self._stopping = False
        return killed

    def run(self, ready: Callable[[], list[str]] | None = None,
            progress: Callable[[], None] | None = None,
            ready_timeout_s: float = 30.0, progress_period_s: float = 1.0,
            run_timeout_s: float | None = None,
            settled: Callable[[], bool] | None = None,
            settle_timeout_s: float = 20.0) -> RunOutcome:
        """
        Run the pipeline until the node that drives the run exits.

        :param ready: called before the driving node starts, until it returns an empty list:
            the graph check, which lists what is still missing (subscribers not in place).
        :param progress: called about every progress_period_s while the run goes on.
        :param run_timeout_s: stop and fail when the run takes longer than this (wall time).
        :param settled: called after the driving node ended well, until it returns True (or
            settle_timeout_s passes): the consumers have handled what it sent, so stopping them
            loses nothing still queued on a busy machine.
        """
        start = time.monotonic()
        outcome = RunOutcome(completed=False)
        driver = [n for n in self.nodes if n.spec.drives_the_run]
        try:
            for node in self.nodes:
                if node.spec.drives_the_run and ready is not None:
                    self._wait_ready(ready, ready_timeout_s, outcome)
                    if outcome.failed_node:
                        break
                node.start(self._env)
            if not outcome.failed_node:
                self._watch(driver, progress, progress_period_s, run_timeout_s, start, outcome)
            if outcome.completed and settled is not None:
                self._settle(settled, settle_timeout_s, progress, progress_period_s, outcome)
        except KeyboardInterrupt as exc:
            self._stopping = True
            outcome.interrupted = True
            outcome.signal_number = getattr(exc, 'signum', signal.SIGINT)
        finally:
            outcome.killed = self.stop_all()
            outcome.escalated = self.escalated
        outcome.exit_codes = {n.name: n.returncode() for n in self.nodes}
        outcome.not_started = [n.name for n in self.nodes if n.process is None]
        outcome.restarts = dict(self._restarts)
        outcome.wall_time_s = time.monotonic() - start
        return outcome

    def _wait_ready(self, ready: Callable[[], list[str]], timeout_s: float,
                    outcome: RunOutcome) -> None:
        deadline = time.monotonic() + timeout_s
        while missing := ready():
            self._check_early_exit(outcome)
            if outcome.failed_node:
                return
            if time.monotonic() > deadline:
                outcome.failed_node = 'graph'
                outcome.failure = (f'the nodes did not connect within {timeout_s:.0f} s: '
                                   + '; '.join(missing))
                return
            time.sleep(0.1)

    def _settle(self, settled: Callable[[], bool], timeout_s: float,
                progress: Callable[[], None] | None, period_s: float,
                outcome: RunOutcome) -> None:
        deadline = time.monotonic() + timeout_s
        next_progress = time.monotonic() + period_s
        while not settled() and time.monotonic() < deadline:
            self._check_early_exit(outcome)
            if outcome.failed_node:
                outcome.completed = False
                return
            if progress is not None and time.monotonic() >= next_progress:
                progress()
                next_progress += period_s
            time.sleep(0.05)

    def _check_early_exit(self, outcome: RunOutcome) -> None:
        for node in self.nodes:
            code = node.returncode()
            if code is not None and not node.stopped_by_us and not node.spec.drives_the_run:
                done = self._restarts.get(node.name, 0)
                if node.name in self._respawn and done < self._max_restarts:
                    self._restarts[node.name] = done + 1
                    with open(node.log_path, 'a') as log:
                        log.write(f'--- supervisor: {node.name} exited with code {code}; '
                                  f'restart {done + 1} of {self._max_restarts} ---\n')
                    node.start(self._env)
                    continue
                outcome.failed_node = node.name
                outcome.failure = f'{node.name} exited with code {code} before the run ended'
                return

    def _watch(self, driver: list[NodeProcess], progress: Callable[[], None] | None,
               period_s: float, run_timeout_s: float | None, start: float,
               outcome: RunOutcome) -> None:
        next_progress = time.monotonic()
        while True:
            self._check_early_exit(outcome)
            if outcome.failed_node:
                return
            codes = [n.returncode() for n in driver]
            if all(code is not None for code in codes):
                if all(code == 0 for code in codes):
                    outcome.completed = True
                else:
                    bad = next(n for n in driver if n.returncode() != 0)
                    outcome.failed_node = bad.name
                    outcome.failure = f'{bad.name} exited with code {bad.returncode()}'
                return
            if run_timeout_s is not None and time.monotonic() - start > run_timeout_s:
                outcome.failed_node = driver[0].name if driver else 'pipeline'
                outcome.failure = f'the run took longer than {run_timeout_s:.0f} s'
                return
            if progress is not None and time.monotonic() >= next_progress:
                progress()
                next_progress += period_s
            time.sleep(0.05)

    def node(self, name: str) -> NodeProcess:
        """Return the node process of that name."""
        return next(n for n in self.nodes if n.name == name)
