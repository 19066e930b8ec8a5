"""``replay`` publishes a recording back with its types, bytes, order and pacing."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import time

import pytest
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Imu
from std_msgs.msg import String

from amphib_dynamics.mcap_bag import BagWriter

ROOT = Path(__file__).resolve().parents[3]
REPLAY = ROOT / 'install' / 'amphib_console' / 'lib' / 'amphib_console' / 'replay'
N = 60
DT_NS = 20_000_000    # 50 Hz in the recording -> 1.18 s of log time


def _bag(path: Path, prefix: str) -> None:
    with BagWriter(path) as bag:
        bag.add_topic(f'/{prefix}/imu', 'sensor_msgs/msg/Imu')
        bag.add_topic(f'/{prefix}/text', 'std_msgs/msg/String')
        for i in range(N):
            t = 1_000_000_000_000 + i * DT_NS
            bag.write_msg(f'/{prefix}/imu', {'header': {'frame_id': str(i)},
                                             'angular_velocity': {'x': 0.5 * i}}, t)
            if i % 10 == 0:
                bag.write_msg(f'/{prefix}/text', {'data': f'm{i}'}, t)


def _replay(ros, path: Path, prefix: str, *extra: str) -> tuple[list, list, list[float]]:
    node = ros.node(f'{prefix}_sub')
    imu: list[Imu] = []
    wall: list[float] = []
    text: list[str] = []
    node.create_subscription(Imu, f'/{prefix}/imu',
                             lambda m: (imu.append(m), wall.append(time.monotonic())),
                             QoSProfile(depth=1000))
    node.create_subscription(String, f'/{prefix}/text', lambda m: text.append(m.data),
                             QoSProfile(depth=1000))
    proc = subprocess.Popen([str(REPLAY), str(path), '--wait-subscribers', '1',
                             '--timeout', '20', *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))
    try:
        ros.spin_until(lambda: proc.poll() is not None and len(imu) >= N, 60.0,
                       'replay done and all messages received')
    finally:
        if proc.poll() is None:
            proc.kill()
        out, err = proc.communicate()
    assert proc.returncode == 0, err
    assert f'published {N + N // 10} messages on 2 topics' in out
    return imu, text, wall


def test_fast_replay_delivers_every_message_in_order_with_its_content(ros, tmp_path) -> None:
    path = tmp_path / 'r.mcap'
    _bag(path, 'rp_fast')
    imu, text, _ = _replay(ros, path, 'rp_fast', '--fast')
    assert [int(m.header.frame_id) for m in imu] == list(range(N))
    assert [m.angular_velocity.x for m in imu] == [0.5 * i for i in range(N)]
    assert text == [f'm{i}' for i in range(0, N, 10)]


def test_paced_replay_follows_log_time_scaled_by_rate(ros, tmp_path) -> None:
    path = tmp_path / 'p.mcap'
    _bag(path, 'rp_paced')
    imu, _, wall = _replay(ros, path, 'rp_paced', '--rate', '2')
    assert [int(m.header.frame_id) for m in imu] == list(range(N))
    gaps = sorted(b - a for a, b in zip(wall, wall[1:]))
    median = gaps[len(gaps) // 2]
    assert 0.7 * 0.010 < median < 1.5 * 0.010, median   # 20 ms recorded, at twice the speed
    expected = (N - 1) * DT_NS * 1e-9 / 2.0      # 0.59 s
    assert 0.7 * expected < wall[-1] - wall[0] < expected + 0.5


def test_replay_bad_inputs_one_line(tmp_path) -> None:
    bad = tmp_path / 'bad.mcap'
    bad.write_text('nope')
    good = tmp_path / 'g.mcap'
    _bag(good, 'rp_bad')
    for args in ([str(bad)], [str(tmp_path / 'missing.mcap')],
                 [str(good), '--topics', 'not/there'], [str(good), '--rate', '0'],
                 [str(good), '--timeout', 'nan'], [str(good), '--timeout', 'inf'],
                 [str(good), '--rate', 'inf'], [str(good), '--rate', 'nan'],
                 [str(good), '--wait-subscribers', '-1']):
        r = subprocess.run([str(REPLAY), *args], capture_output=True, text=True, timeout=60,
                           check=False)
        assert r.returncode == 1, (args, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1 and 'Traceback' not in r.stderr


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_a_replay_cleanly(ros, tmp_path, sig: int) -> None:
    """SIGTERM mid-replay ends it as SIGINT does: exit 128 + signal, no traceback (rclpy's
    handler once invalidated the context under a publish: RCLError); SIGTERM says so."""
    path = tmp_path / 'long.mcap'
    prefix = f'rp_sig{int(sig)}'
    with BagWriter(path) as bag:
        bag.add_topic(f'/{prefix}/text', 'std_msgs/msg/String')
        for i in range(500):                       # 10 s of log time at 50 Hz
            bag.write_msg(f'/{prefix}/text', {'data': str(i)}, 10**12 + i * DT_NS)
    got: list[str] = []
    ros.node(f'{prefix}_sub').create_subscription(
        String, f'/{prefix}/text', lambda m: got.append(m.data), QoSProfile(depth=1000))
    proc = subprocess.Popen([str(REPLAY), str(path), '--wait-subscribers', '1',
                             '--timeout', '20'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))
    try:
        ros.spin_until(lambda: len(got) >= 5, 30.0, 'replay under way')
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 128 + sig, (proc.returncode, err)
    assert 'Traceback' not in err, err
    if sig == signal.SIGTERM:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('replay: stopped by SIGTERM after '), err
    assert len(got) < 500
