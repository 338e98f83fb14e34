"""
Mutation check: show that the suite fails when a core module gets a small deliberate bug.

Copies the packages to a scratch folder, checks that the copy is what Python imports (the
scratch packages first on ``PYTHONPATH``, ahead of the venv's editable installs) and that the
chosen tests pass on it unchanged, then applies one mutant at a time (an off-by-one in a
centroid, a sign in the angle convention, a dropped message in the bag reader, a swapped axis
in the kinematics, an error in the R^2 formula, a stamp off by one nanosecond, ...), runs the
unit tests of the package it touches (no DDS tests) and restores the file. Prints a table
mutant -> killed (tests failed, with their names) or survived; exit 1 if any survived.

Run: ``mutation_check [--only NAME ...] [--keep] [--json FILE]`` (a few minutes on 2 cores:
not part of the suite).
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import os
from pathlib import Path
import re
import shutil
import subprocess
import sys
import tempfile
import time
from typing import Any, Sequence

from bench_pkg.report import add_json_option, bench_main, BenchError, report, require, text_table

PACKAGES = ('common_pkg', 'bag_pkg', 'sim_pkg', 'tracker_pkg', 'validation_pkg')
ROOT_FILES = ('conftest.py', 'pytest.ini')
COPY_IGNORE = shutil.ignore_patterns('__pycache__', '*.pyc', '.pytest_cache', '*.egg-info',
                                     'build', 'install', 'log')
RUN_TIMEOUT_S = 600.0

TRACKER_TESTS = tuple(f'tracker_pkg/test/test_tracker_{name}.py' for name in (
    'segmentation', 'image_geometry', 'fit_line', 'projection', 'synthetic', 'estimator',
    'motion_filter', 'distortion', 'overlay', 'sim_accuracy'))
SCORING_TESTS = tuple(f'validation_pkg/test/test_validation_{name}.py' for name in (
    'score_metrics', 'score_bag', 'detection', 'filtered'))
BAG_TESTS = tuple(f'bag_pkg/test/test_bag_{name}.py' for name in (
    'roundtrip', 'recovery', 'conformance', 'reader_errors'))
KINEMATICS_TESTS = ('sim_pkg/test/test_sim_model_kinematics.py',
                    'validation_pkg/test/test_validation_kinematics_model.py')
STAMPS_TESTS = ('common_pkg/test/test_common_stamps_yaml.py',) + BAG_TESTS[:1] + SCORING_TESTS[1:2]


@dataclass(frozen=True)
class Mutant:
    """One deliberate bug: replace `old` (found exactly once) by `new` in `path`."""

    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]
    what: str


MUTANTS: tuple[Mutant, ...] = (
    Mutant('centroid_off_by_one_paper', 'tracker_pkg/tracker_pkg/core/segmentation.py',
           "centroid = (m['m10'] / m['m00'], m['m01'] / m['m00'])",
           "centroid = (m['m10'] / m['m00'] + 1.0, m['m01'] / m['m00'])",
           TRACKER_TESTS, 'the contour centroid of the paper method 1 px to the right'),
    # The fast method's centre is the band model's (its pixel centroid in tracker.py only
    # seeds the shaft search, which a pixel does not move): the bug goes into the model.
    Mutant('centre_off_by_one_fast', 'tracker_pkg/tracker_pkg/core/band_model.py',
           'cy = float(mean[1] + center_s * uy)', 'cy = float(mean[1] + center_s * uy + 1.0)',
           TRACKER_TESTS, "the band model's centre of the fast method 1 px down"),
    Mutant('angle_sign', 'tracker_pkg/tracker_pkg/core/image_geometry.py',
           'angle = math.degrees(math.atan2(-dx, dy))',
           'angle = math.degrees(math.atan2(dx, dy))',
           TRACKER_TESTS + SCORING_TESTS[:1], 'the in-image angle measured the other way'),
    Mutant('projection_cy_from_cx', 'tracker_pkg/tracker_pkg/core/image_geometry.py',
           'v = k[1, 1] * p[:, 1] / p[:, 2] + k[1, 2]',
           'v = k[1, 1] * p[:, 1] / p[:, 2] + k[0, 2]',
           TRACKER_TESTS, 'the projection takes cx for cy'),
    Mutant('r2_total_without_mean', 'validation_pkg/validation_pkg/scoring/metrics.py',
           'ss_tot = float(np.sum((y - y.mean()) ** 2))',
           'ss_tot = float(np.sum(y ** 2))',
           SCORING_TESTS, "eq. 33's total sum of squares about 0 instead of the mean"),
    Mutant('acceleration_without_time', 'validation_pkg/validation_pkg/scoring/metrics.py',
           'acc[run] = np.gradient(v, tr)', 'acc[run] = np.gradient(v)',
           SCORING_TESTS, 'the acceleration differentiated per sample, not per second'),
    Mutant('bag_drops_last_of_chunk', 'bag_pkg/bag_pkg/reader.py',
           "self.warnings.append(f'{self.file_path}: chunk at byte {chunk.offset}: {err}')\n"
           '        return items\n',
           "self.warnings.append(f'{self.file_path}: chunk at byte {chunk.offset}: {err}')\n"
           '        return items[:-1]\n',
           BAG_TESTS, 'the reader drops the last message of every chunk'),
    Mutant('bag_data_offset', 'bag_pkg/bag_pkg/mcap_io.py',
           'yield channel_id, sequence, log_time, publish_time, pos + 31, end',
           'yield channel_id, sequence, log_time, publish_time, pos + 32, end',
           BAG_TESTS, "a message's data starts one byte late"),
    Mutant('dh_link_axis_swapped', 'sim_pkg/sim_pkg/dh.py',
           'rot_x(joint.alpha) @ trans(joint.a, 0.0, 0.0) @ rot_z(theta)',
           'rot_x(joint.alpha) @ trans(0.0, joint.a, 0.0) @ rot_z(theta)',
           KINEMATICS_TESTS, 'the DH link length along y instead of x'),
    Mutant('truth_position_xy_swapped', 'validation_pkg/validation_pkg/truth/model.py',
           'return m[:3, 3].copy(), matrix_to_quat_wxyz(m[:3, :3])',
           'return m[[1, 0, 2], 3].copy(), matrix_to_quat_wxyz(m[:3, :3])',
           KINEMATICS_TESTS, "the truth pose's x and y swapped"),
    Mutant('stamp_to_ns_plus_one', 'common_pkg/common_pkg/stamps.py',
           'return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)',
           'return int(stamp.sec) * NS_PER_S + int(stamp.nanosec) + 1',
           STAMPS_TESTS, 'a stamp read one nanosecond late'),
    Mutant('ns_to_stamp_minus_one', 'common_pkg/common_pkg/stamps.py',
           'return Time(sec=t_ns // NS_PER_S, nanosec=t_ns % NS_PER_S)',
           'return Time(sec=t_ns // NS_PER_S, nanosec=max(t_ns % NS_PER_S - 1, 0))',
           STAMPS_TESTS, 'a stamp written one nanosecond early'),
)


@dataclass
class Outcome:
    """What the tests did with one mutant."""

    mutant: Mutant
    killed: bool
    failed_tests: list[str]
    seconds: float
    note: str = ''


def default_root() -> Path:
    """Return the checkout this module belongs to (the folder holding pytest.ini)."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / 'pytest.ini').is_file() and (parent / 'common_pkg').is_dir():
            return parent
    return Path.cwd()


def check_mutants(root: Path, mutants: Sequence[Mutant] = MUTANTS) -> None:
    """Raise BenchError unless every mutant's text occurs exactly once and its tests exist."""
    for m in mutants:
        path = root / m.path
        require(path.is_file(), f'mutant {m.name}: {path} not found')
        count = path.read_text().count(m.old)
        require(count == 1, f'mutant {m.name}: its text occurs {count} times in {m.path}, '
                            'not once (the code changed: update the mutant)')
        for test in m.tests:
            require((root / test).is_file(), f'mutant {m.name}: test file {test} not found')


def copy_tree(root: Path, scratch: Path) -> None:
    """Copy the packages and the root's pytest files to scratch."""
    for pkg in PACKAGES:
        shutil.copytree(root / pkg, scratch / pkg, ignore=COPY_IGNORE)
    for name in ROOT_FILES:
        shutil.copy2(root / name, scratch / name)


# Run at start-up in every process of the check (first on PYTHONPATH), after the venv's .pth
# files installed the editable finders: they map each package to the checkout, and pytest's
# importlib mode makes them the finder that resolves `tracker_pkg.core` and the like (it
# puts a stand-in `tracker_pkg` module for the test folders' conftest.py).
SITECUSTOMIZE = """
import os
import sys

_scratch = os.environ['MUTATION_CHECK_SCRATCH']
for _name, _module in list(sys.modules.items()):
    if _name.startswith('__editable__') and _name.endswith('_finder'):
        _mapping = getattr(_module, 'MAPPING', {})
        for _pkg in list(_mapping):
            _mapping[_pkg] = os.path.join(_scratch, _pkg, _pkg)
"""

PROBE = """
import importlib
import os
from pathlib import Path


def test_imports_come_from_the_scratch_copy():
    scratch = Path(os.environ['MUTATION_CHECK_SCRATCH']).resolve()
    for name in {modules!r}:
        origin = Path(importlib.import_module(name).__file__).resolve()
        assert origin.is_relative_to(scratch), (name, str(origin))
"""


def scratch_env(scratch: Path) -> dict[str, str]:
    """Return the environment that makes Python import the scratch copy of every package."""
    site = scratch / '_mutation_site'
    site.mkdir(exist_ok=True)
    (site / 'sitecustomize.py').write_text(SITECUSTOMIZE)
    env = dict(os.environ)
    paths = [str(site)] + [str(scratch / pkg) for pkg in PACKAGES]
    if env.get('PYTHONPATH'):
        paths.append(env['PYTHONPATH'])
    env['PYTHONPATH'] = os.pathsep.join(paths)
    env['PYTHONDONTWRITEBYTECODE'] = '1'
    env['MUTATION_CHECK_SCRATCH'] = str(scratch)
    return env


def check_imports(scratch: Path, env: dict[str, str], mutants: Sequence[Mutant]) -> None:
    """Raise BenchError unless, under pytest, every mutated module comes from the scratch copy."""
    modules = sorted({m.path.split('/', 1)[1][:-3].replace('/', '.') for m in mutants})
    # One probe in each package's test folder: each has its own conftest.py and stand-ins.
    probes = [scratch / pkg / 'test' / f'test_zz_mutation_probe_{pkg}.py' for pkg in PACKAGES]
    for probe in probes:
        probe.write_text(PROBE.format(modules=modules))
    try:
        code, failed, tail = run_tests(scratch, env, [str(p.relative_to(scratch)) for p in probes],
                                       scratch / 'tmp' / 'probe')
    finally:
        for probe in probes:
            probe.unlink()
    require(code == 0, f'the scratch copy is not what the tests import ({tail}; '
                       f'{", ".join(failed[:3])})')


_FAILED = re.compile(r'^(?:FAILED|ERROR) (\S+)')


def run_tests(scratch: Path, env: dict[str, str], tests: Sequence[str],
              basetemp: Path) -> tuple[int | None, list[str], str]:
    """Run pytest on test files of the scratch copy; return (exit code, failed ids, tail)."""
    cmd = [sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider', '-m', 'not slow',
           '--basetemp', str(basetemp), *tests]
    basetemp.parent.mkdir(parents=True, exist_ok=True)   # pytest creates only the last level
    try:
        proc = subprocess.run(cmd, cwd=scratch, env=env, capture_output=True, text=True,
                              timeout=RUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return None, [], f'timed out after {RUN_TIMEOUT_S:.0f} s'
    failed = [match.group(1) for line in proc.stdout.splitlines()
              if (match := _FAILED.match(line))]
    tail = (proc.stdout.strip().splitlines() or [''])[-1]
    return proc.returncode, failed, tail


def run_mutant(scratch: Path, env: dict[str, str], mutant: Mutant) -> Outcome:
    """Apply one mutant to the scratch copy, run its tests, restore the file."""
    path = scratch / mutant.path
    original = path.read_text()
    path.write_text(original.replace(mutant.old, mutant.new, 1))
    start = time.monotonic()
    try:
        code, failed, tail = run_tests(scratch, env, mutant.tests,
                                       scratch / 'tmp' / mutant.name)
    finally:
        path.write_text(original)
    seconds = time.monotonic() - start
    if code is None:
        return Outcome(mutant, True, [], seconds, tail)
    # Exit 1: tests failed. Anything else but 0 (a collection error, 2-4) also means the
    # mutant broke the tests' run: killed, but named as such.
    note = '' if code in (0, 1) else f'pytest exit {code}: {tail}'
    return Outcome(mutant, code != 0, failed, seconds, note)


def _select(only: Sequence[str]) -> list[Mutant]:
    names = {m.name for m in MUTANTS}
    unknown = sorted(set(only) - names)
    require(not unknown,
            f'unknown mutant {", ".join(unknown)} (known: {", ".join(sorted(names))})')
    return [m for m in MUTANTS if not only or m.name in only]


def format_table(outcomes: Sequence[Outcome], baseline_s: float) -> str:
    """Return the table mutant -> killed or survived, with the failing tests."""
    rows = []
    for o in outcomes:
        names = [f.split('::', 1)[-1] for f in o.failed_tests]
        shown = ', '.join(names[:3]) + (f' (+{len(names) - 3} more)' if len(names) > 3 else '')
        rows.append((o.mutant.name, o.mutant.path.split('/')[-1],
                     'killed' if o.killed else 'SURVIVED', f'{o.seconds:.0f}',
                     f'{len(names)}', shown or o.note))
    killed = sum(o.killed for o in outcomes)
    head = (f'mutation check: {killed} of {len(outcomes)} mutants killed '
            f'(baseline run {baseline_s:.0f} s)')
    return head + '\n' + text_table(rows, ('mutant', 'module', 'result', 's', 'failed',
                                           'failing tests'), right={3, 4})


def _run(args: argparse.Namespace) -> int:
    root = Path(args.root).resolve()
    mutants = _select(args.only)
    check_mutants(root, mutants)
    scratch = Path(tempfile.mkdtemp(prefix='mutation_check_'))
    try:
        copy_tree(root, scratch)
        env = scratch_env(scratch)
        check_imports(scratch, env, mutants)
        tests = sorted({t for m in mutants for t in m.tests})
        print(f'baseline: {len(tests)} test files on the unchanged copy in {scratch} ...',
              file=sys.stderr, flush=True)
        start = time.monotonic()
        code, failed, tail = run_tests(scratch, env, tests, scratch / 'tmp' / 'baseline')
        baseline_s = time.monotonic() - start
        if code != 0:
            raise BenchError(f'the tests fail without any mutant ({tail}; '
                             f'{", ".join(failed[:3])}): fix them first')
        outcomes = []
        for i, mutant in enumerate(mutants, 1):
            print(f'[{i}/{len(mutants)}] {mutant.name}: {mutant.what} '
                  f'({len(mutant.tests)} test files) ...', file=sys.stderr, flush=True)
            outcome = run_mutant(scratch, env, mutant)
            print(f'    {"killed" if outcome.killed else "SURVIVED"} in {outcome.seconds:.0f} s',
                  file=sys.stderr, flush=True)
            outcomes.append(outcome)
    finally:
        if args.keep:
            print(f'scratch copy kept in {scratch}', file=sys.stderr)
        else:
            shutil.rmtree(scratch, ignore_errors=True)
    result: dict[str, Any] = {
        'baseline_s': baseline_s,
        'mutants': [{'name': o.mutant.name, 'path': o.mutant.path, 'what': o.mutant.what,
                     'killed': o.killed, 'failed_tests': o.failed_tests,
                     'seconds': o.seconds, 'note': o.note} for o in outcomes]}
    report(format_table(outcomes, baseline_s), result, args.json)
    return 0 if all(o.killed for o in outcomes) else 1


def build_parser() -> argparse.ArgumentParser:
    """Return the command line parser of mutation_check."""
    parser = argparse.ArgumentParser(
        prog='mutation_check',
        description='Apply small deliberate bugs to the core modules one at a time in a scratch '
                    'copy and check that their unit tests fail for each (exit 1 if one '
                    'survives).')
    parser.add_argument('--root', default=str(default_root()),
                        help='the checkout to copy (default: the one this tool belongs to)')
    parser.add_argument('--only', nargs='+', default=[], metavar='NAME',
                        help='run only these mutants (names as in the table)')
    parser.add_argument('--keep', action='store_true', help='keep the scratch copy')
    add_json_option(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the mutation check and print the table."""
    return bench_main(build_parser(), _run, argv)


if __name__ == '__main__':
    sys.exit(main())
