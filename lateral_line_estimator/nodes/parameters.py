"""
Declare a node's parameters from one table: descriptors with ranges, read-only flags.

Every parameter is declared with a :class:`rcl_interfaces.msg.ParameterDescriptor`: its
description, an ``IntegerRange`` or ``FloatingPointRange`` when it has bounds (so
``ros2 param describe`` shows them and rclpy refuses a value outside them, at start and
at run time), and ``read_only`` unless a change on the running node takes effect
(``runtime``). A wrong type or an out-of-range value at start is a
:class:`ParameterError` (a ``ValueError``) whose one-line message names the parameter,
which ``run_node`` reports before exiting with code 1. Runtime parameters are applied
by a callback per name after rclpy has accepted the new value.
"""

import re
from typing import Callable, Dict, NamedTuple, Optional

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.parameter import Parameter


class ParameterError(ValueError):
    """A parameter of the wrong type or out of range; the message names it."""


class NodeParameter(NamedTuple):
    """
    One node parameter: name, default, description, inclusive bounds, when it applies.

    ``default`` is the value (its Python type gives the parameter's type; an empty list
    is a list of strings); ``bounds`` ``(lowest, highest)`` or None;
    ``runtime`` True when a change on the running node takes effect, else read-only.
    """

    name: str
    default: object
    description: str
    bounds: Optional[tuple] = None
    runtime: bool = False


_KIND = {bool: 'true or false', int: 'an integer', float: 'a floating-point number (e.g. 1.0)',
         str: 'a string'}
#: What rclpy's InvalidParameterTypeException says of the value it was given.
_GIVEN = re.compile(r"to '(?P<value>.*)' of type '(?P<type>\w+)'")
#: ... and its InvalidParameterValueException.
_OUT_OF_RANGE = re.compile(r'value \((?P<value>.*)\) for parameter')


def descriptor(parameter):
    """Return the ParameterDescriptor of a :class:`NodeParameter`."""
    result = ParameterDescriptor(description=parameter.description,
                                 read_only=not parameter.runtime)
    if parameter.bounds is not None:
        low, high = parameter.bounds
        if isinstance(parameter.default, float):
            result.floating_point_range = [FloatingPointRange(
                from_value=float(low), to_value=float(high), step=0.0)]
        else:
            result.integer_range = [IntegerRange(from_value=int(low), to_value=int(high),
                                                 step=0)]
        result.additional_constraints = f'from {low} to {high}'
    return result


def _declared_value(default):
    # An empty list says nothing of its element type; every such parameter here is a
    # list of strings.
    if isinstance(default, (list, tuple)) and not default:
        return Parameter.Type.STRING_ARRAY
    return list(default) if isinstance(default, tuple) else default


def _kind(default):
    if isinstance(default, (list, tuple)):
        return 'a list of strings' if not default else 'a list of numbers'
    return _KIND.get(type(default), type(default).__name__)


def declare_parameters(node, parameters, appliers: Optional[Dict[str, Callable]] = None):
    """
    Declare ``parameters`` (:class:`NodeParameter`) on ``node``; return {name: value}.

    ``appliers`` maps each runtime parameter's name to a callable taking its new value,
    called after rclpy accepted a change. Raises :class:`ParameterError` naming the
    parameter when an override has the wrong type or lies outside the bounds.
    """
    appliers = dict(appliers or {})
    runtime = {parameter.name for parameter in parameters if parameter.runtime}
    if runtime != set(appliers):
        raise ValueError(f'runtime parameters {sorted(runtime)} need one applier each, '
                         f'got {sorted(appliers)}')
    values = {}
    for parameter in parameters:
        try:
            values[parameter.name] = node.declare_parameter(
                parameter.name, _declared_value(parameter.default), descriptor(parameter)).value
        except InvalidParameterTypeException as error:
            given = _GIVEN.search(str(error))
            got = f", got {given['value']!r} ({given['type'].lower()})" if given else ''
            raise ParameterError(f'parameter {parameter.name} must be '
                                 f'{_kind(parameter.default)}{got}') from None
        except InvalidParameterValueException as error:
            if parameter.bounds is None:
                raise ParameterError(f'parameter {parameter.name}: {error}') from None
            given = _OUT_OF_RANGE.search(str(error))
            got = f", got {given['value']}" if given else ''
            low, high = parameter.bounds
            raise ParameterError(f'parameter {parameter.name} must be from {low} to {high}'
                                 f'{got}') from None
    if appliers:
        def apply(changed):
            for item in changed:
                if item.name in appliers:
                    appliers[item.name](item.value)
        node.add_post_set_parameters_callback(apply)
    return values
