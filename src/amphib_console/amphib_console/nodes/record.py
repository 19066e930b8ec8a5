"""``record``: the graph's MCAP recorder (rosbag2-compatible, raw CDR, no rosbag2 needed).

Subscribes with ``raw=True`` to a list of topics (default: every topic of contract G;
names resolved by the node, with its namespace and remap rules), discovering each topic's
type and publisher QoS from the graph; topics that have no publisher yet are subscribed as
soon as one appears. Messages go unchanged (CDR bytes)
into :class:`amphib_dynamics.mcap_bag.BagWriter`: profile ``ros2``, ``ros2msg`` schemas,
``cdr``, ``offered_qos_profiles``; chunks are closed at most ``--chunk-time`` (0.25 s)
after they open, also when messages stop arriving (a timer calls ``tick()``), so a crash
loses less than that and ``recover`` rebuilds the rest (that timer, like every timeout
here, runs on the steady clock). ``log_time`` is the receive time: wall clock, or with
``use_sim_time`` the node's clock (sim time, as ``ros2 bag record --use-sim-time``);
``publish_time`` the message's header stamp (or leading ``Time``) when it has
one, else the receive time. Run metadata (software version, scenario, parameters, seed)
goes into MCAP metadata records.

Prints ``record: ready ...`` on stdout once every topic that has a publisher is subscribed
and matched (what the console waits for before START), and a summary line at exit.
SIGINT/SIGTERM finish the file (complete and indexed); a write error (disk full,
permission) prints one line and exits 1, keeping what was flushed.

Usage::

    record -o out/run.mcap [--topics vehicle/state imu/data ...] [--scenario S.yaml]
           [--meta seed=3 ...] [--duration 60] [--executor events|single]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from datetime import datetime
import os
from pathlib import Path
import signal
import sys
import time
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from amphib_console.errors import ConsoleError, fail
from amphib_console.nodes.rosutil import (
    check_topic_names,
    message_class,
    read_text,
    starts_with_stamp,
    subscription_qos,
)
from amphib_console.runmeta import run_metadata
from amphib_console.topics import (
    DEFAULT_TOPICS,
    leading_stamp_ns,
    parse_assignments,
)
from amphib_dynamics.mcap_bag import CHUNK_TIME_S, BagError, BagWriter
from amphib_dynamics.nodes.rt import EXECUTORS, make_executor, own_args
from amphib_dynamics.outputs import OutputError, check_new_file
from amphib_dynamics.scenario import ScenarioError, parse_scenario

#: Subscription history depth: deep enough that a 100 ms stall at 10 kmsg/s loses nothing.
DEFAULT_DEPTH = 1000
#: Valid range of ``--depth``, messages.
DEPTH_RANGE = (1, 100_000)
#: After SIGINT/SIGTERM, keep taking messages already delivered for this long, s.
DRAIN_S = 0.3
#: ``--duration`` is in (0, MAX_DURATION_S] s (the console's ``run --duration`` range).
MAX_DURATION_S = 1e5
#: ``--discovery-timeout`` is in [0, MAX_DISCOVERY_S] s.
MAX_DISCOVERY_S = 3600.0
#: ``ready`` waits until no new topic or publisher has appeared for this long (and at least
#: this long after start), s: DDS discovery takes some 0.1-2 s, and before it the graph
#: looks empty, so "every topic with a publisher is matched" held at once (a hand-run
#: ``record --duration 3`` said ready at 0.4 s and kept 1-3 s of a 3 s request).
SETTLE_S = 1.0
#: Topics every node publishes (this one too): no sign that discovery found anyone.
_OWN_TOPICS = frozenset({'/rosout', '/parameter_events'})


class Recorder(Node):
    """Record topics into a :class:`BagWriter`.

    Parameters
    ----------
    bag : BagWriter
        Open output (closed by the caller).
    topics : sequence of str or None
        Topics to record (relative names resolve in this node's namespace); ``None``
        records every topic that appears on the graph.
    depth : int
        Subscription QoS history depth (>= 1).
    discovery_timeout_s : float, s
        After this, ``ready`` is announced even if some topics have no publisher (they are
        still subscribed when one appears).
    wait_for : sequence of str
        Topics that must have a matched publisher and have delivered a message before
        ``ready`` (until the timeout): pass the continuously published ones.
    announce : callable
        Receives the one-line status messages (stdout by default).
    **node_kwargs
        Passed to :class:`rclpy.node.Node` (e.g. ``context``).
    """

    def __init__(self, bag: BagWriter, topics: Sequence[str] | None, *,
                 depth: int = DEFAULT_DEPTH, discovery_timeout_s: float = 5.0,
                 wait_for: Sequence[str] = (), announce: Callable[[str], None] = print,
                 **node_kwargs: Any):
        super().__init__('record', **node_kwargs)
        if depth < 1:
            raise ConsoleError(f'record: depth {depth} must be >= 1')
        self._bag = bag
        self._all = topics is None
        # names resolved as this node's subscriptions resolve them: its namespace and the
        # remap rules (`-r imu/data:=/my/imu`); resolved name -> the name subscribed to
        self._source: dict[str, str] = {}
        for name in [*(topics or ()), *wait_for]:
            self._source.setdefault(self.resolve_topic_name(name), name)
        self._wanted = [] if topics is None else list(
            dict.fromkeys(self.resolve_topic_name(t) for t in topics))
        self._wait_for = {self.resolve_topic_name(t) for t in wait_for}
        self._wanted += [t for t in sorted(self._wait_for) if t not in self._wanted]
        # log_time: the receive time on the node's clock with use_sim_time (the sim time,
        # as `ros2 bag record --use-sim-time`), else the wall clock
        self._sim_clock = (self.get_clock() if self.get_parameter('use_sim_time').value
                           else None)
        self._depth = depth
        self._announce = announce
        self._subs: dict[str, Any] = {}
        self._t0 = time.monotonic()
        self._graph: frozenset[tuple[str, int]] = frozenset()
        self._changed = self._t0     # last time a topic or publisher appeared
        self._discovery_timeout_s = discovery_timeout_s
        self.ready = False
        self.received: dict[str, int] = {}
        self._discover()
        # on the steady clock: under use_sim_time the node's clock stands still while the
        # sim is IDLE or PAUSED, and a timer on it never fired (no discovery, no `ready`)
        self.create_timer(0.05, self._on_timer, clock=Clock(clock_type=ClockType.STEADY_TIME))

    # -- graph discovery -------------------------------------------------------------------
    def _discover(self) -> None:
        types = dict(self.get_topic_names_and_types())
        candidates = list(types) if self._all else self._wanted
        graph = frozenset((t, self.count_publishers(t)) for t in candidates if t in types)
        if graph != self._graph:
            self._graph, self._changed = graph, time.monotonic()
        for topic in candidates:
            if topic in self._subs or topic not in types:
                continue
            if self.count_publishers(topic) == 0:
                continue
            type_name = types[topic][0]
            try:
                cls = message_class(type_name)
            except ConsoleError as err:
                self.get_logger().warning(f'{topic}: not recorded ({err})')
                self._subs[topic] = None
                continue
            qos, qos_name = subscription_qos(self, topic, self._depth)
            self._bag.add_topic(topic, type_name, qos_name)
            self.received[topic] = 0
            self._subs[topic] = self.create_subscription(
                cls, self._source.get(topic, topic),
                self._callback(topic, starts_with_stamp(cls)), qos, raw=True)

    def _callback(self, topic: str, stamped: bool) -> Callable[[bytes], None]:
        write = self._bag.write
        received = self.received
        clock = self._sim_clock

        def on_message(data: bytes) -> None:
            now = time.time_ns() if clock is None else clock.now().nanoseconds
            write(topic, data, now, leading_stamp_ns(data) if stamped else None)
            received[topic] += 1
        return on_message

    def _matched(self) -> bool:
        """Every topic with a publisher is subscribed and matched; ``wait_for`` ones exist."""
        for topic in self._wanted:
            sub = self._subs.get(topic)
            if sub is None:
                if topic in self._wait_for:
                    return False
                if topic not in self._subs and self.count_publishers(topic) > 0:
                    return False  # publisher seen, not yet subscribed
                continue
            if sub.get_publisher_count() < max(1, self.count_publishers(topic)):
                return False
            if topic in self._wait_for and self.received[topic] == 0:
                return False  # matched, but the writer->reader path is proven by a message
        return True

    def _on_timer(self) -> None:
        self._bag.tick()
        now = time.monotonic()
        elapsed = now - self._t0
        if self._all or len(self._subs) < len(self._wanted) or not self.ready:
            # Every tick for the first seconds, then every 0.5 s.
            if elapsed < 5.0 or int(elapsed * 20) % 10 == 0:
                self._discover()
        # settled: nothing new for SETTLE_S, and some publisher of ours seen at all (an
        # empty graph early on is discovery not done yet, not a graph without publishers)
        seen = any(n > 0 for t, n in self._graph if t not in _OWN_TOPICS)
        settled = seen and now - self._changed >= SETTLE_S
        if not self.ready and ((settled and self._matched())
                               or elapsed > self._discovery_timeout_s):
            self.ready = True
            missing = [t for t in self._wanted if self._subs.get(t) is None]
            n = sum(s is not None for s in self._subs.values())
            note = f' (no publisher yet on {", ".join(missing)})' if missing else ''
            self._announce(f'record: ready, {n} topics -> {self._bag.path}{note}')


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='record', description=__doc__.split('\n')[0])
    p.add_argument('-o', '--out', help='output .mcap (default out/record/<time>.mcap)')
    group = p.add_mutually_exclusive_group()
    group.add_argument('--topics', nargs='+', metavar='TOPIC',
                       help='topics to record (default: the contract-G set)')
    group.add_argument('--all', action='store_true', help='record every topic that appears')
    p.add_argument('--scenario', help='scenario YAML of the run (stored as metadata)')
    p.add_argument('--meta', nargs='+', default=[], metavar='KEY=VALUE',
                   help='extra run metadata (e.g. seed=3)')
    p.add_argument('--chunk-time', type=float, default=CHUNK_TIME_S, metavar='S',
                   help='close a chunk at most this long after it opens '
                        f'(s, in [0.01, 10], default {CHUNK_TIME_S:g})')
    p.add_argument('--depth', type=int, default=DEFAULT_DEPTH,
                   help='subscription history depth (messages, in '
                        f'[{DEPTH_RANGE[0]}, {DEPTH_RANGE[1]}], default {DEFAULT_DEPTH})')
    p.add_argument('--discovery-timeout', type=float, default=5.0, metavar='S',
                   help='announce ready after this even if topics lack publishers '
                        f'(s, in [0, {MAX_DISCOVERY_S:g}], default 5)')
    p.add_argument('--wait-for', nargs='+', default=[], metavar='TOPIC',
                   help='topics whose publishers must be matched before ready')
    p.add_argument('--duration', type=float, default=None, metavar='S',
                   help='stop after this many seconds of wall time '
                        f'(s, in (0, {MAX_DURATION_S:g}]; default: until SIGINT/SIGTERM)')
    p.add_argument('--executor', choices=EXECUTORS, default='events',
                   help='rclpy executor (default: the experimental EventsExecutor)')
    return p


def _check(args: argparse.Namespace) -> None:
    """ConsoleError (one line) for an option out of its range or a bad topic name."""
    if args.duration is not None and not 0 < args.duration <= MAX_DURATION_S:
        raise ConsoleError(f'record: --duration {args.duration:g}: must be in '
                           f'(0, {MAX_DURATION_S:g}] s')
    if not 0 <= args.discovery_timeout <= MAX_DISCOVERY_S:
        raise ConsoleError(f'record: --discovery-timeout {args.discovery_timeout:g}: must be '
                           f'in [0, {MAX_DISCOVERY_S:g}] s')
    if not DEPTH_RANGE[0] <= args.depth <= DEPTH_RANGE[1]:
        raise ConsoleError(f'record: --depth {args.depth}: must be in '
                           f'[{DEPTH_RANGE[0]}, {DEPTH_RANGE[1]}]')
    check_topic_names(args.topics or (), 'record: --topics')
    check_topic_names(args.wait_for, 'record: --wait-for')


def _open_bag(args: argparse.Namespace) -> BagWriter:
    """The output, after checking the path (``-o``: a new file in an existing folder; the
    default ``out/record/`` is created) and the scenario (validated as ``console load``
    does: a list, an unknown key, a bad value is one line, before the file exists)."""
    if args.out:
        try:
            out = check_new_file(args.out, noun='a recording')
        except OutputError as err:
            raise ConsoleError(f'record: {err}') from None
    else:
        out = Path('out') / 'record' / f'{datetime.now():%Y%m%d-%H%M%S}.mcap'
    scenario_text = None
    if args.scenario:
        scenario_text = read_text(args.scenario, 'record')
        try:
            parse_scenario(scenario_text, f'--scenario {args.scenario}')
        except ScenarioError as err:
            raise ConsoleError(f'record: {err}') from None
    try:
        extra = parse_assignments(args.meta)
    except ValueError as err:
        raise ConsoleError(f'record: --meta {err}') from None
    meta = run_metadata(scenario_path=args.scenario, scenario_text=scenario_text, extra=extra)
    return BagWriter(out, chunk_time_s=args.chunk_time, metadata=meta)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``record``; returns the exit status."""
    argv = own_args('record', list(args if args is not None else sys.argv))[1:]
    opts = _parser().parse_args(argv)
    try:  # before the file is created: a refused run leaves nothing behind
        _check(opts)
        bag = _open_bag(opts)
    except (ConsoleError, BagError) as err:
        return fail('record', err)
    # Our own SIGINT/SIGTERM handlers: stop taking new work, drain what DDS already holds
    # for a moment, then finish the file (rclpy's handlers would shut the context at once).
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: stop.append(signum))
    status = 0
    node = None
    try:
        topics = None if opts.all else (opts.topics or list(DEFAULT_TOPICS))
        node = Recorder(bag, topics, depth=opts.depth,
                        discovery_timeout_s=opts.discovery_timeout, wait_for=opts.wait_for,
                        announce=_say)
        executor = make_executor(opts.executor)
        executor.add_node(node)
        t_end = None     # --duration counts from `ready`, when the topics are matched
        # spin_once in a loop, not spin(): the EventsExecutor's spin() ignores signals
        # (measured with rclpy 7.1.6); spin_once returns to Python between events.
        while not stop and rclpy.ok() and (t_end is None or time.monotonic() < t_end):
            executor.spin_once(timeout_sec=0.1)
            if t_end is None and opts.duration is not None and node.ready:
                t_end = time.monotonic() + opts.duration
        t_drain = time.monotonic() + DRAIN_S
        while rclpy.ok() and time.monotonic() < t_drain:
            executor.spin_once(timeout_sec=0.02)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (BagError, ConsoleError) as err:
        status = fail('record', err)
    finally:
        if node is not None:
            node.destroy_node()
        try:
            bag.close()
        except (BagError, OSError) as err:
            if status == 0:
                fail('record', f'{bag.path}: could not finish the file ({err}); '
                     'rebuild it with `recover`')
            status = 1
        rclpy.try_shutdown()
    total = sum(bag.message_counts.values())
    counts = ', '.join(f'{t}={n}' for t, n in sorted(bag.message_counts.items()))
    _say(f'record: wrote {total} messages on {len(bag.message_counts)} topics to {bag.path}'
         f'{" (" + counts + ")" if counts else ""}')
    return status


def _say(line: str) -> None:
    """A status line on stdout; a reader that has gone (``record ... | head -1``) costs
    nothing but the line (it used to end in a BrokenPipeError traceback)."""
    try:
        print(line, flush=True)
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


if __name__ == '__main__':
    sys.exit(main())
