"""
The node kit: parameters declared from specs, one policy for unknown names, one main runner.

Every node of the project uses it, so that they behave alike where a user meets them:

- `declare_parameters` declares each `ParamSpec` with a descriptor (description, range,
  choices), coerces the given value losslessly (``-p duration_s:=5`` is 5.0) and refuses a bad
  one with a `ParameterError` naming the parameter, the value and what is allowed;
- `warn_unknown_parameters` logs one warning naming every given but undeclared name (rclpy
  would ignore a misspelt ``-p`` or params-file name without a word);
- `refuse_parameter_changes` answers ``ros2 param set`` with why it cannot work (every node
  reads its parameters once, at start-up);
- `run_node` is the Jazzy ``main()``: init, build the node, spin, ``except (KeyboardInterrupt,
  ExternalShutdownException)``, ``finally: destroy_node(); try_shutdown()``; a known start-up
  error is one line on stderr and exit code 1.
"""
from __future__ import annotations

import os
import sys
import tempfile
from typing import Any, Callable, Iterable, Sequence

# Before rclpy: a SIGINT while the node starts is one line, not a traceback (see the module).
from common_pkg import startup_signals  # installs a handler on import
from common_pkg.errors import ParameterError, ProjectError
from common_pkg.params import check_value, ParamSpec, unknown_names_message
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

# Parameters rclpy itself owns: never reported as unknown.
_RCLPY_OWNED_PREFIXES = ('qos_overrides.',)
_RCLPY_OWNED = ('use_sim_time', 'start_type_description_service')


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """Return the ParameterDescriptor of a spec (description, range, choices)."""
    d = ParameterDescriptor(description=spec.description)
    if spec.choices is not None:
        d.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    elif spec.length is not None:
        d.additional_constraints = f'exactly {spec.length} values'
    kind = spec.element_type
    if spec.min_value is None or spec.max_value is None or kind is bool:
        return d
    if kind is int:
        d.integer_range = [IntegerRange(from_value=int(spec.min_value),
                                        to_value=int(spec.max_value), step=0)]
    elif kind is float:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.min_value),
                                                     to_value=float(spec.max_value),
                                                     step=0.0)]
    return d


def declare_parameters(node: Node, specs: Iterable[ParamSpec]) -> dict[str, Any]:
    """
    Declare every spec on the node and return the values in force, checked.

    The value given on the command line or in a params file is checked by the spec (with its
    lossless coercion) before rclpy sees it, so every bad value gets the same message.

    :raises ParameterError: naming the first bad parameter, its value and what is allowed.
    """
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    values: dict[str, Any] = {}
    for spec in specs:
        given = overrides.get(spec.name)
        value = check_value(spec, given.value) if given is not None else spec.default
        try:
            node.declare_parameter(spec.name, value, descriptor(spec), ignore_override=True)
        except ParameterException as exc:
            raise ParameterError(f'parameter {spec.name} = {value!r} is invalid ({exc}): '
                                 f'allowed {spec.allowed()}') from None
        values[spec.name] = node.get_parameter(spec.name).value
        if spec.is_list:
            values[spec.name] = list(values[spec.name])
    return values


def unknown_parameter_overrides(node: Node) -> list[str]:
    """Return the names given to the node (-p, params files) that it never declared, sorted."""
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    return sorted(name for name in overrides
                  if not node.has_parameter(name) and name not in _RCLPY_OWNED
                  and not name.startswith(_RCLPY_OWNED_PREFIXES))


def warn_unknown_parameters(node: Node) -> list[str]:
    """Log one warning naming the unknown parameters and the known ones; return the names."""
    unknown = unknown_parameter_overrides(node)
    if unknown:
        known = [n for n in node._parameters if n not in _RCLPY_OWNED]
        node.get_logger().warning(unknown_names_message(unknown, known))
    return unknown


def refuse_parameter_changes(node: Node, names: Iterable[str]) -> None:
    """Refuse ``ros2 param set`` on these names: the node reads them once, at start-up."""
    owned = frozenset(names)
    node_name = node.get_name()

    def callback(params: list[Any]) -> SetParametersResult:
        hit = [p.name for p in params if p.name in owned]
        if not hit:
            return SetParametersResult(successful=True)
        return SetParametersResult(
            successful=False,
            reason=f'{node_name} reads its parameters once at start-up: restart it to change '
                   f'{", ".join(hit)}')

    node.add_on_set_parameters_callback(callback)


def init_rclpy(args: Sequence[str] | None) -> str | None:
    """
    Call rclpy.init; on failure return one line saying why, with rcl's own log lines held back.

    rcl prints its own error line before rclpy raises (e.g. for '-p name:=' without a value);
    the user gets one clear line instead.
    """
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            rclpy.init(args=args)
            error = None
        except Exception as exc:  # noqa: BLE001 - RCLError and friends: report, exit 1
            error = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        if error is None:
            held.seek(0)
            sys.stderr.write(held.read().decode(errors='replace'))
    return error


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def run_node(make_node: Callable[[], Node], args: Sequence[str] | None = None, *,
             name: str,
             spin: Callable[[Node, SingleThreadedExecutor], int | None] | None = None,
             finish: Callable[[Node], int | None] | None = None) -> int:
    """
    Run a node in the Jazzy form and return the process exit code.

    :param make_node: builds the node (after rclpy.init); a `ProjectError` or rclpy
        `ParameterException` it raises is a start-up error: one line on stderr, exit code 1.
    :param args: the command line (None: sys.argv).
    :param name: the executable's name, first on every line it prints.
    :param spin: how to spin (default: until shutdown); its int result is the exit code.
    :param finish: called once after spinning, before the node is destroyed, also after a
        signal (e.g. the recorder finishes its bag); its int result, if any, replaces the
        exit code when it is not 0.
    """
    error = init_rclpy(args)
    startup_signals.started()
    if error is not None:
        print(f'{name}: invalid command line: {error.removesuffix(".")}', file=sys.stderr)
        return 1
    node = None
    code = 0
    try:
        # The executor first: created after a signal has shut the context down, rclpy's
        # executor fails in its constructor and prints an ignored error from __del__.
        with startup_signals.deferred_sigint():
            executor = SingleThreadedExecutor()
        node = make_node()
        if spin is None:
            rclpy.spin(node, executor=executor)
        else:
            code = spin(node, executor) or 0
    except (ProjectError, ParameterException) as exc:
        print(f'{name}: error: {_first_line(exc)}', file=sys.stderr)
        code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # also a Ctrl-C during start-up: no traceback
    except Exception:
        # A signal shut the context down while the executor was between waits: rclpy then
        # raises RCLError ('context is not valid') instead of ExternalShutdownException.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            if finish is not None:
                code = finish(node) or code
            node.destroy_node()
        try:
            rclpy.try_shutdown()
        except Exception:
            # rclpy's SIGINT handler may shut the context down between try_shutdown's check
            # and its shutdown (a signal while the node stops): rcl then raises RCLError
            # 'rcl_shutdown already called' (seen once with two suites loading 2 cores).
            if rclpy.ok():
                raise
    return code
