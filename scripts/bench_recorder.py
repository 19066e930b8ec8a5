#!/usr/bin/env python3
"""Recorder benchmark: messages lost at a given aggregate rate, over real DDS processes.

Starts the ``record`` executable and a publisher process (this file with ``--publisher``)
that publishes ``sensor_msgs/Imu`` round-robin on ``--topics`` topics at ``--rate`` msg/s
aggregate for ``--duration`` s, every message carrying its sequence number in
``header.frame_id``. When the publisher is done (and DDS has acknowledged everything), the
recorder gets SIGINT; the bag is then read back with the ``mcap`` reader and the ROS 2
decoder of ``mcap_ros2`` and every sequence number is checked. Prints a JSON line:
published, recorded, lost, duplicates, achieved rate, recorder CPU share, file size.

Usage (after ``source scripts/env.sh``)::

    python scripts/bench_recorder.py --rate 2000 --duration 60 [--executor events|single]
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parent.parent
RECORD = ROOT / 'install' / 'amphib_console' / 'lib' / 'amphib_console' / 'record'


def publisher(rate: float, duration: float, n_topics: int) -> int:
    """Publish at ``rate`` msg/s for ``duration`` s; print a JSON count line."""
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import Imu

    rclpy.init()
    node = rclpy.create_node('bench_pub')
    pubs = [node.create_publisher(Imu, f'bench/imu{k}', QoSProfile(depth=1000))
            for k in range(n_topics)]
    deadline = time.monotonic() + 30
    while any(p.get_subscription_count() == 0 for p in pubs):
        if time.monotonic() > deadline:
            print('bench: recorder never subscribed', file=sys.stderr)
            return 1
        time.sleep(0.01)
    counts = [0] * n_topics
    msg = Imu()
    t0 = time.monotonic()
    i = 0
    late_max = 0.0
    while True:
        now = time.monotonic()
        due = int((now - t0) * rate)
        if now - t0 >= duration:
            break
        while i < due:
            k = i % n_topics
            msg.header.frame_id = str(counts[k])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(i, 1_000_000_000)
            pubs[k].publish(msg)
            counts[k] += 1
            i += 1
        late_max = max(late_max, time.monotonic() - now)
        time.sleep(0.002)
    elapsed = time.monotonic() - t0
    acked = all(p.wait_for_all_acked(Duration(seconds=10)) for p in pubs)
    print(json.dumps({'published': counts, 'elapsed_s': elapsed, 'acked': acked}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process (Linux /proc)."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def bench(rate: float, duration: float, n_topics: int, executor: str, out: Path) -> dict:
    """Run recorder + publisher, return the result dict."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    env = dict(os.environ)
    env.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 60))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    topics = [f'bench/imu{k}' for k in range(n_topics)]
    rec = subprocess.Popen(
        [str(RECORD), '-o', str(out), '--topics', *topics, '--executor', executor,
         '--discovery-timeout', '30'],
        env=env, stdout=subprocess.PIPE, text=True, start_new_session=True)
    pub = subprocess.run(
        [sys.executable, __file__, '--publisher', '--rate', str(rate),
         '--duration', str(duration), '--topics', str(n_topics)],
        env=env, capture_output=True, text=True, check=False)
    rec_cpu = cpu_s(rec.pid)
    os.killpg(rec.pid, signal.SIGINT)
    rec_out, _ = rec.communicate(timeout=60)
    if pub.returncode != 0:
        raise SystemExit(f'bench: publisher failed: {pub.stderr.strip()[-500:]}')
    sent = json.loads(pub.stdout.strip().splitlines()[-1])
    seen: dict[str, list[int]] = {t: [] for t in topics}
    with open(out, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages():
            seen[channel.topic.lstrip('/')].append(int(msg.header.frame_id))
    lost = dups = 0
    for k, t in enumerate(topics):
        got = seen[t]
        lost += sent['published'][k] - len(set(got))
        dups += len(got) - len(set(got))
    total = sum(sent['published'])
    return {
        'rate_target': rate, 'duration_s': duration, 'topics': n_topics, 'executor': executor,
        'published': total, 'recorded': sum(len(v) for v in seen.values()), 'lost': lost,
        'duplicates': dups, 'achieved_rate': round(total / sent['elapsed_s'], 1),
        'recorder_cpu_share': round(rec_cpu / (sent['elapsed_s'] + 2.0), 3),
        'file_bytes': out.stat().st_size, 'record_rc': rec.returncode,
        'record_said': rec_out.strip().splitlines()[-1] if rec_out.strip() else '',
    }


def main() -> int:
    from _args import integer, real  # scripts/_args.py: run as a script
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--rate', type=real(1.0, 1.0e6), default=2000.0,
                   help='aggregate msg/s, 1 .. 1e6 (default 2000)')
    p.add_argument('--duration', type=real(0.1, 3600.0), default=60.0,
                   help='s of publishing, 0.1 .. 3600 (default 60)')
    p.add_argument('--topics', type=integer(1, 64), default=4,
                   help='number of topics, 1 .. 64 (default 4)')
    p.add_argument('--executor', choices=('events', 'single'), default='events')
    p.add_argument('--out', help='bag path (default: a temporary file)')
    p.add_argument('--publisher', action='store_true', help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.publisher:
        return publisher(a.rate, a.duration, a.topics)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(a.out) if a.out else Path(tmp) / 'bench.mcap'
        res = bench(a.rate, a.duration, a.topics, a.executor, out)
    print(json.dumps(res))
    return 0 if res['lost'] == 0 and res['record_rc'] == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
