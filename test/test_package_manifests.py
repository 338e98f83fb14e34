"""
Every package's package.xml lists every package its code imports, so that rosdep installs it.

Read with ast (imports at any depth, also inside functions), compared with the manifest's
`<depend>`, `<exec_depend>` and, for test code, `<test_depend>`. The standard library and the
package's own modules need no entry. A module with no rosdep key is installed from PyPI: it
must then be in `docker/requirements-docker.txt` (what the Docker image pip-installs) and in
`requirements.txt` or `requirements-dev.txt`.
"""
import ast
from pathlib import Path
import sys
import xml.etree.ElementTree as ET

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.parent.name for p in ROOT.glob('*/package.xml'))

# Import name -> rosdep key. ROS packages are their own keys (listed for clarity).
ROSDEP_KEYS = {
    'ament_index_python': 'ament_index_python', 'builtin_interfaces': 'builtin_interfaces',
    'diagnostic_msgs': 'diagnostic_msgs', 'geometry_msgs': 'geometry_msgs',
    'launch': 'launch', 'launch_ros': 'launch_ros', 'rcl_interfaces': 'rcl_interfaces',
    'rclpy': 'rclpy', 'rosgraph_msgs': 'rosgraph_msgs', 'sensor_msgs': 'sensor_msgs',
    'std_msgs': 'std_msgs',
    'cv2': 'python3-opencv', 'matplotlib': 'python3-matplotlib', 'numpy': 'python3-numpy',
    'yaml': 'python3-yaml', 'zstandard': 'python3-zstandard', 'lz4': 'python3-lz4',
    'pytest': 'python3-pytest', 'pinocchio': 'pinocchio', 'mujoco': 'python3-mujoco-pip',
    'psutil': 'python3-psutil', 'OpenGL': 'python3-opengl',
}
# Installed from PyPI only (no rosdep key in rosdistro): name on PyPI.
PIP_ONLY = {'mcap': 'mcap', 'rosbags': 'rosbags', 'mcap_ros2': 'mcap-ros2-support',
            'pyinstrument': 'pyinstrument'}
# Tools of this workspace's venv (requirements-dev.txt), not of a ROS install: allowed in
# tests and in the benchmarks' package only.
DEV_ONLY = {'mcap_ros2', 'pyinstrument'}
DEV_PACKAGES = {'bench_pkg'}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding='utf-8'), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split('.')[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split('.')[0])
    return names


def _declared(pkg: str) -> tuple[set[str], set[str]]:
    xml = ET.parse(ROOT / pkg / 'package.xml').getroot()
    run = {e.text.strip() for tag in ('depend', 'exec_depend') for e in xml.iter(tag)}
    test = {e.text.strip() for e in xml.iter('test_depend')}
    return run, test


def _needed(pkg: str, files: list[Path]) -> dict[str, list[str]]:
    own = {pkg}
    needed: dict[str, list[str]] = {}
    for path in files:
        for name in _imports(path) - own:
            if name in sys.stdlib_module_names or name == '__future__':
                continue
            needed.setdefault(name, []).append(str(path.relative_to(ROOT)))
    return needed


def _key(name: str) -> str | None:
    if name in PACKAGES:
        return name
    return ROSDEP_KEYS.get(name)


def _local_test_modules(pkg: str) -> set[str]:
    return {p.stem for p in (ROOT / pkg / 'test').glob('*.py')}


@pytest.mark.parametrize('pkg', PACKAGES)
def test_code_imports_are_exec_dependencies(pkg: str) -> None:
    files = sorted((ROOT / pkg / pkg).rglob('*.py')) + sorted((ROOT / pkg).glob('launch/*.py'))
    run, _ = _declared(pkg)
    missing, unknown = [], []
    for name, where in sorted(_needed(pkg, files).items()):
        key = _key(name)
        if key is None and name in PIP_ONLY and (name not in DEV_ONLY or pkg in DEV_PACKAGES):
            continue  # checked against the pip requirements below
        if key is None:
            unknown.append(f'{name} ({where[0]})')
        elif key not in run:
            missing.append(f'{key} (import {name} in {where[0]})')
    assert not unknown, f'{pkg}: imports with no known rosdep key or pip entry: {unknown}'
    assert not missing, f'{pkg}/package.xml lacks <exec_depend> for: {missing}'


@pytest.mark.parametrize('pkg', PACKAGES)
def test_test_imports_are_test_dependencies(pkg: str) -> None:
    files = sorted((ROOT / pkg / 'test').rglob('*.py'))
    run, test = _declared(pkg)
    local = _local_test_modules(pkg) | {'conftest'}
    missing = []
    for name, where in sorted(_needed(pkg, files).items()):
        if name in local or name in PIP_ONLY:
            continue
        key = _key(name)
        assert key is not None, f'{pkg}: test import {name} ({where[0]}) has no known key'
        if key not in run | test:
            missing.append(f'{key} (import {name} in {where[0]})')
    assert not missing, f'{pkg}/package.xml lacks <test_depend> for: {missing}'


def test_pip_only_imports_are_pinned_requirements() -> None:
    def names(path: Path) -> set[str]:
        return {line.split('==')[0].split('[')[0].strip().lower()
                for line in path.read_text().splitlines()
                if line.strip() and not line.startswith('#')}

    venv = names(ROOT / 'requirements.txt') | names(ROOT / 'requirements-dev.txt')
    docker = names(ROOT / 'docker' / 'requirements-docker.txt')
    for module, dist in PIP_ONLY.items():
        assert dist in venv, f'{dist} (import {module}) is not pinned in requirements*.txt'
        if module not in DEV_ONLY:
            assert dist in docker, f'{dist} (import {module}) is not in requirements-docker.txt'


def test_the_checker_sees_imports_inside_functions(tmp_path: Path) -> None:
    src = tmp_path / 'mod.py'
    src.write_text('import os\n\ndef f():\n    import numpy\n    from cv2 import imread\n'
                   'from . import sibling\n')
    assert _imports(src) == {'os', 'numpy', 'cv2'}
