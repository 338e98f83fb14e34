"""
Start the pipeline's nodes as separate processes, watch them, and stop them cleanly.

No rclpy here: processes, signals and log files only. The progress display and the readiness
check over the ROS graph are passed in as callables by the caller (see `pipeline_cli`).
"""
from __future__ import annotations

from collections import deque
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
from validation_pkg.errors import PipelineError
from validation_pkg.pipeline.graph import NodeSpec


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

    @property
    def name(self) -> str:
        """Return the node's name."""
        return self.spec.name

    def start(self, env: dict[str, str]) -> None:
        """Start the process in its own session, output appended to the log file."""
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log_path, 'ab') as log:
            self.process = subprocess.Popen(
                self.command, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                env=env, start_new_session=True)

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
    failed_node: str | None = None
    failure: str = ''
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    killed: list[str] = field(default_factory=list)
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
                 respawn: Iterable[str] = (), max_restarts: int = 3) -> None:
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
        commands = commands or {}
        self.nodes = [NodeProcess(s, commands.get(s.name) or node_command(s),
                                  log_dir / f'{s.name}.log') for s in specs]

    def _running(self, nodes: Iterable[NodeProcess]) -> list[NodeProcess]:
        return [n for n in nodes if n.process is not None and n.returncode() is None]

    def _stop(self, nodes: list[NodeProcess]) -> list[str]:
        """SIGINT the nodes, wait for them, SIGKILL what does not stop in time."""
        for node in nodes:
            node.stopped_by_us = True
            node.signal(signal.SIGINT)
        deadline = time.monotonic() + self._stop_timeout_s
        while self._running(nodes) and time.monotonic() < deadline:
            time.sleep(0.05)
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
        """Stop every node: the others first, the recorder (stop_last) after a short drain."""
        first = [n for n in self.nodes if not n.spec.stop_last]
        last = [n for n in self.nodes if n.spec.stop_last]
        killed = self._stop(self._running(first))
        if self._running(last):
            time.sleep(self._drain_s)
        killed += self._stop(self._running(last))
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
        except KeyboardInterrupt:
            outcome.interrupted = True
        finally:
            try:
                outcome.killed = self.stop_all()
            except KeyboardInterrupt:
                for node in self._running(self.nodes):
                    node.signal(signal.SIGKILL)
                    outcome.killed.append(node.name)
        outcome.exit_codes = {n.name: n.returncode() for n in self.nodes}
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
