"""``replay FILE.mcap``: publish a recording back onto its topics.

Each channel gets a publisher of its recorded type (class resolved from the schema name,
QoS from the channel's ``offered_qos_profiles``) and the recorded CDR bytes are published
unchanged (``Publisher.publish(bytes)``, no deserialization). Messages go out in log-time
order, paced by their log timestamps (``--rate R`` scales, e.g. 2 = twice as fast), or with
``--fast`` as fast as the subscribers keep up: after every ``--batch`` messages on a
topic the publisher waits until all its (reliable) subscribers acknowledged them.
``--clock`` also publishes ``/clock`` with the playback time (the log time) at ``--clock-hz``
and skips a recorded ``/clock``. ``--topics`` limits the replay; ``--wait-subscribers N``
waits (bounded by ``--timeout``) until each publisher has N subscribers before starting.

Usage::

    replay run.mcap [--rate 1.0 | --fast] [--clock] [--topics vehicle/state imu/data]
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import signal
import struct
import sys
import time
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader
import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

from amphib_console.errors import ConsoleError
from amphib_console.nodes.rosutil import (
    MAX_WAIT_S,
    Terminated,
    message_class,
    publisher_qos,
    stop_on_signals,
)
from amphib_console.topics import resolve_topic
from amphib_dynamics.nodes.rt import own_args


def _qos_name(meta: dict[str, str]) -> str:
    text = meta.get('offered_qos_profiles', '')
    if 'best_effort' in text:
        return 'best_effort'
    if 'transient_local' in text:
        return 'reliable_transient_local'
    return 'reliable'


class Replayer(Node):
    """Publishes the messages of one MCAP file.

    Parameters
    ----------
    path : str
        Recording (.mcap, indexed; use ``recover`` on a killed one).
    topics : sequence of str, optional
        Only these topics.
    clock : bool
        Publish ``/clock`` from the playback time.
    **kwargs
        Passed to :class:`rclpy.node.Node`.
    """

    def __init__(self, path: str, topics: Sequence[str] | None = None, *, clock: bool = False,
                 depth: int = 1000, **kwargs: Any):
        super().__init__('replay', **kwargs)
        self.path = path
        try:
            self._f = open(path, 'rb')  # noqa: SIM115 - closed in destroy_node
            self._reader = make_reader(self._f)
            summary = self._reader.get_summary()
        except OSError as err:
            raise ConsoleError(f'replay: {path}: {err.strerror}') from None
        except (McapError, ValueError, EOFError, struct.error) as err:
            raise ConsoleError(f'replay: {path}: not a readable MCAP ({err})') from None
        if summary is None:
            raise ConsoleError(f'replay: {path}: no index (killed recording?): run '
                               '`recover` first')
        ns = self.get_namespace()
        wanted = None if topics is None else {resolve_topic(t, ns) for t in topics}
        self._pubs: dict[int, Any] = {}
        self.clock = clock
        for cid, ch in summary.channels.items():
            if wanted is not None and ch.topic not in wanted:
                continue
            if clock and ch.topic == '/clock':
                continue
            schema = summary.schemas.get(ch.schema_id)
            if schema is None or ch.message_encoding != 'cdr':
                self.get_logger().warning(f'{ch.topic}: not CDR with a ROS 2 schema, skipped')
                continue
            cls = message_class(schema.name)
            self._pubs[cid] = self.create_publisher(
                cls, ch.topic, publisher_qos(_qos_name(dict(ch.metadata)), depth))
        if wanted is not None:
            missing = wanted - {summary.channels[c].topic for c in self._pubs}
            if missing:
                raise ConsoleError(f'replay: {path}: no topic {", ".join(sorted(missing))}')
        self._clock_pub = self.create_publisher(Clock, '/clock', 10) if clock else None
        self.published: dict[str, int] = {}

    def wait_subscribers(self, n: int, timeout_s: float) -> bool:
        """Until every publisher has ``n`` subscribers (or the timeout)."""
        deadline = time.monotonic() + timeout_s
        while any(p.get_subscription_count() < n for p in self._pubs.values()):
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True

    def play(self, *, rate: float = 1.0, fast: bool = False, batch: int = 100,
             clock_hz: float = 100.0) -> int:
        """Publish everything; returns the number of messages published."""
        t0_wall = time.monotonic()
        t0_log: int | None = None
        next_clock = 0
        total = 0
        since_ack: dict[int, int] = {}
        for _, channel, message in self._reader.iter_messages(log_time_order=True):
            pub = self._pubs.get(channel.id)
            if pub is None:
                continue
            if t0_log is None:
                t0_log = message.log_time
            if not fast:
                due = t0_wall + (message.log_time - t0_log) * 1e-9 / rate
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            if self._clock_pub is not None and message.log_time >= next_clock:
                c = Clock()
                c.clock.sec, c.clock.nanosec = divmod(message.log_time, 1_000_000_000)
                self._clock_pub.publish(c)
                next_clock = message.log_time + int(1e9 / clock_hz)
            pub.publish(message.data)
            total += 1
            self.published[channel.topic] = self.published.get(channel.topic, 0) + 1
            if fast:
                k = since_ack.get(channel.id, 0) + 1
                if k >= batch:
                    pub.wait_for_all_acked(Duration(seconds=10))
                    k = 0
                since_ack[channel.id] = k
        # Paced too: a reliable subscriber that matched this writer a moment after it first
        # published gets the early samples only by retransmission (after a heartbeat), so
        # leaving before they are acknowledged would lose them (seen once in CI).
        for pub in self._pubs.values():
            pub.wait_for_all_acked(Duration(seconds=10))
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
                   help='as fast as the subscribers keep up (reliable acknowledgements)')
    p.add_argument('--clock', action='store_true', help='publish /clock from the log time')
    p.add_argument('--clock-hz', type=float, default=100.0, help='/clock rate (Hz)')
    p.add_argument('--topics', nargs='+', metavar='TOPIC', help='only these topics')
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


def main(args: list[str] | None = None) -> int:
    """Entry point of ``replay``; returns the exit status."""
    argv = own_args('replay', list(args if args is not None else sys.argv))[1:]
    opts = _parser().parse_args(argv)
    if (not 0 < opts.rate <= MAX_RATE or not 0 < opts.clock_hz <= MAX_RATE
            or opts.batch < 1 or opts.wait_subscribers < 0):
        print(f'replay: --rate and --clock-hz must be in (0, {MAX_RATE:g}], --batch >= 1, '
              '--wait-subscribers >= 0', file=sys.stderr)
        return 1
    if not 0 < opts.timeout <= MAX_WAIT_S:
        print(f'replay: --timeout {opts.timeout:g}: must be in (0, {MAX_WAIT_S:g}] s',
              file=sys.stderr)
        return 1
    # rclpy's signal handlers would invalidate the context under a publish in progress
    # (RCLError on SIGTERM): SIGINT/SIGTERM raise in the main thread instead
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop_on_signals()
    node = None
    status = 0
    try:
        node = Replayer(opts.file, opts.topics, clock=opts.clock)
        if opts.wait_subscribers and not node.wait_subscribers(opts.wait_subscribers,
                                                               opts.timeout):
            raise ConsoleError(f'replay: fewer than {opts.wait_subscribers} subscribers '
                               f'after {opts.timeout:g} s')
        t0 = time.monotonic()
        n = node.play(rate=opts.rate, fast=opts.fast, batch=opts.batch,
                      clock_hz=opts.clock_hz)
        print(f'replay: published {n} messages on {len(node.published)} topics in '
              f'{time.monotonic() - t0:.2f} s')
    except ConsoleError as err:
        print(err, file=sys.stderr)
        status = 1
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
    return status


if __name__ == '__main__':
    sys.exit(main())
