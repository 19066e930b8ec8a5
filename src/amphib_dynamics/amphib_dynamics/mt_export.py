"""MT Manager ASCII export of a tank record (what Xsens MT Manager writes as ``.txt``).

Layout (see ``../shared/notes/ros-on-pip.md``, "Xsens MTi"): comment lines starting with
``//`` (tool and device information, ``// Update Rate: 100.0Hz``, ``// Coordinate system:
ENU``), then one tab-separated header line::

    PacketCounter SampleTimeFine Year Month Day Second Acc_X Acc_Y Acc_Z Gyr_X Gyr_Y Gyr_Z
    Roll Pitch Yaw

then one tab-separated row per sample. Units as MT Manager exports them: acceleration
m/s^2, rate of turn rad/s, Euler angles (ZYX) in degrees; ``PacketCounter`` is a uint16 that
wraps at 65536, ``SampleTimeFine`` a uint32 in 10 kHz ticks (wraps at 2^32); ``Second`` is
the UTC second of the day of the sample (float).
"""

from __future__ import annotations

import datetime as _dt
import math
from pathlib import Path

from amphib_dynamics.tank import TankRecord

__all__ = ['MT_COLUMNS', 'write_mt_export']

MT_COLUMNS = ('PacketCounter', 'SampleTimeFine', 'Year', 'Month', 'Day', 'Second',
              'Acc_X', 'Acc_Y', 'Acc_Z', 'Gyr_X', 'Gyr_Y', 'Gyr_Z', 'Roll', 'Pitch', 'Yaw')


def write_mt_export(record: TankRecord, path: str | Path) -> None:
    """Write ``record`` as an MT Manager ASCII export (contract E).

    Raises OSError when the file cannot be written (the CLI turns it into one line).
    """
    rate = record.rate_hz
    start = _dt.datetime.fromtimestamp(record.start_time_ns // 1_000_000_000, _dt.UTC)
    lines = [
        '// General information:',
        '//  MT Manager version: 2022.2.0 (amphib_dynamics virtual tank export)',
        '//  XDA version: 2022.2.0',
        '// Device information:',
        '//  DeviceId: 0380AMPH',
        '//  ProductCode: MTi-300-2A8G4 (virtual)',
        '//  Firmware Version: 1.8.2',
        '// Device settings:',
        '//  Filter Profile: General',
        '//  Option Flags: none',
        '// Coordinate system: ENU',
        f'// Update Rate: {rate:.1f}Hz',
        f'// Start Time: {start.strftime("%Y-%m-%d %H:%M:%S")} UTC',
        f'// Scheme: {record.meta.get("scheme", "")}',
        '\t'.join(MT_COLUMNS),
    ]
    tick0 = (record.start_time_ns // 100_000) % (1 << 32)
    acc, gyr, eul = record.imu_accel_mps2, record.imu_gyro_rps, record.euler_deg
    for i, t in enumerate(record.t_s.tolist()):
        ns = record.start_time_ns + int(round(t * 1e9))
        moment = _dt.datetime.fromtimestamp(ns // 1_000_000_000, _dt.UTC)
        sec_of_day = (moment.hour * 3600 + moment.minute * 60 + moment.second
                      + (ns % 1_000_000_000) * 1e-9)
        ticks = (tick0 + int(round(t * 1e4))) % (1 << 32)
        row = [str(i % 65536), str(ticks), str(moment.year), str(moment.month),
               str(moment.day), f'{sec_of_day:.4f}']
        row += [f'{v:.6f}' for v in acc[i]]
        row += [f'{v:.6f}' for v in gyr[i]]
        row += ['NaN' if not math.isfinite(v) else f'{v:.6f}' for v in eul[i]]
        lines.append('\t'.join(row))
    Path(path).write_text('\n'.join(lines) + '\n')
