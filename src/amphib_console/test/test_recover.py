"""A recording SIGKILLed mid-run is rebuilt by ``recover`` losing at most 0.5 s."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import time

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Imu

from amphib_console.recover import main as recover_main
from amphib_console.recover import recover
from amphib_dynamics.mcap_bag import BagError, BagWriter, bag_topics

ROOT = Path(__file__).resolve().parents[3]
RECORD = ROOT / 'install' / 'amphib_console' / 'lib' / 'amphib_console' / 'record'
RATE_HZ = 200.0


def test_sigkilled_recording_recovers_all_but_the_last_half_second(ros, tmp_path: Path) -> None:
    node = ros.node('recover_pub')
    pub = node.create_publisher(Imu, 'recover_test/imu', QoSProfile(depth=1000))
    out = tmp_path / 'killed.mcap'
    proc = subprocess.Popen(
        [str(RECORD), '-o', str(out), '--topics', 'recover_test/imu',
         '--wait-for', 'recover_test/imu', '--discovery-timeout', '20'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=dict(os.environ),
        start_new_session=True)
    try:
        ros.spin_until(lambda: pub.get_subscription_count() > 0, 20.0, 'recorder match')
        sent_at: list[int] = []   # wall time of each publish, ns
        t0 = time.monotonic()
        i = 0
        while time.monotonic() - t0 < 3.0:   # paced publishing, not a sleep-to-wait
            if time.monotonic() - t0 >= i / RATE_HZ:
                m = Imu()
                m.header.frame_id = str(i)
                sent_at.append(time.time_ns())
                pub.publish(m)
                i += 1
            ros.executor.spin_once(timeout_sec=0.001)
        t_kill = time.time_ns()
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
    with pytest.raises(BagError):   # the killed file has no summary
        bag_topics(out)
    fixed = tmp_path / 'fixed.mcap'
    rep = recover(out, fixed)
    assert rep.reason != 'complete'
    with open(fixed, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        ids = [int(d.header.frame_id) for _, _, _, d in reader.iter_decoded_messages()]
    assert ids == list(range(len(ids))), 'recovered messages must be the first N, in order'
    assert rep.messages == len(ids) > 0
    # Every message sent more than 0.5 s before the kill is in the rebuilt file.
    must_have = sum(1 for t in sent_at if t < t_kill - 500_000_000)
    assert len(ids) >= must_have, (len(ids), must_have, len(sent_at))
    assert bag_topics(fixed)['/recover_test/imu'][1] == len(ids)


def test_recover_intact_file_is_complete_and_refuses_overwrite(tmp_path: Path, capsys) -> None:
    src = tmp_path / 'ok.mcap'
    with BagWriter(src, metadata={'amphib_run': {'seed': '1'}}) as bag:
        bag.add_topic('/x', 'std_msgs/msg/String')
        for k in range(10):
            bag.write_msg('/x', {'data': str(k)}, log_time_ns=k)
    out = tmp_path / 'copy.mcap'
    rep = recover(src, out)
    assert rep.reason == 'complete' and rep.messages == 10
    with open(out, 'rb') as f:
        assert {m.name for m in make_reader(f).iter_metadata()} == {'amphib_run'}
    assert recover_main([str(src), str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert 'exists' in err and len(err.splitlines()) == 1


@pytest.mark.parametrize('content', [b'', b'not an mcap file at all', b'\x89MCAP0\r\n\x01'])
def test_recover_bad_input_one_line(tmp_path: Path, content: bytes) -> None:
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(content)
    r = subprocess.run([str(RECORD.with_name('recover')), str(bad), str(tmp_path / 'o.mcap')],
                       capture_output=True, text=True, timeout=60, check=False)
    assert r.returncode == 1
    assert len(r.stderr.strip().splitlines()) == 1 and 'Traceback' not in r.stderr


def test_nothing_recovered_is_an_error_and_leaves_no_file(tmp_path: Path, capsys) -> None:
    """A file cut inside its first chunk gave ``0 messages on 0 topics recovered``, exit 0,
    and an empty output file."""
    src = tmp_path / 'full.mcap'
    with BagWriter(src) as bag:
        bag.add_topic('/x', 'std_msgs/msg/String')
        for k in range(200):
            bag.write_msg('/x', {'data': 'x' * 100}, log_time_ns=k)
    with open(src, 'rb') as f:
        summary = make_reader(f).get_summary()
    (chunk,) = summary.chunk_indexes
    cut = tmp_path / 'cut.mcap'                 # inside its only chunk
    cut.write_bytes(src.read_bytes()[: chunk.chunk_start_offset + chunk.chunk_length // 2])
    out = tmp_path / 'out.mcap'
    assert recover_main([str(cut), str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert '\n' not in err and err.startswith(f'recover: {cut}: no message recovered')
    assert not out.exists()
    folder = tmp_path / 'adir'
    folder.mkdir()
    assert recover_main([str(src), str(folder)]) == 1
    assert capsys.readouterr().err.strip() == f'recover: {folder}: is a directory'


def test_tank_test_bag_cut_in_half_keeps_the_seconds_before_the_cut(tmp_path: Path) -> None:
    """A batch-written bag (tank_test, sim --batch) was one chunk: cut anywhere, nothing was
    recovered. Chunked by log time now, a cut loses about the last second before it."""
    from amphib_dynamics.tank import TankTestConfig, run_tank_test, write_mcap  # noqa: PLC0415

    rec = run_tank_test(TankTestConfig(duration_s=12.0, rate_hz=100.0))
    src = tmp_path / 'a.mcap'
    write_mcap(rec, src)
    half = tmp_path / 'half.mcap'
    half.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    rep = recover(half, tmp_path / 'fixed.mcap')
    total = 2 * len(rec.t_s)
    assert rep.messages >= 0.4 * total, (rep.messages, total)
    assert rep.last_log_time_ns - rep.first_log_time_ns >= 0.4 * (rec.t_s[-1] - rec.t_s[0]) * 1e9
