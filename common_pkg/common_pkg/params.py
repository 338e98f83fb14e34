"""
One parameter spec for every node: description, range, choices, type coercion, checks.

Pure (no rclpy): a node declares its specs through `common_pkg.node_kit`, a tool that reads a
ROS 2 params file (``retrack_bag --params-file``) checks the same values with `check_values`,
and the tests check the rules without a graph. The type of a parameter is the type of its
default: bool, int, float, str, or a list of floats / ints / strs (never empty).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Iterable, Mapping, Sequence

from common_pkg.errors import ParameterError

_TYPE_WORDS = {bool: 'a boolean (true/false)', int: 'an integer', float: 'a number',
               str: 'a string'}
_PLURAL_WORDS = {bool: 'booleans', int: 'integers', float: 'numbers', str: 'strings'}


@dataclass(frozen=True)
class ParamSpec:
    """
    One declared parameter.

    :param name: the parameter's name.
    :param default: its default; its type is the parameter's type.
    :param description: one line for ``ros2 param describe`` and the docs.
    :param min_value: lowest allowed value (numbers, or each element of a number list).
    :param max_value: highest allowed value.
    :param choices: the allowed values of a string parameter.
    :param length: the required length of a list parameter.
    """

    name: str
    default: Any
    description: str
    min_value: float | None = None
    max_value: float | None = None
    choices: tuple[str, ...] | None = None
    length: int | None = None

    def __post_init__(self) -> None:
        """Refuse a spec whose default breaks its own rules (a programming error)."""
        if isinstance(self.default, (list, tuple)) and not self.default:
            raise ValueError(f'parameter {self.name}: an empty list default has no type')
        check_value(self, self.default)

    @property
    def element_type(self) -> type:
        """Return the type of the value, or of a list's elements."""
        if isinstance(self.default, (list, tuple)):
            return type(self.default[0])
        return type(self.default)

    @property
    def is_list(self) -> bool:
        """Return whether the parameter is a list."""
        return isinstance(self.default, (list, tuple))

    def allowed(self) -> str:
        """Return the allowed values, in words."""
        if self.choices is not None:
            return 'one of ' + ', '.join(self.choices)
        kind = self.element_type
        words = _TYPE_WORDS[kind]
        if self.is_list:
            count = f'{self.length} ' if self.length is not None else ''
            words = f'a list of {count}{_PLURAL_WORDS[kind]}'
        if self.min_value is not None and self.max_value is not None:
            return f'{words} in [{_number(self.min_value)}, {_number(self.max_value)}]'
        if self.min_value is not None:
            return f'{words} >= {_number(self.min_value)}'
        if self.max_value is not None:
            return f'{words} <= {_number(self.max_value)}'
        return words


def _number(value: float) -> str:
    # Short where that is exact (0.05, 1e+07), else every digit (2147483647, not 2.14748e+09).
    text = f'{value:g}'
    return text if float(text) == value else repr(value)


def _bad(spec: ParamSpec, value: Any, why: str = '') -> ParameterError:
    why = f' ({why})' if why else ''
    return ParameterError(f'parameter {spec.name} = {value!r} is invalid{why}: allowed '
                          f'{spec.allowed()}')


def _scalar(spec: ParamSpec, kind: type, value: Any, shown: Any) -> Any:
    if kind is bool:
        if not isinstance(value, bool):
            raise _bad(spec, shown)
        return value
    if kind is str:
        if not isinstance(value, str):
            raise _bad(spec, shown)
        if spec.choices is not None and value not in spec.choices:
            raise _bad(spec, shown)
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _bad(spec, shown)
    if kind is int:
        if isinstance(value, float):
            if not value.is_integer():
                raise _bad(spec, shown, 'not a whole number')
            value = int(value)
    else:
        value = float(value)  # '-p duration_s:=5' means 5.0
        if not math.isfinite(value):
            raise _bad(spec, shown, 'not finite')
    if spec.min_value is not None and value < spec.min_value:
        raise _bad(spec, shown, 'below the range')
    if spec.max_value is not None and value > spec.max_value:
        raise _bad(spec, shown, 'above the range')
    return value


def check_value(spec: ParamSpec, value: Any) -> Any:
    """
    Coerce a value to the spec's type where that is lossless, check it and return it.

    An int is taken for a float (``5`` is ``5.0``), an integral float for an int, a list of
    ints for a list of floats; anything else of the wrong type is refused.

    :raises ParameterError: naming the parameter, the value and what is allowed.
    """
    kind = spec.element_type
    if spec.is_list:
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
            raise _bad(spec, value)
        if spec.length is not None and len(value) != spec.length:
            raise _bad(spec, list(value), f'{len(value)} values')
        if not value:
            raise _bad(spec, list(value), 'empty')
        return [_scalar(spec, kind, v, list(value)) for v in value]
    return _scalar(spec, kind, value, value)


def check_values(specs: Sequence[ParamSpec], values: Mapping[str, Any]
                 ) -> tuple[dict[str, Any], list[str]]:
    """
    Check parameter values against their specs; missing ones take the defaults.

    :return: the checked values of every spec, and the names in `values` that no spec has
        (sorted), for the caller's unknown-name warning.
    :raises ParameterError: the first bad value.
    """
    by_name = {s.name: s for s in specs}
    checked = {s.name: check_value(s, values[s.name]) if s.name in values else
               (list(s.default) if s.is_list else s.default) for s in specs}
    unknown = sorted(n for n in values if n not in by_name)
    return checked, unknown


def unknown_names_message(unknown: Iterable[str], known: Iterable[str]) -> str:
    """Return the one warning line for misspelt or unknown parameter names."""
    return (f'unknown parameter(s) ignored: {", ".join(unknown)} (known: '
            f'{", ".join(sorted(known))})')
