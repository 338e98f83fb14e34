"""
The ament linters that `ros2 pkg create` puts in every package, over the whole workspace.

`ament_flake8` (pycodestyle, pyflakes, google import order, single quotes, 99 columns) and
`ament_pep257` (docstrings), each with its shipped ament configuration, on every package's
code, tests, setup.py and launch files, and on the workspace tests. Run as the executables a
colcon workspace has, so a failure prints exactly what `ament_flake8` prints.
"""
from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
PACKAGES = sorted(p.parent.name for p in ROOT.glob('*/package.xml'))
TARGETS = [*PACKAGES, 'test', 'conftest.py']


@pytest.mark.parametrize('linter', ['ament_flake8', 'ament_pep257'])
def test_ament_linter_is_clean(linter: str) -> None:
    exe = BIN / linter
    assert exe.exists(), f'{linter} is not installed in {BIN} (requirements-dev.txt)'
    result = subprocess.run([str(exe), *TARGETS], cwd=ROOT, capture_output=True, text=True,
                            timeout=240)
    report = '\n'.join(line for line in (result.stdout + result.stderr).splitlines()
                       if line and not line.startswith(('* ', 'checking ')))
    assert result.returncode == 0, f'{linter} found problems:\n{report[-6000:]}'


def test_every_package_is_linted() -> None:
    assert {'bag_pkg', 'common_pkg', 'sim_pkg', 'tracker_pkg', 'validation_pkg'} <= \
        set(PACKAGES)
