"""The node kit on a real node in a private rclpy context: declaring, coercing, refusing."""
from typing import Iterator

from common_pkg.errors import ParameterError
from common_pkg.node_kit import (declare_parameters, refuse_parameter_changes,
                                 unknown_parameter_overrides)
from common_pkg.params import ParamSpec
import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

pytestmark = pytest.mark.ros

SPECS = (
    ParamSpec('duration_s', 0.0, 'sim time', 0.0, 100.0),
    ParamSpec('seed', -1, 'seed', -1, 1000),
    ParamSpec('method', 'fast', 'method', choices=('fast', 'paper')),
    ParamSpec('band_rgb', [-1.0, -1.0, -1.0], 'colour', -1.0, 1.0, length=3),
)


@pytest.fixture
def context() -> Iterator[Context]:
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def _node(context: Context, **overrides: object) -> Node:
    params = [Parameter(k, value=v) for k, v in overrides.items()]
    return Node('kit_test', context=context, parameter_overrides=params)


def test_defaults_and_coerced_overrides(context: Context) -> None:
    node = _node(context, duration_s=5, band_rgb=[0, 1, 0], bogus=3)
    try:
        values = declare_parameters(node, SPECS)
        assert values == {'duration_s': 5.0, 'seed': -1, 'method': 'fast',
                          'band_rgb': [0.0, 1.0, 0.0]}
        assert node.get_parameter('duration_s').value == 5.0
        desc = node.describe_parameter('duration_s')
        assert desc.description == 'sim time'
        assert desc.floating_point_range[0].to_value == 100.0
        assert node.describe_parameter('method').additional_constraints == 'one of: fast, paper'
        assert unknown_parameter_overrides(node) == ['bogus']
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name, value', [('duration_s', -1.0), ('seed', 'x'),
                                         ('method', 'slow'), ('band_rgb', [0.0, 1.0])])
def test_bad_values_name_the_parameter(context: Context, name: str, value: object) -> None:
    node = _node(context, **{name: value})
    try:
        with pytest.raises(ParameterError, match=f'parameter {name} = '):
            declare_parameters(node, SPECS)
    finally:
        node.destroy_node()


def test_changes_are_refused_with_a_reason(context: Context) -> None:
    node = _node(context)
    try:
        declare_parameters(node, SPECS)
        refuse_parameter_changes(node, [s.name for s in SPECS])
        result = node.set_parameters([Parameter('seed', value=3)])[0]
        assert not result.successful
        assert 'reads its parameters once at start-up' in result.reason
        assert node.get_parameter('seed').value == -1
    finally:
        node.destroy_node()
