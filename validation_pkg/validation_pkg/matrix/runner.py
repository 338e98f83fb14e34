"""
Run the robustness matrix: each scenario live once, the other methods on its recording.

For each scenario: run_pipeline with the live method (fast when it is asked for), then
retrack_bag with each other method on the same recording (with the same band-colour HSV
range as the live tracker), score every bag, and for each cell that misses a target, a strip
of its worst frames. Pipelines run as child processes, each in a ROS domain of its own, up
to `jobs` at a time; Ctrl-C stops them with SIGINT (they stop their nodes and keep their
bags) and the matrix of the cells finished so far is still written.

`rescore_matrix` scores an existing matrix folder's recordings again (the live bags and the
retrack bags, no pipeline run) and writes its matrix and strips anew: for a change in the
scoring, in seconds per cell instead of a pipeline run per scenario.
"""
from __future__ import annotations

from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from datetime import datetime
import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import threading
import time
from typing import Any, Callable, Sequence

from common_pkg.contract import DEFAULT_SCENARIO
from common_pkg.output_files import write_text_atomic
from sim_pkg.model_files import scenario_names
from validation_pkg.errors import ScoringError, ValidationError
from validation_pkg.matrix.strips import write_strip
from validation_pkg.matrix.table import (Cell, cell_from_scores, failed_cell, matrix_markdown,
                                         write_matrix_json)
from validation_pkg.pipeline.graph import tracker_parameters, TrackerSettings
from validation_pkg.scoring.detection import worst_frames
from validation_pkg.scoring.evaluate import ScoreOptions
from validation_pkg.scoring.score import score_bag

METHODS = ('fast', 'paper')
BASELINE_SCENARIO = DEFAULT_SCENARIO
HARD_SCENARIO = 'hard'
ROBUST_PREFIX = 'robust_'
# Sim time per scenario. Full: 12 s (360 frames at 30 Hz): the suture motion's arcs on both
# sides, over which the baseline scores 100.00 / 99.99 / 100.00 (8 s covers less of the image
# and gave 99.99 on x for the same 0.8 px error). Quick: 4 s.
FULL_DURATION_S = 12.0
QUICK_DURATION_S = 4.0
# Frames in a worst-frame strip.
STRIP_FRAMES = 6
# ROS domains of the matrix's pipelines: between the test suite's (1..100) and run_pipeline's
# own default range (215..232). Each run takes the next one: a domain just left still shows
# the last run's participants until their DDS lease ends, and run_pipeline refuses a domain
# where another node publishes a pipeline topic; such a refusal is retried on the next domain.
DOMAIN_RANGE = range(101, 215)
DOMAIN_ATTEMPTS = 6
# Wall time a child gets to stop after SIGINT before it is killed (run_pipeline stops its
# nodes, the recorder last, within a few seconds).
STOP_GRACE_S = 30.0


class MatrixInterrupted(KeyboardInterrupt):
    """Ctrl-C during the matrix: the children were stopped."""


def discover_scenarios() -> list[str]:
    """Return the matrix's scenarios: the baseline, every robust_* one, then hard."""
    names = scenario_names()
    robust = [n for n in names if n.startswith(ROBUST_PREFIX)]
    return ([BASELINE_SCENARIO] + robust
            + ([HARD_SCENARIO] if HARD_SCENARIO in names else []))


def quick_scenarios() -> list[str]:
    """Return the --quick subset: the baseline, hard (or the first robust_* one)."""
    found = discover_scenarios()
    second = HARD_SCENARIO if HARD_SCENARIO in found else next(
        (n for n in found if n.startswith(ROBUST_PREFIX)), None)
    return [BASELINE_SCENARIO] + ([second] if second else [])


def live_method(methods: Sequence[str]) -> str:
    """Return the method the live pipeline runs: fast when asked for, else the first."""
    return 'fast' if 'fast' in methods else methods[0]


def scenario_label(scenario: str) -> str:
    """Return the name a scenario's outputs are filed under (a path's file stem)."""
    return Path(scenario).stem


@dataclass(frozen=True)
class MatrixOptions:
    """What the matrix runs and where it writes."""

    scenarios: tuple[str, ...]
    methods: tuple[str, ...] = METHODS
    duration_s: float = FULL_DURATION_S
    out_dir: Path = Path('matrix')
    jobs: int = 2
    domain_start: int = DOMAIN_RANGE.start    # the first domain tried; then the next ones
    command: str = 'run_matrix'
    python: str = sys.executable


@dataclass
class Children:
    """The running child processes, to stop them all on Ctrl-C."""

    procs: set[subprocess.Popen] = field(default_factory=set)
    lock: threading.Lock = field(default_factory=threading.Lock)
    stopping: threading.Event = field(default_factory=threading.Event)

    def run(self, cmd: list[str], log_path: Path) -> int:
        """Run a command to its end with its output in log_path; return its exit code."""
        if self.stopping.is_set():
            raise MatrixInterrupted()
        log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(log_path, 'w') as log:
            # A session of its own: a terminal's Ctrl-C reaches the matrix only, which then
            # stops each child once, with SIGINT, as run_pipeline expects.
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, start_new_session=True)
            with self.lock:
                self.procs.add(proc)
            try:
                code = proc.wait()
            finally:
                with self.lock:
                    self.procs.discard(proc)
        if self.stopping.is_set():
            raise MatrixInterrupted()
        return code

    def stop_all(self) -> None:
        """Send SIGINT to every child, wait, then kill the ones still running."""
        self.stopping.set()
        with self.lock:
            procs = list(self.procs)
        for proc in procs:
            try:
                proc.send_signal(signal.SIGINT)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + STOP_GRACE_S
        for proc in procs:
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                try:
                    # The child's own session: its process group holds its nodes too.
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass


def _last_line(path: Path) -> str:
    try:
        lines = [ln.strip() for ln in path.read_text(errors='replace').splitlines()
                 if ln.strip()]
    except OSError:
        return ''
    return lines[-1] if lines else ''


def write_tracker_params(path: Path, scenario: str, method: str) -> Path:
    """Write the retrack params file: the scenario's band HSV range and the method."""
    values = tracker_parameters(scenario, TrackerSettings(method=method))
    lines = ['/**:', '  ros__parameters:']
    lines += [f'    {k}: {_yaml_scalar(v)}' for k, v in values.items()]
    path.write_text('\n'.join(lines) + '\n')
    return path


def _yaml_scalar(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    return repr(value)


class MatrixRunner:
    """Runs the matrix; `progress` gets one line per step."""

    def __init__(self, options: MatrixOptions,
                 progress: Callable[[str], None] = lambda line: None,
                 previous: dict[str, Any] | None = None) -> None:
        self.options = options
        # A rescore: the matrix.json content of the run whose recordings are scored again.
        self.previous = previous
        self.progress = progress
        self.children = Children()
        self.cells: dict[tuple[str, str], Cell] = {}
        self._next_domain = options.domain_start
        self._t0 = time.monotonic()
        self._lock = threading.Lock()

    def _domain(self) -> int:
        """Return the next domain of DOMAIN_RANGE (cyclically), never two runs the same."""
        with self._lock:
            d = self._next_domain
            span = DOMAIN_RANGE.stop - DOMAIN_RANGE.start
            self._next_domain = DOMAIN_RANGE.start + (d + 1 - DOMAIN_RANGE.start) % span
        return d

    def _say(self, text: str) -> None:
        self.progress(f'run_matrix: {text}')

    def _score(self, scenario: str, method: str, source: str, bag: Path, out: Path,
               images_bag: Path, started: float) -> Cell:
        try:
            result = score_bag(bag, out, ScoreOptions(plots=False, show_progress=False))
        except ScoringError as err:
            return failed_cell(scenario, method, source, f'score_bag: {err}', str(out),
                               time.monotonic() - started)
        cell = cell_from_scores(scenario, method, source, result.scores, str(out),
                                time.monotonic() - started)
        d = result.evaluation.detections
        if not cell.passed and d is not None:
            name = f'{scenario_label(scenario)}_{method}.png'
            strip = write_strip(self.options.out_dir / 'strips' / name, images_bag, d,
                                worst_frames(d, STRIP_FRAMES))
            cell.strip = f'strips/{name}' if strip else None
        return cell

    def _report(self, cell: Cell) -> None:
        v = cell.values
        if cell.error:
            self._say(f'{cell.scenario} / {cell.method}: no score ({cell.error})')
            return
        verdict = 'pass' if cell.passed else 'FAIL ' + ','.join(cell.failing())
        self._say(f'{cell.scenario} / {cell.method}: R^2 {v["r2_x"]:.2f} {v["r2_y"]:.2f} '
                  f'{v["r2_angle"]:.2f}, RMSE {v["rmse_px"]:.2f} px, recall '
                  f'{v["recall"]:.1f} %, not processed {v["not_processed"]:.0f}, false '
                  f'hidden {v["false_hidden"]:.0f}, flips '
                  f'{v["flips"]:.0f}: {verdict} ({cell.wall_s:.0f} s)')

    def run_scenario(self, scenario: str) -> list[Cell]:
        """Run one scenario live, re-track it with the other methods, score each."""
        opts = self.options
        label = scenario_label(scenario)
        sdir = opts.out_dir / 'runs' / label
        live = live_method(opts.methods)
        started = time.monotonic()
        bag = sdir / 'live' / 'bag'
        for _ in range(DOMAIN_ATTEMPTS):
            domain = self._domain()
            self._say(f'{label}: live pipeline, {live} method, {opts.duration_s:g} s, '
                      f'domain {domain}')
            cmd = [opts.python, '-m', 'validation_pkg.pipeline.pipeline_cli',
                   '--scenario', scenario, '--duration', str(opts.duration_s),
                   '--out', str(sdir / 'live'), '--no-score', '--quiet',
                   '--domain-id', str(domain), '--method', live]
            code = self.children.run(cmd, sdir / 'run_pipeline.log')
            if code == 0 or 'is in use' not in _last_line(sdir / 'run_pipeline.log') \
                    or bag.exists():
                break
            self._say(f'{label}: domain {domain} is in use, trying the next one')
            # Refused before anything ran: the folder holds no bag, only what it made.
            shutil.rmtree(sdir / 'live', ignore_errors=True)
        cells: list[Cell] = []
        if code != 0 and not (bag / 'metadata.yaml').is_file():
            why = f'run_pipeline exit {code}: {_last_line(sdir / "run_pipeline.log")}'
            failed = [failed_cell(label, m, 'live' if m == live else 'retrack', why, str(sdir))
                      for m in opts.methods]
            for cell in failed:
                self._report(cell)
            return failed
        if code != 0:
            self._say(f'{label}: run_pipeline exit {code} (see {sdir / "run_pipeline.log"});'
                      ' scoring what it recorded')
        cell = self._score(label, live, 'live', bag, sdir / f'score_{live}', bag, started)
        self._report(cell)
        cells.append(cell)
        for method in opts.methods:
            if method == live:
                continue
            started = time.monotonic()
            self._say(f'{label}: retrack_bag --method {method}')
            out_bag = sdir / f'retrack_{method}'
            params = write_tracker_params(sdir / f'tracker_{method}.yaml', scenario, method)
            code = self.children.run(
                [opts.python, '-m', 'tracker_pkg.retrack_cli', str(bag), str(out_bag),
                 '--params-file', str(params), '--no-progress'],
                sdir / f'retrack_{method}.log')
            if code != 0:
                why = f'retrack_bag exit {code}: {_last_line(sdir / f"retrack_{method}.log")}'
                cell = failed_cell(label, method, 'retrack', why, str(sdir),
                                   time.monotonic() - started)
            else:
                cell = self._score(label, method, 'retrack', out_bag,
                                   sdir / f'score_{method}', bag, started)
            self._report(cell)
            cells.append(cell)
        return cells

    def rescore_scenario(self, scenario: str) -> list[Cell]:
        """Score one scenario's live and retrack bags again; no pipeline runs."""
        opts = self.options
        label = scenario_label(scenario)
        sdir = opts.out_dir / 'runs' / label
        live = live_method(opts.methods)
        before = {(c['scenario'], c['method']): c
                  for c in (self.previous or {}).get('cells', [])}
        cells: list[Cell] = []
        for method in opts.methods:
            source = 'live' if method == live else 'retrack'
            bag = sdir / 'live' / 'bag' if method == live else sdir / f'retrack_{method}'
            old = before.get((label, method), {})
            # The pipeline's wall time, not the rescore's: the cell's cost is the run's.
            wall_s = float(old.get('wall_s') or 0.0)
            started = time.monotonic()
            if not (bag / 'metadata.yaml').is_file():
                why = old.get('error') or f'no recording at {bag}'
                cell = failed_cell(label, method, source, why, str(sdir), wall_s)
            else:
                self._say(f'{label}: scoring {bag}')
                cell = self._score(label, method, source, bag, sdir / f'score_{method}',
                                   sdir / 'live' / 'bag', started)
                cell.wall_s = wall_s
            self._report(cell)
            cells.append(cell)
        return cells

    def rescore(self) -> list[Cell]:
        """Score every scenario's recordings again; return the cells in table order."""
        strips = self.options.out_dir / 'strips'
        # The strips of the last scoring: a cell that passes now must not keep its old one.
        for old in strips.glob('*.png') if strips.is_dir() else ():
            old.unlink()
        results: dict[str, list[Cell]] = {}
        for scenario in self.options.scenarios:
            results[scenario] = self.rescore_scenario(scenario)
            self._say(f'{len(results)}/{len(self.options.scenarios)} scenarios rescored')
        return self._write(results, figure=True)

    def run(self) -> list[Cell]:
        """Run every scenario (up to jobs at a time); return the cells in table order."""
        opts = self.options
        total = len(opts.scenarios)
        results: dict[str, list[Cell]] = {}
        pool = ThreadPoolExecutor(max_workers=opts.jobs)
        futures: dict[Future, str] = {pool.submit(self.run_scenario, s): s
                                      for s in opts.scenarios}
        pending = set(futures)
        try:
            while pending:
                # A timeout, so that Ctrl-C reaches this thread while it waits.
                done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                for fut in done:
                    scenario = futures[fut]
                    results[scenario] = fut.result()
                    self._say(f'{len(results)}/{total} scenarios done')
                    self._write(results)
        except KeyboardInterrupt:
            self._say('interrupted: stopping the running pipelines')
            self.children.stop_all()
            pool.shutdown(wait=True, cancel_futures=True)
            self._write(results, figure=True)
            raise MatrixInterrupted() from None
        pool.shutdown(wait=True)
        return self._write(results, figure=True)

    def _write(self, results: dict[str, list[Cell]], figure: bool = False) -> list[Cell]:
        """Write matrix.json and matrix.md (and matrix.png) of the scenarios finished."""
        cells = [c for s in self.options.scenarios for c in results.get(s, [])]
        settings = self.settings()
        out = self.options.out_dir
        write_matrix_json(out / 'matrix.json', cells, settings)
        write_text_atomic(out / 'matrix.md', matrix_markdown(cells, settings))
        if figure and cells:
            # matplotlib only for the figure: importing it with the runner made
            # 'run_matrix --help' take about a second instead of a fraction of one.
            from validation_pkg.matrix.figure import write_matrix_figure
            rescored = ' (rescored)' if settings.get('rescore_command') else ''
            write_matrix_figure(out / 'matrix.png', cells,
                                f'{settings["command"]}{rescored}: {settings["duration_s"]:g} s'
                                ' per scenario; green meets the target, red misses it')
        return cells

    def settings(self) -> dict[str, Any]:
        """Return what the matrix ran, for matrix.json and matrix.md."""
        o = self.options
        if self.previous is not None:
            # A rescore keeps what the pipelines ran and their wall time.
            return {**self.previous['settings'], 'rescore_command': o.command,
                    'rescored': datetime.now().isoformat(timespec='seconds'),
                    'rescore_wall_s': round(time.monotonic() - self._t0, 1)}
        return {'command': o.command, 'scenarios': list(o.scenarios),
                'methods': list(o.methods), 'live_method': live_method(o.methods),
                'duration_s': o.duration_s, 'jobs': o.jobs,
                'written': datetime.now().isoformat(timespec='seconds'),
                'wall_s': round(time.monotonic() - self._t0, 1)}


def check_methods(methods: Sequence[str]) -> tuple[str, ...]:
    """
    Return the methods, checked.

    :raises ValidationError: an unknown method, or none.
    """
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise ValidationError(f'--methods: {", ".join(bad) or "none given"}: expected a '
                              f'comma-separated list of {", ".join(METHODS)}')
    return tuple(dict.fromkeys(methods))


def read_matrix(out_dir: Path) -> dict[str, Any]:
    """
    Return the content of a matrix folder's matrix.json, checked for what a rescore needs.

    :raises ValidationError: no matrix.json, or one without its settings.
    """
    path = out_dir / 'matrix.json'
    try:
        content = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValidationError(f'{path}: no such file (not a run_matrix output)') from None
    except (OSError, ValueError) as err:
        raise ValidationError(f'{path}: cannot read it: {err}') from None
    settings = content.get('settings') if isinstance(content, dict) else None
    needed = ('scenarios', 'methods', 'duration_s', 'jobs', 'command')
    if not isinstance(settings, dict) or any(k not in settings for k in needed):
        raise ValidationError(f'{path}: no settings with {", ".join(needed)}')
    return content


def rescore_matrix(out_dir: Path, command: str,
                   progress: Callable[[str], None] = lambda line: None) -> list[Cell]:
    """
    Score a matrix folder's recordings again and write its matrix and strips anew.

    :raises ValidationError: the folder holds no matrix.json.
    """
    previous = read_matrix(out_dir)
    s = previous['settings']
    progress(f'run_matrix: rescoring {out_dir}: {len(s["scenarios"])} scenarios x '
             f'{len(s["methods"])} methods')
    options = MatrixOptions(scenarios=tuple(s['scenarios']),
                            methods=check_methods(s['methods']),
                            duration_s=float(s['duration_s']), out_dir=out_dir,
                            jobs=int(s['jobs']), command=command)
    return MatrixRunner(options, progress, previous).rescore()
