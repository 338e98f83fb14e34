"""
Build the workspace with colcon into a temporary install space and run what `ros2 run` runs.

`ros2 run <pkg> <exe>` executes `install/<pkg>/lib/<pkg>/<exe>` with the environment of
`install/setup.bash`; this test does the same without the ros2 command.
"""
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

import pytest

ROOT = Path(__file__).resolve().parents[1]
COLCON = Path(sys.executable).parent / 'colcon'

PACKAGES = sorted(p.parent.name for p in ROOT.glob('*/package.xml'))
CLIS = {'bag_pkg': ['recover_bag'], 'tracker_pkg': ['retrack_bag'],
        'validation_pkg': ['score_bag', 'calibrate_tracker', 'paper_table1']}
NODES = {'sim_pkg': ['sim_node'], 'tracker_pkg': ['tracker_node'],
         'validation_pkg': ['kinematics_node', 'recorder_node']}


@pytest.fixture(scope='module')
def install_space(tmp_path_factory):
    base = tmp_path_factory.mktemp('colcon')
    src = base / 'src'
    src.mkdir()
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, src / pkg, ignore=shutil.ignore_patterns(
            '__pycache__', '*.egg-info', 'test'))
    result = subprocess.run(
        [str(COLCON), '--log-base', str(base / 'log'), 'build', '--base-paths', str(src),
         '--build-base', str(base / 'build'), '--install-base', str(base / 'install')],
        cwd=base, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return base / 'install'


def _sourced_env(install: Path) -> dict[str, str]:
    """Return the environment after `source install/setup.bash`, as ros2 run would see it."""
    out = subprocess.run(['bash', '-c', f'source {install}/setup.bash && env -0'],
                         capture_output=True, check=True, env=dict(os.environ)).stdout
    env = dict(item.split('=', 1) for item in out.decode().split('\0') if '=' in item)
    return env


def test_every_executable_is_installed_where_ros2_run_looks(install_space):
    for table in (CLIS, NODES):
        for pkg, exes in table.items():
            for exe in exes:
                path = install_space / pkg / 'lib' / pkg / exe
                assert path.is_file() and os.access(path, os.X_OK), path


def test_installed_packages_are_the_ones_imported(install_space):
    env = _sourced_env(install_space)
    out = subprocess.run([sys.executable, '-c', 'import sim_pkg, validation_pkg;'
                          'print(sim_pkg.__file__); print(validation_pkg.__file__)'],
                         env=env, capture_output=True, text=True, check=True).stdout
    for line in out.split():
        assert line.startswith(str(install_space)), line
    share = subprocess.run([sys.executable, '-c', 'from ament_index_python.packages import '
                            'get_package_share_directory as g; print(g("tracker_pkg"))'],
                           env=env, capture_output=True, text=True, check=True).stdout.strip()
    assert share == str(install_space / 'tracker_pkg' / 'share' / 'tracker_pkg')
    assert (Path(share) / 'config' / 'tracker_node.yaml').is_file()


@pytest.mark.parametrize('pkg, exe', [(p, e) for p, es in CLIS.items() for e in es])
def test_cli_help_runs_from_the_install_space(install_space, pkg, exe):
    env = _sourced_env(install_space)
    result = subprocess.run([str(install_space / pkg / 'lib' / pkg / exe), '--help'],
                            env=env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert 'usage' in result.stdout.lower()


def test_nodes_start_and_stop_cleanly_from_the_install_space(install_space, tmp_path):
    env = _sourced_env(install_space)
    extra = {'recorder_node': ['-p', f'output:={tmp_path / "bag"}'],
             'sim_node': ['-p', 'duration_s:=60.0']}
    procs = {}
    for pkg, exes in NODES.items():
        for exe in exes:
            cmd = [str(install_space / pkg / 'lib' / pkg / exe), '--ros-args',
                   *extra.get(exe, [])]
            procs[exe] = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                          stderr=subprocess.STDOUT, start_new_session=True)
    time.sleep(6.0)
    for exe, proc in procs.items():
        assert proc.poll() is None, f'{exe} exited early: {proc.communicate()[0].decode()}'
        os.killpg(proc.pid, signal.SIGINT)
    for exe, proc in procs.items():
        try:
            out, _ = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail(f'{exe} did not stop on SIGINT')
        assert proc.returncode == 0, f'{exe} exited {proc.returncode}: {out.decode()[-2000:]}'
    assert (tmp_path / 'bag' / 'metadata.yaml').is_file()
