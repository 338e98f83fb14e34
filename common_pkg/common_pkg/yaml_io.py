"""
YAML input with a bound on nesting: one loader for scenarios, params files and bag metadata.

A deeply nested file (hundreds of levels) would otherwise end in a RecursionError traceback
from PyYAML; here it is a `YamlInputError` that names the file. The C loader is used when
PyYAML has it (several times faster on bag metadata).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from common_pkg.errors import YamlInputError
import yaml

try:
    _LOADER: type = yaml.CSafeLoader
except AttributeError:  # PyYAML built without libyaml
    _LOADER = yaml.SafeLoader

MAX_DEPTH = 64


def _depth(data: Any) -> int:
    deepest, stack = 0, [(data, 1)]
    while stack:
        node, level = stack.pop()
        if isinstance(node, dict):
            children = list(node.values())
        elif isinstance(node, list):
            children = node
        else:
            continue
        deepest = max(deepest, level)
        stack.extend((c, level + 1) for c in children)
    return deepest


def loads_yaml(text: str | bytes, source: str = '<string>', max_depth: int = MAX_DEPTH) -> Any:
    """
    Parse YAML text with the safe loader, refusing nesting deeper than `max_depth`.

    :raises YamlInputError: not YAML, or nested too deeply; the message names `source`.
    """
    try:
        data = yaml.load(text, Loader=_LOADER)  # noqa: S506 - a safe loader
    except RecursionError:
        raise YamlInputError(f'{source}: YAML nested too deeply (more than {max_depth} '
                             'levels)') from None
    except yaml.YAMLError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else 'invalid YAML'
        raise YamlInputError(f'{source}: not valid YAML ({first})') from None
    if _depth(data) > max_depth:
        raise YamlInputError(f'{source}: YAML nested too deeply (more than {max_depth} levels)')
    return data


def load_yaml(path: str | Path, max_depth: int = MAX_DEPTH) -> Any:
    """
    Read and parse a YAML file (see `loads_yaml`).

    :raises YamlInputError: missing, unreadable, not UTF-8, not YAML, or nested too deeply.
    """
    try:
        text = Path(path).read_bytes()
    except FileNotFoundError:
        raise YamlInputError(f'file not found: {path}') from None
    except IsADirectoryError:
        raise YamlInputError(f'{path} is a folder, not a YAML file') from None
    except OSError as exc:
        raise YamlInputError(f'cannot read {path}: {exc.strerror or exc}') from None
    try:
        decoded = text.decode('utf-8')
    except UnicodeDecodeError:
        raise YamlInputError(f'{path}: not UTF-8 text') from None
    return loads_yaml(decoded, str(path), max_depth)
