"""MT Manager ASCII export: header lines, column names found by name, units, counters."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from amphib_dynamics.mt_export import MT_COLUMNS, write_mt_export
from amphib_dynamics.sensors import MtiNoise
from amphib_dynamics.tank import TankRecord, TankTestConfig, run_tank_test


def _parse(path: Path) -> tuple[list[str], list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    comments = [ln for ln in lines if ln.startswith('//')]
    body = [ln for ln in lines if not ln.startswith('//')]
    header = body[0].split('\t')
    data = np.array([[float(x) for x in ln.split('\t')] for ln in body[1:]])
    return comments, header, data


def test_export_round_trips_the_record(tmp_path: Path) -> None:
    rec = run_tank_test(TankTestConfig(scheme='b', rate_hz=50.0, duration_s=4.0, seed=4,
                                       noise=MtiNoise(orient_noise_deg=0.05)))
    path = tmp_path / 'trial.txt'
    write_mt_export(rec, path)
    comments, header, data = _parse(path)
    assert '// Update Rate: 50.0Hz' in comments
    assert '// Coordinate system: ENU' in comments
    assert tuple(header) == MT_COLUMNS
    col = {name: data[:, i] for i, name in enumerate(header)}
    assert len(col['Roll']) == len(rec.t_s)
    np.testing.assert_allclose(col['Roll'], rec.euler_deg[:, 0], atol=1e-6)     # degrees
    np.testing.assert_allclose(col['Gyr_X'], rec.imu_gyro_rps[:, 0], atol=1e-6)  # rad/s
    np.testing.assert_allclose(col['Acc_Z'], rec.imu_accel_mps2[:, 2], atol=1e-6)
    ticks = np.diff(col['SampleTimeFine'])
    assert np.all((ticks == 200) | (ticks == 200 - 2 ** 32))   # 10 kHz ticks at 50 Hz
    assert np.all(np.diff(col['PacketCounter']) == 1)
    np.testing.assert_allclose(np.diff(col['Second']), 0.02, atol=1e-4)


def test_packet_counter_and_sample_time_wrap(tmp_path: Path) -> None:
    n = 70000
    t = np.arange(n) / 400.0
    z3 = np.zeros((n, 3))
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    start = (2 ** 32 - 1000) * 100_000                      # ticks close to the uint32 wrap
    rec = TankRecord(t_s=t, phi_rad=np.zeros(n), phi_dot_rps=np.zeros(n), imu_quat_xyzw=q,
                     imu_gyro_rps=z3, imu_accel_mps2=z3, euler_deg=z3, truth={},
                     meta={'rate_hz': '400'}, start_time_ns=start)
    path = tmp_path / 'long.txt'
    write_mt_export(rec, path)
    _, header, data = _parse(path)
    pc = data[:, header.index('PacketCounter')]
    assert pc.max() == 65535 and pc[65536] == 0
    stf = data[:, header.index('SampleTimeFine')]
    assert stf.max() < 2 ** 32 and stf.min() == 0           # wrapped
    assert '// Update Rate: 400.0Hz' in path.read_text()
