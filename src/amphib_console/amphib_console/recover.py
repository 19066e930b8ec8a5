"""``recover IN.mcap OUT.mcap``: rebuild an indexed MCAP file from a killed recording.

A recorder killed with SIGKILL (or a power cut) leaves a file without a summary section,
which the indexed ``mcap`` reader refuses. This module makes one sequential
:class:`mcap.stream_reader.StreamReader` pass over what is readable, copies the header
profile, schemas, channels, messages, metadata and attachments into a fresh chunked and
indexed file, and stops at the first record that is cut short or fails its CRC (the chunk
the writer had not finished). Nothing recovered (not one message) is a failure: one line,
exit 1, and no output file is left. Pure: no rclpy.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass, field
import os
from pathlib import Path
import struct
import sys
from typing import IO, cast

from mcap.exceptions import McapError
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    Message,
    Metadata,
    Schema,
)
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer
import zstandard

from amphib_console.errors import ConsoleError, fail
from amphib_dynamics.outputs import OutputError, check_new_file


@dataclass
class RecoverReport:
    """What :func:`recover` salvaged.

    Attributes
    ----------
    messages : int
        Messages written to the output file.
    per_topic : dict[str, int]
        Messages per topic.
    first_log_time_ns, last_log_time_ns : int
        Log-time span of the recovered messages, ns (0 when none).
    stopped_at : int
        Byte offset in the input where reading stopped (the input size when it was clean).
    input_size : int
        Size of the input file, bytes.
    reason : str
        Why reading stopped: ``'complete'`` (a footer was read), ``'end of data'`` or the
        damage found (truncated record, CRC mismatch, ...).
    skipped_messages : int
        Messages whose channel record was never seen (cannot be written).
    """

    messages: int = 0
    per_topic: dict[str, int] = field(default_factory=dict)
    first_log_time_ns: int = 0
    last_log_time_ns: int = 0
    stopped_at: int = 0
    input_size: int = 0
    reason: str = 'end of data'
    skipped_messages: int = 0

    def line(self) -> str:
        """One-line human summary."""
        span = (self.last_log_time_ns - self.first_log_time_ns) * 1e-9 if self.messages else 0.0
        return (f'{self.messages} messages on {len(self.per_topic)} topics recovered '
                f'({span:.3f} s of log time); stopped at byte {self.stopped_at} of '
                f'{self.input_size}: {self.reason}')


class _Truncated(McapError):
    """A record ends beyond the end of the file."""


class _StrictStream:
    """File wrapper whose ``read(n)`` returns exactly ``n`` bytes or raises.

    The mcap ``ReadDataStream`` accepts short reads silently, which on a truncated file
    turns into a garbled record; here a short read is the end of the recording.
    """

    def __init__(self, f: IO[bytes]):
        self._f = f
        self.offset = 0

    def read(self, n: int = -1) -> bytes:
        data = self._f.read(n)
        if n is not None and n >= 0 and len(data) < n:
            if not data:
                raise _Truncated('end of data without a footer (the recording was killed)')
            raise _Truncated(f'record cut short at byte {self.offset + len(data)}')
        self.offset += len(data)
        return data


def recover(in_path: str | os.PathLike[str], out_path: str | os.PathLike[str],
            *, chunk_size: int = 1024 * 1024) -> RecoverReport:
    """Copy every readable record of ``in_path`` into a new indexed MCAP at ``out_path``.

    Parameters
    ----------
    in_path : path
        The damaged (or intact) recording.
    out_path : path
        The rebuilt file; must differ from ``in_path``.
    chunk_size : int, bytes
        Chunk size of the output (default 1 MiB, the ``mcap`` writer's default).

    Returns
    -------
    RecoverReport

    Raises
    ------
    ConsoleError
        The input is not an MCAP file at all, the output exists already (or is a folder,
        or its folder does not exist), or not one message could be recovered (the output
        is then removed; the input is never touched).
    OSError
        The input cannot be read or the output cannot be written.
    """
    src, dst = Path(in_path), Path(out_path)
    try:
        check_new_file(dst, noun='it')
    except OutputError as err:
        raise ConsoleError(f'recover: {err}') from None
    report = RecoverReport(input_size=src.stat().st_size)
    if src.is_dir():
        raise ConsoleError(f'recover: {src}: is a directory, not an MCAP recording')
    try:
        _copy(src, dst, report, chunk_size)
    except BaseException:
        dst.unlink(missing_ok=True)   # ours, half written: the input still holds it all
        raise
    if report.messages == 0:
        dst.unlink(missing_ok=True)
        if report.reason == 'complete':
            raise ConsoleError(f'recover: {src}: holds no message (the file is complete: '
                               'nothing to recover); nothing written')
        raise ConsoleError(f'recover: {src}: no message recovered, nothing written (stopped '
                           f'at byte {report.stopped_at} of {report.input_size}: '
                           f'{report.reason})')
    return report


def _copy(src: Path, dst: Path, report: RecoverReport, chunk_size: int) -> None:
    """The pass of :func:`recover` (``dst`` checked to be new)."""
    with open(src, 'rb') as fin:
        strict = _StrictStream(fin)
        try:
            records = iter(StreamReader(cast(IO[bytes], strict), emit_chunks=True).records)
            first = next(records)
        except (McapError, struct.error, StopIteration) as err:
            raise ConsoleError(f'recover: {src}: not an MCAP recording ({err or "empty"})') \
                from None
        profile = first.profile if isinstance(first, Header) else ''
        library = first.library if isinstance(first, Header) else ''
        with open(dst, 'wb') as fout:
            writer = Writer(fout, chunk_size=chunk_size, compression=CompressionType.ZSTD)
            writer.start(profile=profile, library=f'amphib recover ({library})')
            copier = _Copier(writer, report)
            good_offset = strict.offset
            try:
                for record in records:
                    if isinstance(record, Chunk):
                        # A chunk is all-or-nothing: validate it before copying any of it.
                        inner = breakup_chunk(record, validate_crc=True)
                        for rec in inner:
                            copier.copy(rec)
                    elif isinstance(record, (Footer, DataEnd)):
                        report.reason = 'complete'
                        good_offset = strict.offset
                        break
                    else:
                        copier.copy(record)
                    good_offset = strict.offset
            except (McapError, struct.error, ValueError, EOFError, MemoryError,
                    zstandard.ZstdError, RuntimeError) as err:
                # RuntimeError: lz4.frame's error for a corrupt frame.
                report.reason = (str(err) if isinstance(err, _Truncated)
                                 else f'{type(err).__name__}: {err}'.strip().rstrip(':'))
            report.stopped_at = good_offset
            writer.finish()


class _Copier:
    """Re-registers schemas/channels under new ids and copies records into ``writer``."""

    def __init__(self, writer: Writer, report: RecoverReport):
        self._w = writer
        self._r = report
        self._schemas: dict[int, int] = {0: 0}
        self._channels: dict[int, tuple[int, str]] = {}

    def copy(self, rec: object) -> None:
        w, r = self._w, self._r
        if isinstance(rec, Schema):
            if rec.id not in self._schemas:
                self._schemas[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
        elif isinstance(rec, Channel):
            if rec.id not in self._channels:
                sid = self._schemas.get(rec.schema_id, 0)
                cid = w.register_channel(rec.topic, rec.message_encoding, sid, rec.metadata)
                self._channels[rec.id] = (cid, rec.topic)
        elif isinstance(rec, Message):
            if rec.channel_id not in self._channels:
                r.skipped_messages += 1
                return
            cid, topic = self._channels[rec.channel_id]
            w.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
            if r.messages == 0:
                r.first_log_time_ns = rec.log_time
            r.first_log_time_ns = min(r.first_log_time_ns, rec.log_time)
            r.last_log_time_ns = max(r.last_log_time_ns, rec.log_time)
            r.messages += 1
            r.per_topic[topic] = r.per_topic.get(topic, 0) + 1
        elif isinstance(rec, Metadata):
            w.add_metadata(rec.name, dict(rec.metadata))
        elif isinstance(rec, Attachment):
            w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
        # Indexes, statistics and summary offsets are rebuilt by the writer.


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='recover', description='Rebuild an indexed MCAP file from a killed recording.')
    p.add_argument('input', help='damaged recording (.mcap)')
    p.add_argument('output', help='rebuilt, indexed recording (.mcap)')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``recover`` executable; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        report = recover(args.input, args.output)
    except (ConsoleError, OSError) as err:
        return fail('recover', err)
    except KeyboardInterrupt:
        return 130
    print(f'recover: {args.output}: {report.line()}')
    for topic, n in sorted(report.per_topic.items()):
        print(f'  {topic}: {n}')
    if report.skipped_messages:
        print(f'recover: {report.skipped_messages} messages skipped (their channel was lost)',
              file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
