"""``replay FILE.mcap``: publish a recording back onto its topics.

Each channel gets a publisher of its recorded type (class resolved from the schema name,
QoS from the channel's ``offered_qos_profiles``) and the recorded CDR bytes are published
unchanged (``Publisher.publish(bytes)``, no deserialization). Messages go out in log-time
order, paced by their log timestamps (``--rate R`` scales, e.g. 2 = twice as fast), or with
``--fast`` as fast as the subscribers acknowledge them: after every ``--batch`` messages on
a topic the publisher waits until all its (reliable) subscribers acknowledged them. Under
Fast DDS the replay's writers send a heartbeat every 20 ms (:func:`fast_heartbeats`): a
reader acknowledges only on a heartbeat, and Fast DDS's default period of 3 s made every
such wait cost up to 3 s.

``--clock`` publishes ``/clock`` at ``--clock-hz`` per second of wall time, with the replayed
time: the recording's own ``/clock`` value at the playback position when the recording has
a ``/clock`` topic (interpolated between its samples: what a ``use_sim_time`` node saw while
it was recorded, consistent with the stamps of the sim's messages), else the log time. The
recorded ``/clock`` messages are then not republished (``--topics /clock`` with ``--clock``
plays the clock alone). ``--topics`` limits the replay; ``--wait-subscribers N`` waits
(bounded by ``--timeout``) until each publisher has N subscribers before starting.
``--remap FROM:=TO`` publishes the recorded topic FROM on TO (exact names, as ``ros2 bag
play --remap``: ``/veh1/imu/data:=/veh2/imu/data``); rcl's own ``--ros-args -r`` rules apply
to the published names too.

Before anything is published, every chunk is read, decompressed and CRC-checked
(:func:`amphib_dynamics.mcap_bag.check_chunks`, about one decompression of the file): a
damaged chunk is one line naming it, with the ``recover`` hint (a chunk that did not
decompress was a traceback; one with a bad CRC was replayed as if sound).

Usage::

    replay run.mcap [--rate 1.0 | --fast] [--clock] [--topics vehicle/state imu/data]
                    [--remap /veh1/imu/data:=/veh2/imu/data ...]
"""

from __future__ import annotations

import argparse
from bisect import bisect_right
from collections.abc import Sequence
import os
import signal
import sys
import tempfile
import time
from typing import Any, BinaryIO

from mcap.reader import make_reader
import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

from amphib_console.errors import ConsoleError, fail
from amphib_console.nodes.rosutil import (
    MAX_WAIT_S,
    Terminated,
    check_topic_names,
    message_class,
    publisher_qos,
    stop_on_signals,
)
from amphib_console.topics import leading_stamp_ns
from amphib_dynamics.mcap_bag import READ_ERRORS, BagError, check_chunks, read_error
from amphib_dynamics.nodes.rt import own_args
from amphib_dynamics.topic_names import resolve_topic

#: MCAP magic: the first and the last 8 bytes of a finished file.
MCAP_MAGIC = b'\x89MCAP0\r\n'
CLOCK_TOPIC = '/clock'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
#: How long one wait for the subscribers' acknowledgements may take (s).
ACK_TIMEOUT_S = 10.0
#: Heartbeat period of the replay's writers under Fast DDS (s); see :func:`fast_heartbeats`.
HEARTBEAT_S = 0.02

_HEARTBEAT_XML = """<?xml version="1.0" encoding="UTF-8"?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="amphib_replay_writers" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>{ns}</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
"""


def fast_heartbeats() -> str | None:
    """Make this process's Fast DDS writers send a heartbeat every :data:`HEARTBEAT_S`.

    A reliable Fast DDS reader acknowledges samples only when a heartbeat asks for it, and
    a writer sends one every 3 s by default (or piggybacked once its history is full), so
    ``wait_for_all_acked`` after a batch took up to 3 s (measured: 3.0 s per wait with a
    100-deep history; ~0.8 s on average in a user's ``--fast`` replay). Done through a
    default ``data_writer`` XML profile in ``FASTRTPS_DEFAULT_PROFILES_FILE``, set before
    ``rclpy.init``; the rmw layer still sets reliability, durability and history from the
    channel's QoS. Nothing is changed under another rmw, or when the user already gives
    Fast DDS a profiles file (their ``heartbeatPeriod`` then applies).

    Returns
    -------
    str or None
        The temporary profiles file (the caller removes it at exit), or ``None``.
    """
    rmw = os.environ.get('RMW_IMPLEMENTATION') or 'rmw_fastrtps_cpp'
    if not rmw.startswith('rmw_fastrtps'):
        return None
    if any(os.environ.get(v) for v in ('FASTRTPS_DEFAULT_PROFILES_FILE',
                                        'FASTDDS_DEFAULT_PROFILES_FILE')):
        return None
    if os.path.exists('DEFAULT_FASTRTPS_PROFILES.xml'):
        return None
    fd, path = tempfile.mkstemp(prefix='amphib-replay-', suffix='.xml')
    with os.fdopen(fd, 'w') as f:
        f.write(_HEARTBEAT_XML.format(ns=int(HEARTBEAT_S * 1e9)))
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = path
    return path


def _qos_name(meta: dict[str, str]) -> str:
    text = meta.get('offered_qos_profiles', '')
    if 'best_effort' in text:
        return 'best_effort'
    if 'transient_local' in text:
        return 'reliable_transient_local'
    return 'reliable'


def open_recording(path: str) -> tuple[BinaryIO, Any, Any]:
    """The open file, its MCAP reader and summary; ConsoleError (one line) if unusable.

    An empty file, a file that is no MCAP, and a recording cut short (no closing magic: the
    recorder was killed; ``recover`` rebuilds it) are told apart before the reader runs:
    the reader's own error for a cut file is a random record length read at the end. Then
    every chunk is checked (:func:`~amphib_dynamics.mcap_bag.check_chunks`), and the reader
    checks each chunk's CRC again as it plays.
    """
    try:
        f = open(path, 'rb')  # noqa: SIM115 - closed by the caller (or here on error)
    except OSError as err:
        raise ConsoleError(f'replay: {path}: {err.strerror}') from None
    try:
        size = os.fstat(f.fileno()).st_size
        if size == 0:
            raise ConsoleError(f'replay: {path}: empty file (0 bytes), not a recording')
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise ConsoleError(f'replay: {path}: not an MCAP file (no MCAP magic at its start)')
        tail = b''
        if size >= 2 * len(MCAP_MAGIC):
            f.seek(-len(MCAP_MAGIC), os.SEEK_END)
            tail = f.read(len(MCAP_MAGIC))
        if tail != MCAP_MAGIC:
            raise ConsoleError(f'replay: {path}: recording cut short (no MCAP footer: the '
                               f'recorder was killed?): run `recover {path} FIXED.mcap`, '
                               'then replay FIXED.mcap')
        f.seek(0)
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        if summary is None:
            raise ConsoleError(f'replay: {path}: no summary section (index): run '
                               f'`recover {path} FIXED.mcap`, then replay FIXED.mcap')
        try:
            check_chunks(path)
        except BagError as err:
            raise ConsoleError(f'replay: {err}') from None
    except READ_ERRORS as err:     # McapError, ValueError, EOFError, struct.error, OSError...
        f.close()
        why = str(err) or type(err).__name__
        raise ConsoleError(f'replay: {path}: not a readable MCAP ({why})') from None
    except BaseException:
        f.close()
        raise
    return f, reader, summary


class ClockMap:
    """Playback position (log time, ns) -> replayed time (ns) published on ``/clock``.

    With samples of a recorded ``/clock`` (their log times and values): the value at the
    position, interpolated between consecutive samples going forward, held across a
    backward jump (a reset) until it happens, held before the first and after the last
    sample. Without samples: the log time itself.
    """

    def __init__(self, log_ns: Sequence[int] = (), value_ns: Sequence[int] = ()):
        self.log_ns = list(log_ns)
        self.value_ns = list(value_ns)

    @property
    def base(self) -> str:
        """Which time the map gives: ``'recorded /clock'`` or ``'log time'``."""
        return 'recorded /clock' if self.log_ns else 'log time'

    def __call__(self, t_log: int) -> int:
        if not self.log_ns:
            return t_log
        i = bisect_right(self.log_ns, t_log) - 1
        if i < 0:
            return self.value_ns[0]
        if i >= len(self.log_ns) - 1:
            return self.value_ns[-1]
        l0, l1 = self.log_ns[i], self.log_ns[i + 1]
        v0, v1 = self.value_ns[i], self.value_ns[i + 1]
        if v1 < v0 or l1 == l0:
            return v0
        return v0 + (v1 - v0) * (t_log - l0) // (l1 - l0)


class Replayer(Node):
    """Publishes the messages of one MCAP file.

    Parameters
    ----------
    path : str
        Recording (.mcap, indexed; use ``recover`` on a killed one).
    topics : sequence of str, optional
        Only these topics (with ``clock``, ``/clock`` among them plays the clock alone).
    clock : bool
        Publish ``/clock`` with the replayed time (see :class:`ClockMap`).
    remap : dict of str to str, optional
        Recorded topic -> topic it is published on (names resolved in this node's
        namespace); each recorded topic named must be in the file.
    **kwargs
        Passed to :class:`rclpy.node.Node`.
    """

    def __init__(self, path: str, topics: Sequence[str] | None = None, *, clock: bool = False,
                 depth: int = 1000, remap: dict[str, str] | None = None, **kwargs: Any):
        super().__init__('replay', **kwargs)
        self.path = path
        self._f, self._reader, summary = open_recording(path)
        try:
            ns = self.get_namespace()
            self._remap = {resolve_topic(a, ns): resolve_topic(b, ns)
                           for a, b in (remap or {}).items()}
            self._setup(summary, topics, clock, depth)
        except BaseException:
            self._f.close()
            raise

    def _setup(self, summary: Any, topics: Sequence[str] | None, clock: bool,
               depth: int) -> None:
        ns = self.get_namespace()
        wanted = None if topics is None else {resolve_topic(t, ns) for t in topics}
        self._pubs: dict[int, Any] = {}
        #: channels whose messages set the playback's time span (the published ones, and
        #: with --clock a selected recorded /clock)
        self._span: set[int] = set()
        clock_channels = [cid for cid, ch in summary.channels.items()
                          if ch.topic == CLOCK_TOPIC and ch.message_encoding == 'cdr'
                          and getattr(summary.schemas.get(ch.schema_id), 'name', None)
                          == CLOCK_TYPE]
        unknown = sorted(set(self._remap) - {ch.topic for ch in summary.channels.values()})
        if unknown:
            raise ConsoleError(f'replay: {self.path}: --remap {unknown[0]}:='
                               f'{self._remap[unknown[0]]}: no topic {unknown[0]} in the file')
        #: the published name of each channel, and the type published on each name
        self._names: dict[int, str] = {}
        types: dict[str, str] = {}
        for cid, ch in summary.channels.items():
            if wanted is not None and ch.topic not in wanted:
                continue
            if clock and ch.topic == CLOCK_TOPIC:
                if cid in clock_channels:
                    self._span.add(cid)
                continue
            schema = summary.schemas.get(ch.schema_id)
            if schema is None or ch.message_encoding != 'cdr':
                self.get_logger().warning(f'{ch.topic}: not CDR with a ROS 2 schema, skipped')
                continue
            cls = message_class(schema.name)
            name = self._remap.get(ch.topic, ch.topic)
            if types.setdefault(name, schema.name) != schema.name:
                raise ConsoleError(f'replay: {self.path}: --remap puts {schema.name} and '
                                   f'{types[name]} on one topic {name}')
            self._names[cid] = name
            self._pubs[cid] = self.create_publisher(
                cls, name, publisher_qos(_qos_name(dict(ch.metadata)), depth))
            self._span.add(cid)
        if wanted is not None:
            missing = wanted - {summary.channels[c].topic for c in self._span}
            if missing:
                raise ConsoleError(f'replay: {self.path}: no topic '
                                   f'{", ".join(sorted(missing))}')
        self.clock = clock
        self._clock_pub = (self.create_publisher(
            Clock, self._remap.get(CLOCK_TOPIC, CLOCK_TOPIC), 10) if clock else None)
        self.clock_map = ClockMap()
        if clock and clock_channels:
            log_ns: list[int] = []
            value_ns: list[int] = []
            for _, _, message in self._messages(topics=[CLOCK_TOPIC], log_time_order=True):
                if message.channel_id not in clock_channels:
                    continue
                value = leading_stamp_ns(message.data)
                if value is not None:
                    log_ns.append(message.log_time)
                    value_ns.append(value)
            self.clock_map = ClockMap(log_ns, value_ns)
        self.published: dict[str, int] = {}
        self.clock_ticks = 0
        self._clock_period = 0.01
        self._next_tick = 0.0

    def _messages(self, **kwargs: Any) -> Any:
        """``self._reader.iter_messages(**kwargs)``; a read error (a chunk damaged since
        :func:`open_recording` checked it) is a ConsoleError naming the chunk."""
        messages = self._reader.iter_messages(**kwargs)
        while True:
            try:
                item = next(messages)
            except StopIteration:
                return
            except READ_ERRORS as err:
                raise ConsoleError(f'replay: {read_error(self.path, err)}') from None
            yield item

    def wait_subscribers(self, n: int, timeout_s: float) -> bool:
        """Until every publisher (``/clock`` too) has ``n`` subscribers (or the timeout)."""
        pubs = [*self._pubs.values(), *([self._clock_pub] if self._clock_pub else [])]
        deadline = time.monotonic() + timeout_s
        while any(p.get_subscription_count() < n for p in pubs):
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True

    # -- /clock --------------------------------------------------------------------------
    def _tick(self, position: int, now: float, force: bool = False) -> None:
        """Publish ``/clock`` for the playback position when a tick is due (or ``force``)."""
        if self._clock_pub is None or not (force or now >= self._next_tick):
            return
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(self.clock_map(position), 1_000_000_000)
        self._clock_pub.publish(c)
        self.clock_ticks += 1
        self._next_tick += self._clock_period
        if self._next_tick <= now:        # late by a whole period (a long publish): no burst
            self._next_tick = now + self._clock_period

    def _sleep_until(self, due: float, position: Any) -> None:
        """Sleep until ``due`` (monotonic s); ``/clock`` ticks meanwhile at
        ``position(now)``."""
        while True:
            now = time.monotonic()
            if self._clock_pub is not None:
                self._tick(position(now), now)
            if now >= due:
                return
            wake = due if self._clock_pub is None else min(due, self._next_tick)
            time.sleep(max(0.0, wake - now))

    def _wait_acked(self, pub: Any, position: int) -> bool:
        """``pub.wait_for_all_acked`` (at most :data:`ACK_TIMEOUT_S`), ``/clock`` ticking."""
        if self._clock_pub is None:
            return bool(pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S)))
        deadline = time.monotonic() + ACK_TIMEOUT_S
        while True:
            now = time.monotonic()
            self._tick(position, now)
            step = min(deadline - now, max(0.0, self._next_tick - now))
            if pub.wait_for_all_acked(Duration(nanoseconds=int(max(step, 0.0) * 1e9))):
                return True
            if time.monotonic() >= deadline:
                return False

    def play(self, *, rate: float = 1.0, fast: bool = False, batch: int = 100,
             clock_hz: float = 100.0) -> int:
        """Publish everything; returns the number of messages published."""
        self._clock_period = 1.0 / clock_hz
        t0_wall = time.monotonic()
        t0_log: int | None = None
        position = 0
        total = 0
        since_ack: dict[int, int] = {}
        for _, channel, message in self._messages(log_time_order=True):
            if channel.id not in self._span:
                continue
            if t0_log is None:
                t0_log = position = message.log_time
                t0_wall = time.monotonic()
                self._next_tick = t0_wall
            if not fast:
                due = t0_wall + (message.log_time - t0_log) * 1e-9 / rate
                self._sleep_until(due, lambda now, s=t0_log, w=t0_wall, e=message.log_time:
                                  min(e, s + int((now - w) * rate * 1e9)))
            position = message.log_time
            self._tick(position, time.monotonic())
            pub = self._pubs.get(channel.id)
            if pub is None:
                continue
            pub.publish(message.data)
            total += 1
            name = self._names[channel.id]
            self.published[name] = self.published.get(name, 0) + 1
            if fast:
                k = since_ack.get(channel.id, 0) + 1
                if k >= batch:
                    self._wait_acked(pub, position)
                    k = 0
                since_ack[channel.id] = k
        if t0_log is not None:
            self._tick(position, time.monotonic(), force=True)   # the end of the replay
        # Paced too: a reliable subscriber that matched this writer a moment after it first
        # published gets the early samples only by retransmission (after a heartbeat), so
        # leaving before they are acknowledged would lose them (seen once in CI).
        for pub in [*self._pubs.values(), *([self._clock_pub] if self._clock_pub else [])]:
            self._wait_acked(pub, position)
        return total

    def destroy_node(self) -> None:
        self._f.close()
        super().destroy_node()


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='replay', description=__doc__.split('\n')[0])
    p.add_argument('file', help='recording (.mcap)')
    g = p.add_mutually_exclusive_group()
    g.add_argument('--rate', type=float, default=1.0,
                   help='playback speed factor, in (0, 1000] (default 1)')
    g.add_argument('--fast', action='store_true',
                   help='as fast as the subscribers acknowledge (reliable acknowledgements)')
    p.add_argument('--clock', action='store_true',
                   help='publish /clock with the replayed time (the recorded /clock if any, '
                        'else the log time)')
    p.add_argument('--clock-hz', type=float, default=100.0,
                   help='/clock messages per second of wall time, in (0, 1000] (default 100)')
    p.add_argument('--topics', nargs='+', metavar='TOPIC', help='only these topics')
    p.add_argument('--remap', nargs='+', action='extend', default=[], metavar='FROM:=TO',
                   help='publish the recorded topic FROM on TO (exact names; repeatable)')
    p.add_argument('--batch', type=int, default=100,
                   help='--fast: wait for acknowledgements every this many messages')
    p.add_argument('--wait-subscribers', type=int, default=0, metavar='N',
                   help='start once every publisher has N subscribers')
    p.add_argument('--timeout', type=float, default=10.0,
                   help=f'for --wait-subscribers (s, in (0, {MAX_WAIT_S:g}], default 10)')
    return p


#: Largest --rate (playback speed factor) and --clock-hz: beyond it use --fast; ``inf``
#: would make every pause zero and ``nan`` compares false to every deadline.
MAX_RATE = 1000.0


def _range_error(opts: argparse.Namespace) -> str | None:
    """``'--option value: must be ...'`` for the first option out of its range."""
    checks = (
        ('--rate', opts.rate, 0 < opts.rate <= MAX_RATE, f'in (0, {MAX_RATE:g}]'),
        ('--clock-hz', opts.clock_hz, 0 < opts.clock_hz <= MAX_RATE, f'in (0, {MAX_RATE:g}]'),
        ('--batch', opts.batch, opts.batch >= 1, '>= 1'),
        ('--wait-subscribers', opts.wait_subscribers, opts.wait_subscribers >= 0, '>= 0'),
        ('--timeout', opts.timeout, 0 < opts.timeout <= MAX_WAIT_S,
         f'in (0, {MAX_WAIT_S:g}] s'),
    )
    for name, value, ok, what in checks:
        if not ok:
            return f'replay: {name} {value:g}: must be {what}'
    return None


def take_remaps(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """``argv`` without the values of ``--remap`` outside ``--ros-args``, and those values.

    rcl reads any ``FROM:=TO`` outside ``--ros-args`` as a remap rule of its deprecated
    syntax (with a warning) and ``remove_ros_args`` drops it, so argparse would never see
    them. The values are the arguments after ``--remap`` that contain ``:=`` (or
    ``--remap=FROM:=TO``); a ``--remap`` without one stays for argparse to refuse.
    """
    rest: list[str] = []
    items: list[str] = []
    in_ros = False
    i = 0
    while i < len(argv):
        arg = argv[i]
        if in_ros:
            in_ros = arg != '--'
        elif arg == '--ros-args':
            in_ros = True
        elif arg.startswith('--remap='):
            items.append(arg.partition('=')[2])
            i += 1
            continue
        elif arg == '--remap':
            j = i + 1
            while j < len(argv) and ':=' in argv[j] and not argv[j].startswith('-'):
                j += 1
            if j > i + 1:
                items += argv[i + 1:j]
                i = j
                continue
        rest.append(arg)
        i += 1
    return rest, items


def parse_remaps(items: Sequence[str]) -> dict[str, str]:
    """``['/a:=/b', ...]`` -> ``{'/a': '/b', ...}``; ConsoleError naming a bad item (not
    ``FROM:=TO``, not topic names, one FROM given two targets)."""
    out: dict[str, str] = {}
    for item in items:
        src, sep, dst = item.partition(':=')
        if not sep or not src or not dst:
            raise ConsoleError(f'replay: --remap {item!r}: not FROM:=TO')
        check_topic_names([src, dst], f'replay: --remap {item!r}:')
        if out.setdefault(src, dst) != dst:
            raise ConsoleError(f'replay: --remap {src}: given twice ({out[src]}, {dst})')
    return out


def main(args: list[str] | None = None) -> int:
    """Entry point of ``replay``; returns the exit status."""
    full, remap_items = take_remaps(list(args if args is not None else sys.argv))
    argv = own_args('replay', full)[1:]
    opts = _parser().parse_args(argv)
    bad = _range_error(opts)
    if bad:
        return fail('replay', bad)
    try:
        remap = parse_remaps([*remap_items, *opts.remap])
    except ConsoleError as err:
        return fail('replay', err)
    profiles = fast_heartbeats()
    node = None
    status = 0
    try:
        # rclpy's signal handlers would invalidate the context under a publish in progress
        # (RCLError on SIGTERM): SIGINT/SIGTERM raise in the main thread instead
        rclpy.init(args=full, signal_handler_options=SignalHandlerOptions.NO)
        stop_on_signals()
        node = Replayer(opts.file, opts.topics, clock=opts.clock, remap=remap)
        if opts.wait_subscribers and not node.wait_subscribers(opts.wait_subscribers,
                                                               opts.timeout):
            raise ConsoleError(f'replay: fewer than {opts.wait_subscribers} subscribers '
                               f'after {opts.timeout:g} s')
        t0 = time.monotonic()
        n = node.play(rate=opts.rate, fast=opts.fast, batch=opts.batch,
                      clock_hz=opts.clock_hz)
        clock = (f'; /clock: {node.clock_ticks} messages ({node.clock_map.base})'
                 if opts.clock else '')
        print(f'replay: published {n} messages on {len(node.published)} topics in '
              f'{time.monotonic() - t0:.2f} s{clock}')
    except (ConsoleError, OSError) as err:
        status = fail('replay', err)
    except Terminated:
        n = sum(node.published.values()) if node is not None else 0
        print(f'replay: stopped by SIGTERM after {n} messages', file=sys.stderr)
        status = 128 + signal.SIGTERM
    except (KeyboardInterrupt, ExternalShutdownException):
        status = 130
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        if profiles is not None:
            os.unlink(profiles)
    return status


if __name__ == '__main__':
    sys.exit(main())
