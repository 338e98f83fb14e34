"""Check the workspace layout that colcon, ros2 run and the launch scripts rely on."""
import configparser
from pathlib import Path
import xml.etree.ElementTree as ET

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.parent.name for p in ROOT.glob('*/package.xml'))


@pytest.mark.parametrize('pkg', PACKAGES)
def test_ament_python_package_layout(pkg):
    base = ROOT / pkg
    xml = ET.parse(base / 'package.xml').getroot()
    assert xml.get('format') == '3'
    assert xml.findtext('name') == pkg
    assert xml.find('export/build_type').text == 'ament_python'
    assert (base / 'resource' / pkg).is_file()
    assert (base / pkg / '__init__.py').is_file()
    cfg = configparser.ConfigParser()
    cfg.read(base / 'setup.cfg')
    assert cfg['develop']['script_dir'] == f'$base/lib/{pkg}'
    assert cfg['install']['install_scripts'] == f'$base/lib/{pkg}'


def test_every_package_is_set_up_and_tested():
    common = (ROOT / 'launch_scripts' / '_common.sh').read_text()
    ini = (ROOT / 'pytest.ini').read_text()
    assert {'bag_pkg', 'common_pkg', 'sim_pkg', 'tracker_pkg', 'validation_pkg'} <= set(PACKAGES)
    for pkg in PACKAGES:
        assert pkg in common.split('PKGS=(')[1].split(')')[0], f'{pkg} not in setup_env PKGS'
        assert f'{pkg}/test' in ini, f'{pkg}/test not in pytest.ini testpaths'


def test_top_level_layout():
    for name in ('launch_scripts', 'test', 'docker', 'README.md', '.ci/run', '.gitignore',
                 'LICENSE'):
        assert (ROOT / name).exists(), name
    for script in ('setup_env', 'run_tests'):
        assert (ROOT / 'launch_scripts' / script).stat().st_mode & 0o111, script
