"""
Check what can be checked of docker/Dockerfile without a Docker engine.

Its base image, that every file it copies exists, that its commands name the contract's
executables and the launch file, and that its PyPI pins match the venv's.
"""
from pathlib import Path
import re
import shlex

ROOT = Path(__file__).resolve().parents[1]
DOCKERFILE = ROOT / 'docker' / 'Dockerfile'


def _instructions() -> list[tuple[str, str]]:
    text = re.sub(r'\\\n', ' ', DOCKERFILE.read_text())
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith('#'):
            word, _, rest = line.partition(' ')
            out.append((word.upper(), rest.strip()))
    return out


def test_base_image_is_official_ros_jazzy():
    froms = [rest for word, rest in _instructions() if word == 'FROM']
    assert len(froms) == 1
    assert re.fullmatch(r'ros:jazzy(-ros-base|-ros-core|-perception)?', froms[0]), froms[0]


def test_every_copied_file_exists():
    copies = [shlex.split(rest) for word, rest in _instructions() if word == 'COPY']
    assert copies
    for args in copies:
        for src in args[:-1]:
            assert (ROOT / src).exists(), src


def test_it_builds_with_colcon_and_runs_the_contract_commands():
    text = ' '.join(rest for _, rest in _instructions())
    assert 'colcon build' in text
    assert 'ros2 launch validation_pkg pipeline.launch.py' in text
    assert 'ros2 run validation_pkg score_bag' in text
    assert (ROOT / 'validation_pkg' / 'launch' / 'pipeline.launch.py').is_file()
    # Every package but the benchmarks is in the image.
    for pkg in sorted(p.parent.name for p in ROOT.glob('*/package.xml')):
        if pkg != 'bench_pkg':
            assert f'COPY {pkg} /ws/src/{pkg}' in DOCKERFILE.read_text()


def test_pypi_pins_match_the_venv():
    def pins(path: Path) -> dict[str, str]:
        out = {}
        for line in path.read_text().splitlines():
            line = line.split('#')[0].strip()
            if '==' in line:
                name, version = line.split('==')
                out[re.sub(r'\[.*\]', '', name).lower()] = version
        return out
    venv = pins(ROOT / 'requirements.txt')
    docker = pins(ROOT / 'docker' / 'requirements-docker.txt')
    assert docker
    for name, version in docker.items():
        assert venv.get(name) == version, name
