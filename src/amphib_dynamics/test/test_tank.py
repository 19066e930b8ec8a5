"""Virtual tank test: MCAP content read back with an independent reader, truth vs record."""

from __future__ import annotations

import math
from pathlib import Path
import subprocess
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest

from amphib_dynamics.roll import RollEffects
from amphib_dynamics.sensors import MtiNoise
from amphib_dynamics.tank import TankTestConfig, parse_effects, run_tank_test, write_mcap


def _read_independent(path: Path) -> tuple[dict[str, list], dict[str, dict[str, str]]]:
    """Decode with mcap + mcap_ros2 directly (not amphib's mcap_bag)."""
    out: dict[str, list] = {}
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        for _schema, channel, message, ros in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append((message.log_time, ros))
    return out, meta


def _roll_from_quat(o) -> float:
    return math.atan2(2.0 * (o.w * o.x + o.y * o.z), 1.0 - 2.0 * (o.x ** 2 + o.y ** 2))


def test_mcap_decodes_and_quaternion_roll_matches_truth(tmp_path: Path) -> None:
    cfg = TankTestConfig(scheme='a', heel0_deg=5.0, side='left', seed=3,
                         noise=MtiNoise(orient_noise_deg=0.05))
    rec = run_tank_test(cfg)
    path = tmp_path / 'trial.mcap'
    write_mcap(rec, path)
    msgs, meta = _read_independent(path)
    n = len(rec.t_s)
    assert len(msgs['/imu/data']) == n and len(msgs['/filter/euler']) == n
    roll_q = np.array([_roll_from_quat(m.orientation) for _, m in msgs['/imu/data']])
    err_deg = np.degrees(roll_q - rec.phi_rad)
    # white noise of 0.05 deg: the RMS error is that, the mean about 0
    assert 0.04 < float(np.std(err_deg)) < 0.06
    assert abs(float(np.mean(err_deg))) < 0.01
    eul = np.array([m.vector.x for _, m in msgs['/filter/euler']])
    np.testing.assert_allclose(eul, np.degrees(roll_q), atol=1e-9)
    first = msgs['/imu/data'][0][1]
    assert first.header.frame_id == 'imu_link'
    assert abs(first.linear_acceleration.z - 9.81) < 0.05          # at rest: +g up
    # stamps: 100 Hz, log time = header stamp
    t_ns = np.array([t for t, _ in msgs['/imu/data']])
    assert np.all(np.diff(t_ns) == 10_000_000)
    # left side down = negative REP-103 roll at release
    i_rel = int(round(rec.truth['t_release_s'] * 100))
    assert rec.phi_rad[i_rel] == pytest.approx(-math.radians(5.0), abs=1e-12)
    assert 'amphib_tank_test' in meta and meta['amphib_tank_test']['scheme'] == 'a'


def test_held_before_release_then_decays() -> None:
    rec = run_tank_test(TankTestConfig(heel0_deg=4.0, noise=MtiNoise(orient_noise_deg=0.0)))
    t_rel = rec.truth['t_release_s']
    hold = (rec.t_s > t_rel - 1.4) & (rec.t_s <= t_rel)
    assert np.ptp(rec.phi_rad[hold]) < 1e-12                    # held still
    assert np.all(np.abs(rec.phi_rad[:50]) < 1e-12)               # at rest before the push
    after = rec.t_s > t_rel + 9.0
    assert np.max(np.abs(rec.phi_rad[after])) < 0.5 * math.radians(4.0)


def test_metadata_hides_effect_switches(tmp_path: Path) -> None:
    meta_texts = []
    for i, eff in enumerate([RollEffects.linear(),
                             RollEffects.linear(coulomb_ix=0.02, cubic_damping_ix=3.0)]):
        rec = run_tank_test(TankTestConfig(effects=eff, seed=1))
        p = tmp_path / f'{i}.mcap'
        write_mcap(rec, p)
        _, meta = _read_independent(p)
        meta_texts.append(meta)
        text = repr(meta).lower()
        for word in ('coulomb', 'cubic', 'effect', 'memory', 'linear', 'friction'):
            assert word not in text
    assert meta_texts[0] == meta_texts[1]


def test_parse_effects_names_and_errors() -> None:
    e = parse_effects(['linear', 'coulomb_friction=0.02', 'wave_excitation=0.1,3.2,0.5'])
    assert e.restoring == 'linear' and e.coulomb_ix == 0.02 and e.wave_omega_rps == 3.2
    assert e.memory_scale == 0.0
    with pytest.raises(ValueError, match='unknown effect'):
        parse_effects(['nope'])
    with pytest.raises(ValueError, match='number'):
        parse_effects(['coulomb_friction=abc'])


def test_config_ranges() -> None:
    with pytest.raises(ValueError, match='heel0_deg'):
        TankTestConfig(heel0_deg=8.0)
    with pytest.raises(ValueError, match='side'):
        TankTestConfig(side='up')
    with pytest.raises(ValueError, match='scheme'):
        TankTestConfig(scheme='z')


def _exe() -> list[str]:
    here = Path(__file__).resolve().parents[3]
    exe = here / 'install' / 'amphib_dynamics' / 'lib' / 'amphib_dynamics' / 'tank_test'
    return [str(exe)] if exe.exists() else [sys.executable, '-m',
                                            'amphib_dynamics.nodes.tank_test']


def test_executable_writes_and_refuses_bad_options(tmp_path: Path) -> None:
    out = tmp_path / 't.mcap'
    txt = tmp_path / 't.txt'
    r = subprocess.run(_exe() + ['--scheme', 'c', '--heel-deg', '3', '--side', 'left',
                                 '--duration', '5', '--seed', '2', '--effect',
                                 'coulomb_friction=0.01', '--out', str(out),
                                 '--mt-export', str(txt)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert len(r.stdout.strip().splitlines()) == 1 and out.exists() and txt.exists()
    bad = subprocess.run(_exe() + ['--heel-deg', '9', '--out', str(tmp_path / 'b.mcap')],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 1
    assert len(bad.stderr.strip().splitlines()) == 1 and 'heel0_deg' in bad.stderr
    again = subprocess.run(_exe() + ['--out', str(out)], capture_output=True, text=True,
                           timeout=60)
    assert again.returncode == 1 and 'Traceback' not in again.stderr


def test_direct_cdr_packing_equals_the_schema_encoder() -> None:
    from mcap_ros2._dynamic import serialize_dynamic

    from amphib_dynamics.mcap_bag import schema_text
    from amphib_dynamics.tank import cdr_imu, cdr_vector3_stamped

    rng = np.random.default_rng(0)
    q, w, a = rng.normal(size=4).tolist(), rng.normal(size=3).tolist(), rng.normal(size=3)
    covs = [rng.normal(size=9).tolist() for _ in range(3)]
    ns = 1_767_225_600_123_456_789
    for frame in ('imu_link', 'x', 'a_longer_frame_name'):
        header = {'stamp': {'sec': ns // 10 ** 9, 'nanosec': ns % 10 ** 9}, 'frame_id': frame}
        enc = serialize_dynamic('sensor_msgs/msg/Imu', schema_text('sensor_msgs/msg/Imu'))
        ref = enc['sensor_msgs/msg/Imu']({
            'header': header, 'orientation': dict(zip('xyzw', q)),
            'orientation_covariance': covs[0], 'angular_velocity': dict(zip('xyz', w)),
            'angular_velocity_covariance': covs[1],
            'linear_acceleration': dict(zip('xyz', a.tolist())),
            'linear_acceleration_covariance': covs[2]})
        assert cdr_imu(ns, frame, q, w, a.tolist(), *covs) == bytes(ref)
        t = 'geometry_msgs/msg/Vector3Stamped'
        ref_v = serialize_dynamic(t, schema_text(t))[t]({'header': header,
                                                         'vector': dict(zip('xyz', w))})
        assert cdr_vector3_stamped(ns, frame, w) == bytes(ref_v)


def test_every_output_is_checked_before_the_trial_runs(tmp_path: Path) -> None:
    """``--mt-export`` overwrote an existing file silently (``--out`` refused one), and a
    bad export path failed only after the .mcap was written, so the corrected re-run was
    refused with "exists". Now both are checked first and a refused run writes nothing."""
    from amphib_dynamics.nodes.tank_test import run

    out = tmp_path / 't.mcap'
    precious = tmp_path / 'precious.txt'
    precious.write_text('precious\n')
    folder = tmp_path / 'adir'
    folder.mkdir()
    cases = [
        (['--mt-export', str(precious)], f'--mt-export {precious}: exists; refusing'),
        (['--mt-export', str(folder)], f'--mt-export {folder}: is a directory'),
        (['--mt-export', str(tmp_path / 'nodir' / 'x.txt')], 'does not exist'),
        (['--mt-export', '/proc/amphib_x.txt'], '--mt-export /proc/amphib_x.txt: cannot'),
        (['--mt-export', str(out)], 'the same file as --out'),
    ]
    for extra, says in cases:
        rc = run(['--duration', '2', '--out', str(out), *extra])
        assert isinstance(rc, str) and rc.startswith('tank_test: ') and says in rc, (extra, rc)
        assert '\n' not in rc
        assert not out.exists(), extra          # nothing written by a refused run
    assert precious.read_text() == 'precious\n'
    rc = run(['--duration', '2', '--out', str(folder)])
    assert rc == f'tank_test: --out {folder}: is a directory'
    assert run(['--duration', '2', '--out', str(out), '--mt-export',
                str(tmp_path / 'x.txt')]) == 0
    assert out.exists() and (tmp_path / 'x.txt').exists()


def test_tank_bag_is_chunked_by_log_time(tmp_path: Path) -> None:
    """The trial is written in a fraction of a second: a 10 s wall-time bound made it one
    chunk, so a file cut anywhere recovered nothing. Now one chunk per second of trial."""
    rec = run_tank_test(TankTestConfig(duration_s=5.0, rate_hz=100.0))
    path = tmp_path / 'trial.mcap'
    write_mcap(rec, path)
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    span_s = (rec.t_s[-1] - rec.t_s[0])
    assert len(summary.chunk_indexes) >= int(span_s)
    assert all(c.message_end_time - c.message_start_time < 1_000_000_000
               for c in summary.chunk_indexes)


def test_printed_t0_says_what_it_is_and_that_the_decay_period_differs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``tank_test --scheme b`` printed ``T0 2.047 s`` unlabelled, and rollid measured
    2.2455 s on the decay (audit item 7): T0 is the upright, undamped period of the linear
    restoring over I + A, without the radiation memory. The label says so, with the GM and
    inertia it is made of (T0 recomputed here from them and the vehicle's displacement),
    and the decay's zero-crossing period (truth roll, no noise) is indeed not T0."""
    import re

    from amphib_dynamics.nodes.tank_test import run
    from amphib_dynamics.roll import RollParams

    out = tmp_path / 'b.mcap'
    assert run(['--scheme', 'b', '--heel-deg', '6', '--side', 'left', '--out', str(out)]) == 0
    line = capsys.readouterr().out.strip()
    m = re.search(r'T0 ([\d.]+) s = 2 pi sqrt\(\(I\+A\)/\(rho g V GM\)\): upright GM '
                  r'([\d.]+) m, I\+A (\d+) kg m\^2 \(dry \+ side bodies \+ added inertia\), '
                  r'linear restoring, undamped, no radiation memory: not the decay\'s period',
                  line)
    assert m, line
    t0, gm, inertia = float(m[1]), float(m[2]), float(m[3])
    p = RollParams()
    k = p.water_density_kg_m3 * p.gravity_mps2 * p.displacement_m3 * gm       # N m/rad
    assert t0 == pytest.approx(2 * math.pi * math.sqrt(inertia / k), abs=1.5e-3)
    rec = run_tank_test(TankTestConfig(scheme='b', heel0_deg=6.0, side='left',
                                       noise=MtiNoise(orient_noise_deg=0.0)))
    after = rec.t_s >= rec.truth['t_release_s']
    t, x = rec.t_s[after], rec.phi_rad[after] - rec.truth['phi_rest_rad']
    z = np.flatnonzero(np.sign(x[1:]) != np.sign(x[:-1]))
    tz = t[z] - x[z] * (t[z + 1] - t[z]) / (x[z + 1] - x[z])
    measured = 2.0 * float(np.mean(np.diff(tz)[:8]))
    assert measured > 1.05 * t0, (measured, t0)     # the memory's returned wave: ~2.24 s
