"""Real-time aids for the live nodes: SCHED_FIFO for the time-critical thread, the executor,
and start-up: ROS arguments that rcl refuses end in one line, so do arguments outside
``--ros-args`` that the node does not take (:func:`refuse_own_args`: ``sim --bacth ...``
started a live sim that never ended), and parameter overrides the node does not declare
are named in one warning (:func:`warn_undeclared_overrides`: ROS ignores them silently).

The executor is ``rclpy.experimental.EventsExecutor`` by default: its event queue and timers
run in C++, so a callback costs far less Python (and GIL) time than with the
``SingleThreadedExecutor``, which rebuilds its wait set in Python on every wake-up
(measured in docs/graph.md: motion_cue CPU ~12 % -> ~8 %, the motion_cue hop p50 1.1 -> 0.5 ms).
"""

from __future__ import annotations

from collections.abc import Sequence
import difflib
import os
import sys
from typing import Any

from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
import rclpy
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

EXECUTORS = ('events', 'single')
"""Values of the nodes' ``executor`` parameter."""


def own_args(name: str, argv: list[str]) -> list[str]:
    """``argv`` without its ROS arguments, or one line on stderr and exit 1 when rcl refuses
    them (a params file that is missing or does not parse, ``-p`` without ``:=``, a
    trailing ``-r``): rclpy raises its RCLError there, a traceback for a typing slip."""
    try:
        return list(remove_ros_args(argv))
    except RuntimeError as err:            # rclpy's RCLError and RCLInvalidROSArgsError
        raise SystemExit(f'{name}: invalid ROS arguments: {" ".join(str(err).split())}'
                         ) from None


def _did_you_mean(word: str, choices: Sequence[str], cutoff: float = 0.75) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=cutoff)
    return f' (did you mean {close[0]}?)' if close else ''


def refuse_own_args(name: str, own: Sequence[str], known: Sequence[str] = (),
                    usage: str = '') -> None:
    """Exit with status 2 and one line on stderr when ``own`` (the command line outside
    ``--ros-args``, without the program name: :func:`own_args` ``[1:]``) holds an argument,
    as argparse refuses an unknown one; a live node takes nothing but ``-h``/``--help``
    there, which the caller has handled. ``known``: the node's options, offered as "did
    you mean" (``--bacth`` -> ``--batch``); ``usage``: appended hint."""
    if not own:
        return
    bad = own[0]
    word = bad.split('=', 1)[0]
    hint = _did_you_mean(word, known) if word.startswith('-') else ''
    more = f' and {len(own) - 1} more' if len(own) > 1 else ''
    text = f'{name}: unrecognized argument {bad!r}{more}{hint}'
    print(f'{text}; {usage}' if usage else text, file=sys.stderr)
    raise SystemExit(2)


def undeclared_overrides(node: Node) -> list[str]:
    """Names of the parameter overrides given for ``node`` that it has not declared.

    The overrides are what rcl resolved for this node (``-p NAME:=VALUE``, the sections of
    a params file that name this node or ``/**``) plus the constructor's
    ``parameter_overrides``: rclpy's ``Node._parameter_overrides``.
    """
    overrides = getattr(node, '_parameter_overrides', None) or {}
    return sorted(name for name in overrides if not node.has_parameter(name))


def warn_undeclared_overrides(node: Node) -> str | None:
    """Log one WARN line naming the overrides ``node`` does not declare (call it once every
    parameter is declared); returns the line, ``None`` when there are none.

    Not an error: ROS ignores such overrides, and a ``/**`` section of a shared params file
    legitimately carries other nodes' parameters. But a typo (``vehicle.mas_kg:=25000``)
    used to run with the default without a word; the line says which were ignored, with a
    "did you mean" for a declared name that is close (difflib).
    """
    names = undeclared_overrides(node)
    if not names:
        return None
    declared = list(node.list_parameters([], 0).names)
    named = ', '.join(f'{n}{_did_you_mean(n, declared, 0.8)}' for n in names)
    line = (f'{len(names)} parameter override{"s" if len(names) > 1 else ""} not declared '
            f'by {node.get_fully_qualified_name()}, ignored: {named}')
    node.get_logger().warning(line)
    return line


def init_or_exit(name: str, args: list[str] | None = None) -> None:
    """``rclpy.init(args=args)`` after :func:`own_args` has checked the ROS arguments
    (rcl's own parse at init would log a line of its own before the error)."""
    own_args(name, list(sys.argv if args is None else args))
    try:
        rclpy.init(args=args)
    except RuntimeError as err:
        raise SystemExit(f'{name}: cannot start: {" ".join(str(err).split())}') from None


def set_realtime_priority(priority: int, logger: Any, all_threads: bool = False) -> bool:
    """SCHED_FIFO at ``priority`` (1..99); False + a warning if refused.

    ``all_threads=False``: the calling thread only; ``True``: every thread the process has
    now (the executor's and Fast DDS's receive, event and flow threads): a sample travels
    through a DDS receive thread before the executor sees it, so a real-time executor behind
    a normally scheduled receive thread would still wait for the ordinary scheduler.
    Needs CAP_SYS_NICE (or an rtprio rlimit). The threads sleep most of the time (a few
    percent of a core), so they cannot starve the machine.
    """
    tids = [0]
    if all_threads:
        try:
            tids = [int(t) for t in os.listdir('/proc/self/task')]
        except OSError:
            tids = [0]
    try:
        for tid in tids:
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            except ProcessLookupError:   # a thread that ended meanwhile
                continue
    except (OSError, AttributeError) as err:
        logger.warning(f'SCHED_FIFO priority {priority} refused ({err}); normal scheduling')
        return False
    logger.info(f'SCHED_FIFO priority {priority}'
                + (f' for all {len(tids)} threads' if all_threads else ''))
    return True


def set_normal_priority() -> None:
    """Back to SCHED_OTHER for the calling thread (e.g. a pacer that stops sleeping)."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError):
        pass


RT_PRIORITY_DEFAULT = 20
"""SCHED_FIFO priority asked for by default: a simulator host runs its real-time loop under
SCHED_FIFO (ros2_control's controller_manager likewise puts its update loop under
SCHED_FIFO on real-time kernels); 20 sits above ordinary threads and below the kernel's own
threaded interrupts (50). Refused -> a warning, normal
scheduling. Measured effect on this VM: docs/graph.md."""


def declare_rt_priority(node: Node) -> int:
    """Declare the read-only ``rt_priority`` parameter (0 = normal scheduling) and return it."""
    return int(node.declare_parameter('rt_priority', RT_PRIORITY_DEFAULT, ParameterDescriptor(
        description='0: normal scheduling; 1 .. 99: SCHED_FIFO priority of the node\'s threads '
                    '(the pacing thread, the executor and the DDS threads; default '
                    f'{RT_PRIORITY_DEFAULT}; needs CAP_SYS_NICE, falls back with a warning)',
        read_only=True,
        integer_range=[IntegerRange(from_value=0, to_value=99, step=1)])).value)


def declare_executor(node: Node) -> str:
    """Declare the read-only ``executor`` parameter; its value, or ValueError with the reason."""
    kind = str(node.declare_parameter('executor', 'events', ParameterDescriptor(
        description='rclpy executor of the node: "events" (default: the EventsExecutor, less '
                    'CPU and latency, docs/graph.md) or "single" (SingleThreadedExecutor)',
        read_only=True)).value)
    if kind not in EXECUTORS:
        raise ValueError(f'executor must be one of {", ".join(EXECUTORS)}, not {kind!r}')
    return kind


def make_executor(kind: str) -> Executor:
    """``'events'``: the EventsExecutor (falls back to ``'single'`` where rclpy lacks it)."""
    if kind not in EXECUTORS:
        raise ValueError(f'executor must be one of {", ".join(EXECUTORS)}, not {kind!r}')
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor  # noqa: PLC0415 (optional API)
            return EventsExecutor()
        except ImportError:
            pass
    return SingleThreadedExecutor()


def spin_until_shutdown(node: Node, executor: Executor) -> None:
    """Serve ``node`` until its context shuts down (SIGINT/SIGTERM through rclpy's handlers).

    ``spin_once`` in a loop rather than ``spin()``: the EventsExecutor's ``spin()`` does not
    return when the context shuts down on a signal (measured with rclpy 7.1.6).
    """
    executor.add_node(node)
    while rclpy.ok(context=node.context):
        executor.spin_once(timeout_sec=0.1)
