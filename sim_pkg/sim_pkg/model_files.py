"""Locate sim_pkg's installed data files (model, scenarios, config) through the ament index."""
from __future__ import annotations

from pathlib import Path

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from sim_pkg.errors import ModelError, ScenarioError

PACKAGE = 'sim_pkg'
SCENE_MODEL_FILE = 'dvrk_scene.xml'


def share_dir() -> Path:
    """Return the installed share folder of sim_pkg."""
    try:
        return Path(get_package_share_directory(PACKAGE))
    except PackageNotFoundError as exc:
        raise ModelError(f'package {PACKAGE} is not in the ament index (run '
                         f'launch_scripts/setup_env): {exc}') from exc


def scene_model_path() -> Path:
    """Return the path of the MJCF scene model (MuJoCo and Pinocchio load this file)."""
    path = share_dir() / 'models' / SCENE_MODEL_FILE
    if not path.is_file():
        raise ModelError(f'scene model not found: {path}')
    return path


def scenarios_dir() -> Path:
    """Return the folder of the built-in scenarios."""
    return share_dir() / 'scenarios'


def scenario_names() -> list[str]:
    """Return the names of the built-in scenarios, sorted."""
    return sorted(p.stem for p in scenarios_dir().glob('*.yaml'))


def scenario_path(name_or_path: str) -> Path:
    """
    Return the file of a scenario given by built-in name or by path.

    A value ending in .yaml/.yml or containing a path separator is taken as a path.
    """
    if name_or_path.endswith(('.yaml', '.yml')) or '/' in name_or_path:
        path = Path(name_or_path).expanduser()
        if not path.is_file():
            raise ScenarioError(f'scenario file not found: {path}')
        return path
    path = scenarios_dir() / f'{name_or_path}.yaml'
    if not path.is_file():
        raise ScenarioError(f'unknown scenario {name_or_path!r} (built-in: '
                            f'{", ".join(scenario_names()) or "none"})')
    return path


def config_path(node_name: str) -> Path:
    """Return the default parameter file of a node, <share>/config/<node>.yaml."""
    return share_dir() / 'config' / f'{node_name}.yaml'
