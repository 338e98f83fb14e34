"""Stamp conversions and the depth-bounded YAML loader."""
from pathlib import Path
from types import SimpleNamespace

from common_pkg.errors import YamlInputError
from common_pkg.stamps import header_ns, ns_to_s, ns_to_stamp, stamp_to_ns
from common_pkg.yaml_io import load_yaml, loads_yaml
import pytest


@pytest.mark.parametrize('t_ns', [0, 1, 999_999_999, 1_000_000_000, 1_700_000_000_123_456_789])
def test_stamp_round_trip(t_ns: int) -> None:
    stamp = ns_to_stamp(t_ns)
    assert stamp.sec == t_ns // 10**9 and stamp.nanosec == t_ns % 10**9
    assert stamp_to_ns(stamp) == t_ns
    assert header_ns(SimpleNamespace(header=SimpleNamespace(stamp=stamp))) == t_ns


def test_ns_to_s() -> None:
    assert ns_to_s(1_500_000_000) == 1.5


def test_yaml_loads_and_bounds_depth(tmp_path: Path) -> None:
    assert loads_yaml('a: [1, {b: 2}]') == {'a': [1, {'b': 2}]}
    deep = '[' * 500 + ']' * 500
    with pytest.raises(YamlInputError, match='nested too deeply'):
        loads_yaml(deep, 'deep.yaml')
    with pytest.raises(YamlInputError, match='nested too deeply'):
        loads_yaml('[' * 70 + ']' * 70, 'deep.yaml')
    assert loads_yaml('[' * 60 + ']' * 60) is not None


def test_yaml_file_errors_are_one_line(tmp_path: Path) -> None:
    with pytest.raises(YamlInputError, match='file not found'):
        load_yaml(tmp_path / 'missing.yaml')
    with pytest.raises(YamlInputError, match='is a folder'):
        load_yaml(tmp_path)
    bad = tmp_path / 'bad.yaml'
    bad.write_bytes(b'a: [1, 2')
    with pytest.raises(YamlInputError, match='not valid YAML'):
        load_yaml(bad)
    binary = tmp_path / 'bin.yaml'
    binary.write_bytes(b'\xff\xfe\x00')
    with pytest.raises(YamlInputError, match='not UTF-8'):
        load_yaml(binary)
