"""The recorder node in process (publisher + Recorder in one executor) and its CLI errors."""

from __future__ import annotations

import os
from pathlib import Path
import resource
import signal
import subprocess
import sys

from geometry_msgs.msg import PoseStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from amphib_console.nodes.record import Recorder
from amphib_console.runmeta import run_metadata
from amphib_console.topics import leading_stamp_ns
from amphib_dynamics.mcap_bag import BagWriter

ROOT = Path(__file__).resolve().parents[3]
RECORD = ROOT / 'install' / 'amphib_console' / 'lib' / 'amphib_console' / 'record'


def test_leading_stamp_reads_le_and_be_cdr() -> None:
    from rclpy.serialization import serialize_message

    m = Imu()
    m.header.stamp.sec, m.header.stamp.nanosec = 12, 345_678_901
    assert leading_stamp_ns(serialize_message(m)) == 12_345_678_901
    be = b'\x00\x00\x00\x00' + (7).to_bytes(4, 'big') + (9).to_bytes(4, 'big')
    assert leading_stamp_ns(be) == 7_000_000_009
    assert leading_stamp_ns(b'\x00\x01\x00\x00') is None


def test_recorder_records_types_qos_stamps_and_metadata(ros, tmp_path: Path) -> None:
    pub_node = ros.node('test_pub')
    imu_pub = pub_node.create_publisher(Imu, 'rec_test/imu', QoSProfile(depth=100))
    be_pub = pub_node.create_publisher(
        PoseStamped, 'rec_test/pose',
        QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    tl_pub = pub_node.create_publisher(
        Clock, 'rec_test/clock',
        QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    # a second, best-effort publisher of the pose: each publisher's offer is recorded
    ros.node('test_pub2').create_publisher(
        PoseStamped, 'rec_test/pose', QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
    path = tmp_path / 'rec.mcap'
    meta = run_metadata(extra={'seed': '42', 'scenario': 'unit'})
    bag = BagWriter(path, chunk_time_s=0.05, metadata=meta)
    said: list[str] = []
    rec = Recorder(bag, ['rec_test/imu', 'rec_test/pose', 'rec_test/clock'],
                   discovery_timeout_s=10.0, announce=said.append, context=ros.context)
    ros.add(rec)
    ros.spin_until(lambda: rec.ready, 10.0, 'recorder ready')
    assert said and said[0].startswith('record: ready, 3 topics')
    n = 50
    for i in range(n):
        m = Imu()
        m.header.stamp.sec, m.header.stamp.nanosec = 100 + i, 1000 * i
        m.header.frame_id = str(i)
        imu_pub.publish(m)
        p = PoseStamped()
        p.header.stamp.sec = i
        be_pub.publish(p)
    c = Clock()
    c.clock.sec = 7
    tl_pub.publish(c)
    ros.spin_until(lambda: rec.received['/rec_test/imu'] == n
                   and rec.received['/rec_test/clock'] == 1, 10.0, 'all messages')
    bag.close()

    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert reader.get_header().profile == 'ros2'
        chans = {c.topic: c for c in summary.channels.values()}
        qos = {t: c.metadata['offered_qos_profiles'] for t, c in chans.items()}
        assert 'reliability: reliable' in qos['/rec_test/imu']
        assert 'reliability: best_effort' in qos['/rec_test/pose']
        assert 'durability: transient_local' in qos['/rec_test/clock']
        # one entry per publisher with what it offered, as rosbag2 records it (one preset
        # entry was written whatever the publishers; the depth stays what discovery gives)
        pose = qos['/rec_test/pose']
        assert pose.count('- history:') == 2, pose
        assert 'reliability: best_effort' in pose and 'reliability: reliable' in pose
        assert all(c.message_encoding == 'cdr' for c in chans.values())
        assert {s.name for s in summary.schemas.values()} == {
            'sensor_msgs/msg/Imu', 'geometry_msgs/msg/PoseStamped', 'rosgraph_msgs/msg/Clock'}
        assert summary.statistics.chunk_count >= 1
        seen = []
        for _, _ch, msg, dec in reader.iter_decoded_messages(topics=['/rec_test/imu']):
            seen.append(int(dec.header.frame_id))
            assert msg.publish_time == (100 + seen[-1]) * 10**9 + 1000 * seen[-1]
            assert abs(msg.log_time - msg.publish_time) > 10**12  # log = wall receive time
        assert seen == list(range(n))
        meta_rec = {m.name: m.metadata for m in reader.iter_metadata()}
    assert meta_rec['amphib_run']['seed'] == '42'
    assert meta_rec['amphib_run']['software_version']


def _record(*args: str, env: dict[str, str] | None = None,
            preexec=None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(RECORD), *args], capture_output=True, text=True, timeout=60,
                          env=env, preexec_fn=preexec, check=False)


def test_record_refuses_existing_file_and_unwritable_dir_in_one_line(tmp_path: Path) -> None:
    existing = tmp_path / 'x.mcap'
    existing.write_bytes(b'keep')
    r = _record('-o', str(existing), '--duration', '0.1')
    assert r.returncode == 1 and 'exists' in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and 'Traceback' not in r.stderr
    assert existing.read_bytes() == b'keep'
    # A folder that cannot be created, for any user (root included): a path under a file.
    blocker = tmp_path / 'plain-file'
    blocker.write_text('not a folder')
    r = _record('-o', str(blocker / 'a' / 'x.mcap'), '--duration', '0.1')
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1
    assert 'Traceback' not in r.stderr and str(blocker) in r.stderr


@pytest.mark.parametrize('args, says', [
    (['--duration', '-1'], '--duration -1: must be in (0, 100000] s'),
    (['--duration', 'nan'], '--duration nan: must be in (0, 100000] s'),
    (['--duration', 'inf'], '--duration inf: must be in (0, 100000] s'),
    (['--duration', '0'], '--duration 0: must be in (0, 100000] s'),
    (['--discovery-timeout', '-1'], '--discovery-timeout -1: must be in [0, 3600] s'),
    (['--discovery-timeout', 'nan'], '--discovery-timeout nan: must be in [0, 3600] s'),
    (['--depth', '0'], '--depth 0: must be in [1, 100000]'),
    (['--topics', 'imu/data', 'bad!topic'], "--topics 'bad!topic': not a valid topic name"),
    (['--wait-for', 'a b'], "--wait-for 'a b': not a valid topic name"),
    (['--scenario', 'BINARY'], 'not UTF-8 text (byte 0x80 at offset 128)'),
])
def test_record_bad_options_refused_in_one_line_before_any_file(
        tmp_path: Path, args: list[str], says: str) -> None:
    """Out-of-range numbers (once accepted: an empty recording, exit 0), bad topic names
    (once a traceback from a timer) and a binary scenario: one line, exit 1, no file."""
    binary = tmp_path / 'binary.bin'
    binary.write_bytes(bytes(range(256)) * 16)
    args = [str(binary) if a == 'BINARY' else a for a in args]
    out = tmp_path / 'never.mcap'
    r = _record('-o', str(out), *args, *([] if '--duration' in args else ['--duration', '1']))
    assert r.returncode == 1, (r.returncode, r.stderr)
    assert 'Traceback' not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert r.stderr.startswith('record: ') and says in r.stderr, r.stderr
    assert not out.exists()


def test_record_disk_full_exits_1_keeping_what_was_recorded(ros, tmp_path: Path) -> None:
    """A file-size limit (EFBIG, like ENOSPC for the writer) mid-run: one line, exit 1, and
    the chunks written before the error are recoverable."""
    pub_node = ros.node('full_pub')
    pub = pub_node.create_publisher(Imu, 'full_test/imu', QoSProfile(depth=1000))
    out = tmp_path / 'full.mcap'
    limit = 60_000

    def small_disk() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    env = dict(os.environ)
    proc = subprocess.Popen(
        [str(RECORD), '-o', str(out), '--topics', 'full_test/imu', '--wait-for',
         'full_test/imu', '--chunk-time', '0.05', '--discovery-timeout', '20'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        preexec_fn=small_disk)
    try:
        ros.spin_until(lambda: pub.get_subscription_count() > 0, 20.0, 'recorder match')
        m = Imu()
        i = 0
        while proc.poll() is None and i < 200_000:
            m.header.frame_id = f'{i:08d}' + 'x' * 200
            pub.publish(m)
            i += 1
            if i % 200 == 0:
                ros.spin_until(lambda: True, 1.0, '')
                try:
                    proc.wait(0.01)
                except subprocess.TimeoutExpired:
                    pass
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err
    lines = [ln for ln in err.strip().splitlines() if ln.startswith('record:')]
    assert len(lines) == 1 and 'Traceback' not in err, err
    assert 'write failed' in lines[0]
    assert 0 < out.stat().st_size <= limit
    from amphib_console.recover import recover
    rep = recover(out, tmp_path / 'rebuilt.mcap')
    assert rep.messages > 0


if __name__ == '__main__':
    sys.exit(pytest.main([__file__, '-q']))


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_leaves_a_complete_indexed_file_with_every_delivered_message(
        ros, tmp_path: Path, sig: int) -> None:
    from rclpy.duration import Duration

    from amphib_dynamics.mcap_bag import bag_topics

    topic = f'sig_test_{int(sig)}/imu'
    pub = ros.node(f'sig_pub_{int(sig)}').create_publisher(Imu, topic, QoSProfile(depth=1000))
    out = tmp_path / 'sig.mcap'
    proc = subprocess.Popen(
        [str(RECORD), '-o', str(out), '--topics', topic, '--discovery-timeout', '20'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        ros.spin_until(lambda: pub.get_subscription_count() > 0, 20.0, 'recorder match')
        for i in range(300):
            m = Imu()
            m.header.frame_id = str(i)
            pub.publish(m)
        assert pub.wait_for_all_acked(Duration(seconds=10))   # all in the recorder's reader
        proc.send_signal(sig)
        out_text, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert 'wrote 300 messages' in out_text
    assert bag_topics(out)['/' + topic] == ('sensor_msgs/msg/Imu', 300)   # indexed summary


def test_duration_counts_from_ready_after_discovery(ros, tmp_path: Path) -> None:
    """`record --duration 2` with the publisher joining 1.5 s after the recorder starts:
    'ready' waits until discovery has found it (an empty graph early on is not a graph
    without publishers), and the 2 s count from 'ready': about 2 s of the 100 Hz stream are
    in the file (ready came at once and the duration ran from start: ~0.5 s kept)."""
    import time

    topic = 'late_pub/imu'
    out = tmp_path / 'late.mcap'
    proc = subprocess.Popen(
        [str(RECORD), '-o', str(out), '--topics', topic, '--duration', '2',
         '--discovery-timeout', '20'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        t_start = time.monotonic()
        while time.monotonic() - t_start < 1.5:
            ros.executor.spin_once(timeout_sec=0.05)
        pub = ros.node('late_pub').create_publisher(Imu, topic, QoSProfile(depth=1000))
        next_t = time.monotonic()
        while proc.poll() is None and time.monotonic() - t_start < 30.0:
            pub.publish(Imu())
            next_t += 0.01
            ros.executor.spin_once(timeout_sec=max(0.0, next_t - time.monotonic()))
        out_text, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    ready = [ln for ln in out_text.splitlines() if ln.startswith('record: ready')]
    assert ready and 'no publisher yet' not in ready[0], out_text
    with open(out, 'rb') as f:
        stamps = [m.log_time for _, _, m in make_reader(f).iter_messages()]
    span_s = (max(stamps) - min(stamps)) * 1e-9
    assert len(stamps) >= 120 and span_s >= 1.5, (len(stamps), span_s)


def test_record_validates_scenario_and_output_before_the_file_exists(tmp_path: Path) -> None:
    """``record --scenario list.yaml`` (a YAML list) exited 0 and stored it with no
    amphib_parameters and no warning; ``-o adir`` (a folder) said ``exists``."""
    from amphib_console.errors import ConsoleError  # noqa: PLC0415
    from amphib_console.nodes.record import _open_bag, _parser  # noqa: PLC0415

    out = tmp_path / 'r.mcap'
    listed = tmp_path / 'list.yaml'
    listed.write_text('- a\n- b\n')
    unknown = tmp_path / 'unknown.yaml'
    unknown.write_text('name: x\nturbo: true\n')
    folder = tmp_path / 'adir'
    folder.mkdir()
    for args, says in (
            (['-o', str(out), '--scenario', str(listed)],
             f'record: --scenario {listed}: expected a mapping with keys name, '),
            (['-o', str(out), '--scenario', str(unknown)],
             f'record: --scenario {unknown}: turbo: unknown key'),
            (['-o', str(out), '--scenario', str(folder)],
             f'record: scenario {folder}: is a directory'),
            (['-o', str(folder)], f'record: {folder}: is a directory'),
            (['-o', str(tmp_path / 'nodir' / 'r.mcap')],
             f'record: {tmp_path / "nodir" / "r.mcap"}: folder '),
    ):
        with pytest.raises(ConsoleError) as err:
            _open_bag(_parser().parse_args(args)).close()
        assert str(err.value).startswith(says), (args, str(err.value))
        assert not out.exists()
    good = tmp_path / 'good.yaml'
    good.write_text('name: ok\nduration_s: 1e1\n')
    bag = _open_bag(_parser().parse_args(['-o', str(out), '--scenario', str(good)]))
    bag.close()
    from amphib_dynamics.mcap_bag import bag_metadata  # noqa: PLC0415
    assert bag_metadata(out)['amphib_run']['scenario'] == 'ok'
    assert 'amphib_parameters' in bag_metadata(out)


def test_recorder_resolves_topics_through_the_remap_rules(ros, tmp_path: Path) -> None:
    """``record --topics remap_test/imu --ros-args -r remap_test/imu:=/remap_test/my_imu``
    records the remapped topic, as the node's own subscription would resolve it (the
    recorder resolved names itself, ignored the rule and recorded nothing)."""
    pub = ros.node('remap_pub').create_publisher(Imu, '/remap_test/my_imu',
                                                 QoSProfile(depth=100))
    path = tmp_path / 'remap.mcap'
    bag = BagWriter(path, chunk_time_s=0.05)
    rec = Recorder(bag, ['remap_test/imu'], wait_for=['remap_test/imu'],
                   discovery_timeout_s=5.0, announce=lambda _line: None, context=ros.context,
                   cli_args=['--ros-args', '-r', 'remap_test/imu:=/remap_test/my_imu'])
    ros.add(rec)
    got: list[str] = []

    def ready_after_a_message() -> bool:   # --wait-for: ready once a message came through
        if len(got) < 200:
            pub.publish(Imu())
            got.append('')
        return rec.ready
    ros.spin_until(ready_after_a_message, 10.0, 'recorder ready')
    assert rec.received.get('/remap_test/my_imu', 0) > 0, rec.received
    bag.close()
    from amphib_dynamics.mcap_bag import bag_topics  # noqa: PLC0415
    assert set(bag_topics(path)) == {'/remap_test/my_imu'}


def test_record_under_use_sim_time_with_the_sim_idle_gets_ready_and_logs_sim_time(
        ros, tmp_path: Path) -> None:
    """A ``/**: use_sim_time: true`` params file (the simulation habit) while the sim is
    IDLE (``/clock`` published, standing still at 42 s): the recorder says ready, records,
    and its log_time is the sim time of receipt (as ``ros2 bag record --use-sim-time``).
    Its graph-poll and chunk timer ran on the node's clock, frozen sim time: it never said
    ready, subscribed to nothing, and ``console run`` waited for it in vain."""
    import time

    node = ros.node('simtime_pub')
    clock_pub = node.create_publisher(Clock, '/clock', 10)
    imu_pub = node.create_publisher(Imu, 'simtime_test/imu', QoSProfile(depth=1000))
    idle = Clock()
    idle.clock.sec = 42
    node.create_timer(0.01, lambda: clock_pub.publish(idle))   # wall-clock timer
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    use_sim_time: true\n')
    out = tmp_path / 'simtime.mcap'
    proc = subprocess.Popen(
        [str(RECORD), '-o', str(out), '--topics', 'simtime_test/imu', '--duration', '1',
         '--wait-for', 'simtime_test/imu', '--discovery-timeout', '20',
         '--ros-args', '--params-file', str(params)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        ros.spin_until(lambda: imu_pub.get_subscription_count() > 0, 20.0, 'recorder match')
        # the recorder's clock has taken /clock once it holds a message stamped 42 s; then
        # stream until it exits (--duration 1 counts from `ready`, on the steady clock)
        t_end = time.monotonic() + 40.0
        while proc.poll() is None and time.monotonic() < t_end:
            imu_pub.publish(Imu())
            ros.executor.spin_once(timeout_sec=0.01)
        assert proc.poll() is not None, 'record never finished: stuck before ready?'
        out_text, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert 'record: ready, 1 topics' in out_text, out_text
    with open(out, 'rb') as f:
        logs = [m.log_time for _, _, m in make_reader(f).iter_messages()]
    assert len(logs) > 20, len(logs)
    # after the first /clock, every log_time is the sim time (42 s), not the wall clock
    assert logs[-1] == 42 * 10**9 and set(logs) <= {0, 42 * 10**9}, sorted(set(logs))
