"""``rths param``: get, set and list a running node's parameters, as ``ros2 param`` does.

A client of the standard ``rcl_interfaces`` parameter services (``/NODE/get_parameters``,
``/NODE/set_parameters``, ...), so it works on any ROS 2 node, and ``ros2 param`` works on ours.
A value is read as YAML (``fir``, ``200``, ``32.0``, ``true``); a whole number given for a
float parameter is sent as a float. A refused change prints the node's reason and exits 1.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import yaml

from rths_msgs_py.errors import ExitCode, RthsError
from rths_msgs_py.files import load_yaml

TIMEOUT_S = 10.0


class ParamToolError(RthsError):
    """Why the tool stops: the message to print and the exit code."""

    def __init__(self, message: str, code: int = ExitCode.REFUSED) -> None:
        super().__init__(message)
        self.code = code


class _Session:
    """A short-lived node with a parameter client of ``target``."""

    def __init__(self, target: str) -> None:
        import rclpy
        from rclpy.parameter_client import AsyncParameterClient

        self._rclpy = rclpy
        self.target = target
        self.node = rclpy.create_node('rths_param')
        self.client = AsyncParameterClient(self.node, target)
        if not self.client.wait_for_services(timeout_sec=TIMEOUT_S):
            msg = f'node {target!r} not found (no parameter services)'
            raise ParamToolError(msg)

    def call(self, future: Any) -> Any:
        self._rclpy.spin_until_future_complete(self.node, future, timeout_sec=TIMEOUT_S)
        if not future.done():
            msg = f'{self.target}: no answer within {TIMEOUT_S:g} s'
            raise ParamToolError(msg)
        return future.result()

    def type_of(self, name: str) -> int:
        from rcl_interfaces.msg import ParameterType

        types = self.call(self.client.get_parameter_types([name])).types
        if not types or types[0] == ParameterType.PARAMETER_NOT_SET:
            msg = f'{self.target} has no parameter {name!r}'
            raise ParamToolError(msg)
        return int(types[0])


def _parse(text: str, kind: int) -> Any:
    """The value ``rths param set`` sends: YAML, with a whole number widened for a float."""
    from rcl_interfaces.msg import ParameterType

    try:
        value = load_yaml(text)
    except yaml.YAMLError:
        value = text
    if kind == ParameterType.PARAMETER_DOUBLE and isinstance(value, int):
        value = float(value)
    return '' if value is None else value


def _act(session: _Session, args: argparse.Namespace) -> str:
    from rclpy.parameter import Parameter, parameter_value_to_python

    if args.action == 'list':
        return '\n'.join(sorted(session.call(session.client.list_parameters()).result.names))
    if not args.name:
        msg = f'rths param {args.action}: give the parameter name'
        raise ParamToolError(msg)
    kind = session.type_of(args.name)
    if args.action == 'get':
        value = session.call(session.client.get_parameters([args.name])).values[0]
        return str(parameter_value_to_python(value))
    if args.value is None:
        msg = 'rths param set: give the value'
        raise ParamToolError(msg)
    value = _parse(args.value, kind)
    try:
        parameter = Parameter(args.name, value=value)
    except TypeError as err:
        msg = f'{args.name}: {err}'
        raise ParamToolError(msg) from None
    (result,) = session.call(session.client.set_parameters([parameter])).results
    if not result.successful:
        raise ParamToolError(f'refused: {result.reason}', ExitCode.FAILED)
    return f'set {args.node} {args.name} = {value!r}'


def run_param(args: argparse.Namespace) -> int:
    """``rths param get|set|list NODE [NAME [VALUE]]``."""
    import rclpy

    rclpy.init()
    session = None
    try:
        session = _Session(args.node)
        print(_act(session, args))
    except ParamToolError as err:
        text = str(err)
        print(text if text.startswith('refused') else f'error: {text}', file=sys.stderr)
        return err.code
    finally:
        if session is not None:
            session.node.destroy_node()
        rclpy.shutdown()
    return ExitCode.OK


def configure(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``rths param``."""
    parser.add_argument('action', choices=('get', 'set', 'list'))
    parser.add_argument('node', help='node name, e.g. compensator')
    parser.add_argument('name', nargs='?', help='parameter name')
    parser.add_argument('value', nargs='?', help='new value (YAML: fir, 200, 32.0, true)')
    parser.set_defaults(func=run_param)
