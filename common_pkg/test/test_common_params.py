"""ParamSpec: coercion, ranges, choices, lists, unknown names; all without a graph."""
from common_pkg.errors import ParameterError
from common_pkg.params import check_value, check_values, ParamSpec, unknown_names_message
import pytest


def test_float_takes_an_int_and_refuses_non_finite() -> None:
    spec = ParamSpec('duration_s', 0.0, 'sim time', 0.0, 10.0)
    assert check_value(spec, 5) == 5.0 and isinstance(check_value(spec, 5), float)
    for bad in (float('nan'), float('inf'), True, '5', 10.5, -0.1):
        with pytest.raises(ParameterError, match=r'parameter duration_s = .* allowed a number '
                                                 r'in \[0, 10\]'):
            check_value(spec, bad)


def test_int_takes_an_integral_float_only() -> None:
    spec = ParamSpec('seed', -1, 'seed', -1, 100)
    assert check_value(spec, 7.0) == 7 and isinstance(check_value(spec, 7.0), int)
    for bad in (7.5, False, 101, -2, 'x'):
        with pytest.raises(ParameterError, match='parameter seed = '):
            check_value(spec, bad)


def test_bool_and_choices() -> None:
    flag = ParamSpec('publish_overlay', True, 'overlay')
    assert check_value(flag, False) is False
    with pytest.raises(ParameterError, match='a boolean'):
        check_value(flag, 1)
    method = ParamSpec('method', 'fast', 'method', choices=('fast', 'paper'))
    assert check_value(method, 'paper') == 'paper'
    with pytest.raises(ParameterError, match='allowed one of fast, paper'):
        check_value(method, 'slow')


def test_float_list_of_ints_and_length() -> None:
    spec = ParamSpec('band_rgb', [-1.0, -1.0, -1.0], 'colour', -1.0, 1.0, length=3)
    assert check_value(spec, [0, 1, 0]) == [0.0, 1.0, 0.0]
    for bad in ([0.0, 1.0], [0.0, 2.0, 0.0], 'red', [0.0, 'x', 1.0], []):
        with pytest.raises(ParameterError, match=r'allowed a list of 3 numbers in \[-1, 1\]'):
            check_value(spec, bad)


def test_a_spec_whose_default_breaks_its_rules_is_refused() -> None:
    with pytest.raises(ParameterError):
        ParamSpec('rate_hz', -5.0, 'rate', 0.0, 10.0)
    with pytest.raises(ValueError, match='empty list'):
        ParamSpec('topics', [], 'topics')


def test_check_values_fills_defaults_and_returns_unknown_names() -> None:
    specs = (ParamSpec('a', 1, 'a', 0, 10), ParamSpec('b', 'x', 'b'))
    values, unknown = check_values(specs, {'a': 3, 'bb': 1, 'zz': 2})
    assert values == {'a': 3, 'b': 'x'}
    assert unknown == ['bb', 'zz']
    assert unknown_names_message(unknown, ['b', 'a']) == \
        'unknown parameter(s) ignored: bb, zz (known: a, b)'
