"""foxglove_params: parameter names and values between ROS and Foxglove (messages only)."""

from __future__ import annotations

from typing import Any

from foxglove.websocket import ParameterType as FoxType
import pytest
from rcl_interfaces.msg import ParameterType, ParameterValue

from planar_robot.nodes.foxglove_params import (
    ParameterRefused,
    full_name,
    split_name,
    to_foxglove,
    to_ros,
)


@pytest.mark.parametrize(('node', 'param'), [
    ('/diffdrive_sim', 'max_wheel_speed'), ('/robot2/diffdrive_sim', 'initial_pose'),
    ('/n', 'qos_overrides./tf.publisher.depth')])  # dots in the parameter name stay in it
def test_names_are_node_dot_parameter(node: str, param: str) -> None:
    assert split_name(full_name(node, param)) == (node, param)
    assert full_name(node, param) == f'{node}.{param}'


@pytest.mark.parametrize('name', ['diffdrive_sim.x', '/diffdrive_sim', '/diffdrive_sim.'])
def test_other_names_are_refused(name: str) -> None:
    with pytest.raises(ValueError, match='is not /node.parameter'):
        split_name(name)


def value(kind: int, field: str, native: Any) -> ParameterValue:
    v = ParameterValue(type=kind)
    setattr(v, field, native)
    return v


@pytest.mark.parametrize(('ros', 'native', 'hint'), [
    (value(ParameterType.PARAMETER_BOOL, 'bool_value', True), True, None),
    (value(ParameterType.PARAMETER_INTEGER, 'integer_value', 7), 7, None),
    (value(ParameterType.PARAMETER_DOUBLE, 'double_value', 1.0), 1.0, FoxType.Float64),
    (value(ParameterType.PARAMETER_STRING, 'string_value', 'odom'), 'odom', None),
    (value(ParameterType.PARAMETER_DOUBLE_ARRAY, 'double_array_value', [5.0, -7.0]),
     [5.0, -7.0], FoxType.Float64Array),
    (value(ParameterType.PARAMETER_INTEGER_ARRAY, 'integer_array_value', [0, 0]), [0, 0], None),
    (value(ParameterType.PARAMETER_STRING_ARRAY, 'string_array_value', ['a']), ['a'], None),
    (value(ParameterType.PARAMETER_BOOL_ARRAY, 'bool_array_value', [True]), [True], None),
    (value(ParameterType.PARAMETER_BYTE_ARRAY, 'byte_array_value', [b'\x01', b'\xff']),
     b'\x01\xff', FoxType.ByteArray),
])
def test_values_round_trip(ros: ParameterValue, native: Any, hint: FoxType | None) -> None:
    fox = to_foxglove('/n.p', ros)
    assert (fox.name, fox.get_value(), fox.type) == ('/n.p', native, hint)
    assert to_ros(fox.get_value(), fox.type, ros.type) == ros


def test_an_integer_set_on_a_double_stays_a_double() -> None:
    """The app sends 1 for 1.0: the parameter's known type decides."""
    assert to_ros(1, None, ParameterType.PARAMETER_DOUBLE) == value(
        ParameterType.PARAMETER_DOUBLE, 'double_value', 1.0)
    assert to_ros([1, 2], None, ParameterType.PARAMETER_DOUBLE_ARRAY) == value(
        ParameterType.PARAMETER_DOUBLE_ARRAY, 'double_array_value', [1.0, 2.0])
    assert to_ros(1, None, None) == value(ParameterType.PARAMETER_INTEGER, 'integer_value', 1)


def test_a_mixed_array_is_refused() -> None:
    with pytest.raises(ParameterRefused, match='not an array of one ROS type'):
        to_ros([1, 'a'], None, None)
