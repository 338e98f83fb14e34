"""
Message definitions and type hashes of ROS 2 message types, read from the installed files.

`message_definition` returns the full concatenated ``ros2msg`` text exactly as rosbag2's MCAP
storage plugin writes it into a schema record: the type's own ``.msg`` text, then every
dependency once, depth first, in sorted order, each after a line of 80 ``=`` and a line
``MSG: pkg/Name`` (the name as spelled in the referring ``.msg`` file).

`type_hash` returns the RIHS01 type hash that rosidl stores beside the ``.msg`` file in
``share/<pkg>/msg/<Name>.json`` (Iron and later), as rosbag2 writes it to ``topic_type_hash``.
"""
from functools import lru_cache
import json
from pathlib import Path
import re
from typing import Set

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from bag_pkg.errors import MessageDefinitionError

# A type name 'pkg/Name' or 'pkg/msg/Name' (rosbag2's PACKAGE_TYPENAME_REGEX).
_TYPE_NAME_RE = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/((?:msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$')
# The field type at the start of a .msg line, as rosbag2's MSG_FIELD_TYPE_REGEX matches it.
_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})
_DELIMITER = '=' * 80 + '\n'
_MAX_DEPTH = 50


def _split_type_name(type_name: str) -> tuple:
    """Split 'pkg/msg/Name' or 'pkg/Name' into (pkg, namespace, Name)."""
    match = _TYPE_NAME_RE.match(type_name)
    if match is None:
        raise MessageDefinitionError(
            f'message type name {type_name!r} is not of the form pkg/msg/Name')
    return match.group(1), (match.group(2) or 'msg/').rstrip('/'), match.group(3)


def _interface_file(type_name: str, suffix: str) -> Path:
    """Return the installed interface file of a type, e.g. share/pkg/msg/Name.msg."""
    package, namespace, name = _split_type_name(type_name)
    try:
        share = Path(get_package_share_directory(package))
    except (PackageNotFoundError, ValueError):
        raise MessageDefinitionError(
            f'package {package!r} of message type {type_name!r} is not installed '
            '(not in the ament index)') from None
    path = share / namespace / f'{name}{suffix}'
    if not path.is_file():
        raise MessageDefinitionError(f'no {suffix} file for message type {type_name!r}: {path}')
    return path


@lru_cache(maxsize=None)
def _msg_text(type_name: str) -> str:
    """Return the text of the installed .msg file of a type."""
    return _interface_file(type_name, '.msg').read_text(encoding='utf-8')


def msg_dependencies(text: str, package: str) -> Set[str]:
    """
    Return the non-primitive field types a .msg text refers to.

    Unqualified names get the package of the referring file, as in rosbag2.
    """
    dependencies = set()
    for match in _FIELD_TYPE_RE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVE_TYPES:
            continue
        dependencies.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return dependencies


@lru_cache(maxsize=None)
def message_definition(type_name: str) -> str:
    """
    Return the full concatenated ros2msg definition of a message type.

    :param type_name: e.g. 'sensor_msgs/msg/Image'
    :raises MessageDefinitionError: the type or one of its dependencies is not installed
    """
    seen: Set[str] = set()

    def append_recursive(name: str, depth: int) -> str:
        if depth <= 0:
            raise MessageDefinitionError(
                f'definition of {type_name!r} nests deeper than {_MAX_DEPTH} levels')
        text = _msg_text(name)
        result = text
        for dependency in sorted(msg_dependencies(text, _split_type_name(name)[0])):
            if dependency in seen:
                continue
            seen.add(dependency)
            result += '\n' + _DELIMITER + f'MSG: {dependency}\n'
            result += append_recursive(dependency, depth - 1)
        return result

    return append_recursive(type_name, _MAX_DEPTH)


@lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """
    Return the RIHS01 type hash of a message type, e.g. 'RIHS01_d31d41...'.

    :raises MessageDefinitionError: the type's .json type description is not installed
    """
    package, namespace, name = _split_type_name(type_name)
    full_name = f'{package}/{namespace}/{name}'
    path = _interface_file(type_name, '.json')
    try:
        description = json.loads(path.read_text(encoding='utf-8'))
        for entry in description['type_hashes']:
            if entry['type_name'] == full_name:
                return str(entry['hash_string'])
    except (ValueError, KeyError, TypeError) as err:
        raise MessageDefinitionError(f'unreadable type description {path}: {err}') from None
    raise MessageDefinitionError(f'{path} holds no type hash for {full_name}')
