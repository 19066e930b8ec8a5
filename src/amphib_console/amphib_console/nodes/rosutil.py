"""Helpers shared by the console's nodes: message classes by name, QoS from the graph,
checks of names and input files, signals."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
import contextlib
import importlib
import signal
from typing import Any

from rclpy.exceptions import NameValidationException
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.validate_full_topic_name import validate_full_topic_name
from rclpy.validate_namespace import validate_namespace
from rclpy.validate_node_name import validate_node_name

from amphib_console.errors import ConsoleError
from amphib_console.topics import STAMP_FIRST_FIELD_TYPES
from amphib_dynamics.mcap_bag import qos_yaml
from amphib_dynamics.scenario import ScenarioError, read_scenario_text
from amphib_dynamics.topic_names import resolve_topic

#: Upper end of every ``--timeout`` (a wait for the graph), s: the valid range is
#: (0, MAX_WAIT_S]; ``inf`` would never end and ``nan`` compares false to every deadline.
MAX_WAIT_S = 3600.0


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived (see :func:`stop_on_signals`): unwinds like Ctrl-C does."""


def stop_on_signals() -> None:
    """SIGINT raises KeyboardInterrupt and SIGTERM :class:`Terminated` in the main thread.

    For CLIs whose rclpy is initialised with ``SignalHandlerOptions.NO``: rclpy's handlers
    shut the context down at once, under the main thread's feet (a publish or a service
    wait in progress then fails with ``RCLError``), and nothing ends a wait on SIGTERM. An
    exception instead unwinds through the ``finally`` blocks (a recorder child is stopped,
    its file finished) to the entry point, which says so in one line.
    """
    def terminated(_signum: int, _frame: Any) -> None:
        raise Terminated

    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, terminated)


@contextlib.contextmanager
def signals_deferred(raise_held: bool = True) -> Iterator[None]:
    """Hold SIGINT and SIGTERM for the length of a bounded clean-up (pause the sim, finish
    a recording), so that a second Ctrl-C or ``kill`` cannot cut it short.

    The handlers in force before are restored on leaving. With ``raise_held`` and a signal
    held, the exception its handler raises comes then (``KeyboardInterrupt`` for SIGINT,
    :class:`Terminated` for SIGTERM) unless the block was left by an exception; without
    it (the process is already stopping) held signals are dropped. SIGKILL still ends the
    process at once.
    """
    held: list[int] = []
    sigs = (signal.SIGINT, signal.SIGTERM)
    before = {sig: signal.getsignal(sig) for sig in sigs}
    for sig in sigs:
        signal.signal(sig, lambda signum, _frame: held.append(signum))
    try:
        yield
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)
    if held and raise_held:
        raise Terminated if held[0] == signal.SIGTERM else KeyboardInterrupt


def _reason(err: NameValidationException) -> str:
    """rclpy's reason for a bad name, without its second and third lines (a caret)."""
    first = str(err).splitlines()[0].rstrip(':')
    return first.partition(': ')[2] or first


def check_topic_names(names: Iterable[str], what: str) -> None:
    """ConsoleError ``'<what> <name>: not a valid topic name (...)'`` for the first bad one.

    Names are checked as the recorder uses them: relative ones resolved in a namespace
    (:func:`amphib_dynamics.topic_names.resolve_topic`, no ``~`` or ``{}`` substitution).
    """
    for name in names:
        try:
            validate_full_topic_name(resolve_topic(name, '/'))
        except NameValidationException as err:
            raise ConsoleError(
                f'{what} {name!r}: not a valid topic name ({_reason(err)})') from None


def check_node_name(name: str, what: str) -> None:
    """ConsoleError unless ``name`` is a node name, maybe with a namespace (``sim``,
    ``/sim``, ``ns/sim``), whose services can be named."""
    try:
        validate_node_name(name.rpartition('/')[2])
        validate_namespace(resolve_topic(name, '/'))  # the node's full name
    except NameValidationException as err:
        raise ConsoleError(
            f'{what} {name!r}: not a valid node name ({_reason(err)})') from None


#: ROS arguments followed by a value (rcl's ``rcl_parse_arguments``): the value is skipped.
_ROS_ARGS_WITH_VALUE = frozenset({'-r', '--remap', '-p', '--param', '--params-file', '-e',
                                  '--enclave', '--log-level', '--log-config-file',
                                  '--log-file-name'})


def remap_rules(argv: Sequence[str]) -> list[str]:
    """The remap rules (``-r FROM:=TO``, ``--remap FROM:=TO``) of the ``--ros-args``
    sections of ``argv``, in order (rcl has checked them: :func:`own_args` ran first)."""
    rules: list[str] = []
    in_ros = False
    i = 0
    while i < len(argv):
        arg = argv[i]
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg in _ROS_ARGS_WITH_VALUE:
            if arg in ('-r', '--remap') and i + 1 < len(argv):
                rules.append(argv[i + 1])
            i += 1
        i += 1
    return rules


def child_ros_args(rules: Sequence[str], node_name: str, namespace: str,
                   use_sim_time: bool) -> list[str]:
    """ROS arguments that put a child node (the recorder of ``console run``) where the
    node ``node_name`` looks: in ``namespace``, with the same remap rules and
    ``use_sim_time``.

    A rule that renames the node or sets its namespace (``__node``, ``__name``, ``__ns``)
    is not passed on (``namespace`` stands for it); one given for ``node_name`` alone
    (``console:imu/data:=/x``) is passed on for every node, one for another node as it is.
    """
    out = ['--ros-args', '-r', f'__ns:={namespace}']
    for rule in rules:
        lhs, sep, rhs = rule.partition(':=')
        node, colon, match = lhs.partition(':')
        if not colon:
            node, match = '', lhs
        if node == node_name:
            node = ''
        if not sep or (not node and match in ('__node', '__name', '__ns')):
            continue
        out += ['-r', f'{node}:{match}:={rhs}' if node else f'{match}:={rhs}']
    if use_sim_time:
        out += ['-p', 'use_sim_time:=true']
    return out


def read_text(path: str, who: str) -> str:
    """The text of a scenario file (:func:`amphib_dynamics.scenario.read_scenario_text`);
    ConsoleError ``'<who>: <path>: <why>'`` when it cannot be read or is not UTF-8 text."""
    try:
        return read_scenario_text(path)
    except OSError as err:
        raise ConsoleError(f'{who}: {path}: {err.strerror or err}') from None
    except ScenarioError as err:
        raise ConsoleError(f'{who}: {err}') from None


def message_class(type_name: str) -> Any:
    """The Python message class of ``'pkg/msg/Type'`` (ConsoleError if not installed)."""
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ConsoleError(f'{type_name!r} is not a message type name (pkg/msg/Type)')
    pkg, sub, name = parts
    try:
        module = importlib.import_module(f'{pkg}.{sub}')
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise ConsoleError(f'message type {type_name} is not installed') from None


def starts_with_stamp(msg_class: Any) -> bool:
    """True when the class's first field is a Header or a Time (its stamp leads the CDR)."""
    fields = msg_class.get_fields_and_field_types()
    if not fields:
        return False
    first = next(iter(fields.values()))
    return first in STAMP_FIRST_FIELD_TYPES


def subscription_qos(node: Node, topic: str, depth: int) -> tuple[QoSProfile, str]:
    """QoS that matches every current publisher of ``topic``, and its bag name.

    Reliable only if all publishers are reliable (a reliable reader does not match a
    best-effort writer); transient-local only if all publishers offer it.

    Returns
    -------
    (QoSProfile, str)
        The subscription profile (KEEP_LAST ``depth``) and the bag's
        ``offered_qos_profiles``: each publisher's history, depth, reliability and
        durability (a preset name, ``'reliable'`` ..., when none is seen).
    """
    infos = node.get_publishers_info_by_topic(topic)
    reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    transient = bool(infos) and all(
        i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if reliable and transient
                    else DurabilityPolicy.VOLATILE))
    if not reliable:
        name = 'best_effort'
    elif transient:
        name = 'reliable_transient_local'
    else:
        name = 'reliable'
    # what the publishers offered, one entry each, as rosbag2 records it (the presets said
    # depth 10 for a publisher of depth 100)
    offered = ''.join(qos_yaml(
        'best_effort' if i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
        else 'reliable',
        'transient_local' if i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
        else 'volatile', int(i.qos_profile.depth),
        'keep_all' if i.qos_profile.history == HistoryPolicy.KEEP_ALL else 'keep_last')
        for i in infos)
    return qos, offered or name


def publisher_qos(name: str, depth: int) -> QoSProfile:
    """Publisher profile for a bag QoS name (see :func:`subscription_qos`)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=(ReliabilityPolicy.BEST_EFFORT if name == 'best_effort'
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if name == 'reliable_transient_local'
                    else DurabilityPolicy.VOLATILE))
