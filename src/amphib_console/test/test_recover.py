"""A recording SIGKILLed mid-run is rebuilt by ``recover`` losing at most 0.5 s."""

from __future__ import annotations

import os
from pathlib import Path
import re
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


# -- damaged chunks, broken framing, write failures ---------------------------------------
T0_NS = 1_700_000_000_000_000_000      # log times of wall-clock size, as live recordings have
DT_NS = 20_000_000


def _truth(n: int = 200) -> list[tuple[str, int, int, str]]:
    """(topic, log time, publish time, text) of ``n`` messages at 50 Hz on two topics, with
    random text (seeded) so that chunks do not compress away."""
    import random  # noqa: PLC0415

    rng = random.Random(13)
    return [('/a' if i % 2 == 0 else '/b', T0_NS + i * DT_NS, T0_NS + i * DT_NS - 5_000_000,
             ''.join(rng.choice('0123456789abcdef') for _ in range(120))) for i in range(n)]


def _write(path: Path, truth: list[tuple[str, int, int, str]]) -> None:
    """``truth`` with the project's writer, at once (frozen wall clock): a chunk per second
    of log time (BagWriter's batch policy), 50 messages each."""
    with BagWriter(path, chunk_time_s=1.0, clock=lambda: 0.0) as bag:
        bag.add_topic('/a', 'std_msgs/msg/String')
        bag.add_topic('/b', 'std_msgs/msg/String')
        for topic, log_ns, pub_ns, text in truth:
            bag.write_msg(topic, {'data': text}, log_time_ns=log_ns, publish_time_ns=pub_ns)


def _chunks(path: Path) -> list:
    """The chunk indexes of an intact file, in file order (read with the mcap reader)."""
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)


def _messages(path: Path) -> list[tuple[str, int, int, bytes, str]]:
    """(topic, log time, publish time, CDR bytes, decoded text) of an indexed file, in file
    order; the index must be sound (the rebuilt file is read as any reader would)."""
    with open(path, 'rb') as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        return [(ch.topic, m.log_time, m.publish_time, m.data, d.data)
                for _, ch, m, d in reader.iter_decoded_messages(log_time_order=False)]


def _patch(path: Path, at: int, new: bytes | None = None, flip: int = 0) -> None:
    """Overwrite bytes at ``at`` (same length: the record framing stays as it was) or flip
    ``flip`` of them."""
    data = bytearray(path.read_bytes())
    if new is not None:
        data[at:at + len(new)] = new
    for i in range(flip):
        data[at + i] ^= 0xA5
    path.write_bytes(bytes(data))


def _chunk_fields(path: Path, start: int) -> dict[str, int]:
    """Offsets of the fields of the chunk record at ``start``, from the MCAP layout: opcode
    (1), length (8), start, end, uncompressed size (8 each), CRC (4), compression (4-byte
    length + name), records (8-byte length + data)."""
    import struct  # noqa: PLC0415

    data = path.read_bytes()
    crc = start + 1 + 8 + 24
    (name_len,) = struct.unpack_from('<I', data, crc + 4)
    records = crc + 4 + 4 + name_len
    (data_len,) = struct.unpack_from('<Q', data, records)
    return {'length': start + 1, 'crc': crc, 'compression': crc + 4, 'data': records + 8,
            'data_len': data_len}


@pytest.mark.parametrize('where, error', [
    ('zstd frame magic', 'ZstdError'), ('middle of the compressed data', 'CRCValidation|Zstd'),
    ('stored CRC', 'CRCValidationError'),
    ('compression name length', 'McapError: its fields run past the record length')])
def test_damaged_middle_chunk_is_skipped_and_everything_after_it_recovered(
        tmp_path: Path, capsys, where: str, error: str) -> None:
    """recover stopped at the first bad chunk: a bit flip in chunk 2 of 4 lost chunks 2-4,
    exit 0 and not a word of the loss. Now the chunk is skipped by its length prefix, the
    messages before and after it are copied exactly, the loss is one line, exit 3."""
    truth = _truth()
    src = tmp_path / 'run.mcap'
    _write(src, truth)
    chunks = _chunks(src)
    assert len(chunks) == 4
    bad = chunks[1]
    fields = _chunk_fields(src, bad.chunk_start_offset)
    at = {'zstd frame magic': fields['data'],
          'middle of the compressed data': fields['data'] + fields['data_len'] // 2,
          'stored CRC': fields['crc'], 'compression name length': fields['compression']}[where]
    _patch(src, at, flip=4)
    intact = tmp_path / 'intact.mcap'
    _write(intact, truth)
    original = {(m[1], m[0]): m[3] for m in _messages(intact)}   # CDR bytes as written
    out = tmp_path / 'fixed.mcap'
    assert recover_main([str(src), str(out)]) == 3
    io = capsys.readouterr()
    lost = [t for t in truth if bad.message_start_time <= t[1] <= bad.message_end_time]
    kept = [t for t in truth if t not in lost]
    assert len(lost) == 50 and len(kept) == 150          # the truth model's chunking
    got = _messages(out)
    assert [(g[0], g[1], g[2], g[4]) for g in got] == kept   # exact texts and both times
    assert all(g[3] == original[(g[1], g[0])] for g in got)      # the very CDR bytes
    lines = io.err.strip().splitlines()
    assert len(lines) == 1 and 'Traceback' not in io.err, io.err
    assert lines[0].startswith(f'recover: {src}: damaged chunk at byte '
                               f'{bad.chunk_start_offset} skipped: 50 messages lost, '
                               'log time 1.000..1.980 s from the start ('), lines[0]
    assert re.search(error, lines[0]), lines[0]
    assert '150 messages on 2 topics recovered' in io.out


@pytest.mark.parametrize('damage', ['length past the end', 'opcode 0x00', 'cut'])
def test_broken_framing_ends_the_pass_keeping_what_precedes_it(
        tmp_path: Path, capsys, damage: str) -> None:
    """A broken framing stops the pass (no length to skip by): the chunks before it are
    copied exactly. A finished file (closing magic) stopped early has lost data: one line,
    exit 3 (it said nothing and exited 0; an opcode 0x00 was skipped silently by its
    garbage length). A killed recording's cut is its expected end: exit 0, as always."""
    import struct  # noqa: PLC0415

    truth = _truth()
    src = tmp_path / 'run.mcap'
    _write(src, truth)
    chunks = _chunks(src)
    k = 1 if damage == 'opcode 0x00' else 2                  # the first chunk not kept
    start = chunks[k].chunk_start_offset
    if damage == 'length past the end':
        _patch(src, start + 1, struct.pack('<Q', src.stat().st_size))
    elif damage == 'opcode 0x00':
        _patch(src, start, b'\x00')
    else:
        src.write_bytes(src.read_bytes()[: start + chunks[k].chunk_length // 2])
    out = tmp_path / 'fixed.mcap'
    status = recover_main([str(src), str(out)])
    io = capsys.readouterr()
    kept = [t for t in truth if t[1] < chunks[k].message_start_time]
    assert [(g[0], g[1], g[2], g[4]) for g in _messages(out)] == kept
    assert f'stopped at byte {start} of {src.stat().st_size}' in io.out
    if damage == 'cut':
        assert status == 0 and io.err == ''
        return
    assert status == 3
    lines = io.err.strip().splitlines()
    assert len(lines) == 1 and 'Traceback' not in io.err, io.err
    assert lines[0].startswith(f'recover: {src}: reading stopped at byte {start} of a '
                               f'finished file (it ends with the MCAP magic): nothing in '
                               f'bytes {start}..{src.stat().st_size} is recovered ('), lines[0]
    assert ('invalid opcode 0x00' if damage == 'opcode 0x00' else 'chunk record at byte') \
        in lines[0]


def test_write_failure_is_one_line_naming_the_output_and_leaves_the_input(tmp_path) -> None:
    """A full disk (here a file-size limit: EFBIG, as ENOSPC for the writer) while writing
    the output was ``recover: File too large``: no file named, no word that it was the
    write. Now the output is named as a write failure; it is removed, the input untouched."""
    import hashlib  # noqa: PLC0415
    import resource  # noqa: PLC0415

    src = tmp_path / 'run.mcap'
    _write(src, _truth())
    digest = hashlib.sha256(src.read_bytes()).hexdigest()
    limit = src.stat().st_size // 4

    def small_disk() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    out = tmp_path / 'fixed.mcap'
    r = subprocess.run([str(RECORD.with_name('recover')), str(src), str(out)],
                       capture_output=True, text=True, timeout=60, check=False,
                       preexec_fn=small_disk)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 1 and len(lines) == 1 and 'Traceback' not in r.stderr, r.stderr
    assert lines[0] == (f'recover: {out}: write failed (File too large); nothing written, '
                        f'{src} is untouched')
    assert not out.exists()
    assert hashlib.sha256(src.read_bytes()).hexdigest() == digest


def test_read_error_is_damage_of_the_input_not_a_write_failure(tmp_path: Path, capsys,
                                                                monkeypatch) -> None:
    """A bad sector (EIO) in chunk 3 of a killed recording was ``recover: Input/output
    error``, exit 1, nothing written. A read error is one of ``mcap_bag.READ_ERRORS``: the
    pass stops there, keeps the chunks before it, and since it stopped before the end of
    the file, says what was not read: exit 3."""
    import errno  # noqa: PLC0415
    import io  # noqa: PLC0415

    import amphib_console.recover as recover_module  # noqa: PLC0415

    truth = _truth()
    intact = tmp_path / 'intact.mcap'
    _write(intact, truth)
    chunks = _chunks(intact)
    src = tmp_path / 'killed.mcap'        # cut inside its last chunk, as a killed recorder
    src.write_bytes(intact.read_bytes()[: chunks[3].chunk_start_offset + 100])
    bad = range(chunks[2].chunk_start_offset + 40, chunks[2].chunk_start_offset + 140)

    class BadSector(io.BufferedReader):
        def read(self, n: int | None = -1) -> bytes:
            pos = self.tell()
            end = pos + n if n is not None and n >= 0 else src.stat().st_size
            if pos < bad.stop and end > bad.start:
                raise OSError(errno.EIO, os.strerror(errno.EIO))
            return super().read(n)

    real_open = open

    def open_with_bad_sector(file, mode='r', *args, **kwargs):
        if Path(file) == src and mode == 'rb':
            return BadSector(io.FileIO(file, 'rb'))
        return real_open(file, mode, *args, **kwargs)

    monkeypatch.setattr(recover_module, 'open', open_with_bad_sector, raising=False)
    out = tmp_path / 'fixed.mcap'
    assert recover_main([str(src), str(out)]) == 3
    err = capsys.readouterr().err
    start, size = chunks[2].chunk_start_offset, src.stat().st_size
    assert err.strip() == (f'recover: {src}: reading stopped at byte {start} before the end '
                           f'of the file: nothing in bytes {start}..{size} is recovered '
                           f'(OSError: [Errno 5] {os.strerror(errno.EIO)})')
    kept = [t for t in truth if t[1] < chunks[2].message_start_time]
    assert [(g[0], g[1], g[2], g[4]) for g in _messages(out)] == kept
