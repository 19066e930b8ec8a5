"""Tests of amphib_rollid.loaders: every format, the release/offset logic and bad input.

Synthetic records come from a truth model written here (a linear + quadratic damped roll
oscillator integrated by scipy, held at a heel then released), which the loaders never see.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
import pytest
from scipy.integrate import solve_ivp

from amphib_dynamics.mcap_bag import BagWriter
from amphib_rollid.errors import RollIdError
from amphib_rollid.loaders import detect_format, load_raw, load_trial

# The shared data sit beside the repository (CI copies shared/ next to its clone).
KVLCC2 = (Path(__file__).resolve().parents[4] / 'shared' / 'data' / 'kvlcc2-roll-decay'
          / 'model_test_21337.csv')


def truth_decay(*, phi0_deg: float = 5.0, hold_s: float = 2.0, dur_s: float = 14.0,
                rate_hz: float = 100.0, n_s: float = 0.08, d: float = 0.3,
                k: float = 16.0, offset_deg: float = 0.0, noise_deg: float = 0.0,
                seed: int = 0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Held at ``phi0`` for ``hold_s``, then a free decay; returns (t_s, roll rad)."""
    t = np.arange(0.0, hold_s + dur_s, 1.0 / rate_hz)

    def rhs(_t: float, y: NDArray[np.float64]) -> list[float]:
        return [y[1], -2.0 * n_s * y[1] - d * abs(y[1]) * y[1] - k * y[0]]

    free = t >= hold_s
    sol = solve_ivp(rhs, (t[free][0], t[-1]), [math.radians(phi0_deg), 0.0],
                    t_eval=t[free], rtol=1e-10, atol=1e-12)
    phi = np.full(t.size, math.radians(phi0_deg))
    phi[free] = sol.y[0]
    rng = np.random.default_rng(seed)
    phi = phi + math.radians(offset_deg) + rng.normal(0.0, math.radians(noise_deg), t.size)
    return t, phi


def write_csv(path: Path, t: NDArray[np.float64], cols: dict[str, NDArray[np.float64]],
              time_name: str = 'time') -> Path:
    names = [time_name, *cols]
    with open(path, 'w') as f:
        f.write(','.join(names) + '\n')
        for i in range(t.size):
            f.write(','.join([repr(float(t[i]))] + [repr(float(v[i])) for v in cols.values()])
                    + '\n')
    return path


def quat_from_rpy(roll: NDArray[np.float64], pitch: NDArray[np.float64],
                  yaw: float = 0.3) -> NDArray[np.float64]:
    """ZYX (yaw, pitch, roll) -> quaternion x, y, z, w."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.stack([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy], axis=1)


def write_imu_bag(path: Path, t: NDArray[np.float64], roll: NDArray[np.float64], *,
                  pitch: NDArray[np.float64] | None = None, frame: str | None = None,
                  t0_s: float = 1_700_000_000.0, euler: bool = True) -> Path:
    pitch = np.zeros_like(roll) + 0.02 if pitch is None else pitch
    q = quat_from_rpy(roll, pitch)
    rate = np.gradient(roll, t)
    meta = {'amphib_tank_test': {'scheme': 'c', 'heel_deg': '5'}}
    if frame:
        meta['amphib_tank_test']['frame'] = frame
    with BagWriter(path, metadata=meta) as bag:
        bag.add_topic('/imu/data', 'sensor_msgs/msg/Imu')
        if euler:
            bag.add_topic('/filter/euler', 'geometry_msgs/msg/Vector3Stamped')
        for i in range(t.size):
            ts = t0_s + t[i]
            sec = int(ts)
            stamp = {'sec': sec, 'nanosec': int(round((ts - sec) * 1e9))}
            ns = int(round(ts * 1e9))
            bag.write_msg('/imu/data', {
                'header': {'stamp': stamp, 'frame_id': 'imu_link'},
                'orientation': dict(zip('xyzw', map(float, q[i]))),
                'angular_velocity': {'x': float(rate[i]), 'y': 0.01, 'z': -0.02},
                'linear_acceleration': {'x': 0.0, 'y': 0.0, 'z': 9.80665 + 0.1}}, ns)
            if euler:
                bag.write_msg('/filter/euler', {
                    'header': {'stamp': stamp, 'frame_id': 'imu_link'},
                    'vector': {'x': math.degrees(roll[i]), 'y': math.degrees(pitch[i]),
                               'z': 17.0}}, ns)
    return path


# -- CSV ----------------------------------------------------------------------------------


def test_csv_units_option_release_and_offset(tmp_path: Path) -> None:
    t, phi = truth_decay(offset_deg=0.4, noise_deg=0.01, n_s=0.4)
    f = write_csv(tmp_path / 'run.csv', t, {'roll': np.degrees(phi)})
    tr = load_trial(f, units='deg')
    assert tr.t_release_s == pytest.approx(2.0, abs=0.011)
    assert tr.t_s[0] == 0.0
    assert math.degrees(tr.offset_rad) == pytest.approx(0.4, abs=0.01)
    assert tr.meta['offset_method'] == 'tail'
    # the median of the last 4 s, where the decay still oscillates at 3.5x the 0.01 deg
    # noise: a few independent samples, an error of the order of the noise, not the
    # white noise's 0.06x
    se = float(tr.meta['offset_se_rad'])
    assert 0.3 * math.radians(0.01) < se < 3.0 * math.radians(0.01)
    assert math.degrees(tr.phi[0]) == pytest.approx(5.0, abs=0.05)
    # Same samples as the truth after the release.
    i0 = int(round(tr.t_release_s * 100))
    np.testing.assert_allclose(tr.phi, phi[i0:] - tr.offset_rad, atol=1e-12)


def test_csv_without_units_refuses_to_guess(tmp_path: Path) -> None:
    t, phi = truth_decay()
    f = write_csv(tmp_path / 'run.csv', t, {'roll': phi})
    with pytest.raises(RollIdError, match='unit of roll column'):
        load_trial(f)
    # The unit in the column name is enough; a units file next to it too.
    g = write_csv(tmp_path / 'b.csv', t, {'roll_deg': np.degrees(phi)})
    assert load_trial(g).phi[0] == pytest.approx(math.radians(5.0), abs=1e-3)
    (tmp_path / 'run_units.csv').write_text('time,s\nroll,rad\n')
    assert load_trial(f).phi[0] == pytest.approx(math.radians(5.0), abs=1e-3)


def test_csv_units_in_the_header_and_an_excel_bom(tmp_path: Path) -> None:
    """'Time [ms]', 'Roll (deg)' headers and the UTF-8 BOM Excel writes: read by their units
    (they were 'no time column', the BOM showing as an invisible character)."""
    t, phi = truth_decay()
    f = write_csv(tmp_path / 'excel.csv', 1e3 * t, {'Roll (deg)': np.degrees(phi)},
                  time_name='Time [ms]')
    f.write_bytes(b'\xef\xbb\xbf' + f.read_bytes())
    raw = load_raw(f)
    assert raw.t_s == pytest.approx(t, abs=1e-9)
    assert raw.phi == pytest.approx(phi, abs=1e-12)
    # --units still overrides what the header says
    g = write_csv(tmp_path / 'rad.csv', t, {'roll [deg]': phi}, time_name='time [s]')
    assert load_raw(g, units='roll [deg]=rad').phi == pytest.approx(phi, abs=1e-12)


def test_window_start_end_override(tmp_path: Path) -> None:
    t, phi = truth_decay()
    f = write_csv(tmp_path / 'run.csv', t, {'phi_deg': np.degrees(phi)})
    tr = load_trial(f, start_s=3.0, end_s=10.0)
    assert tr.t_release_s == pytest.approx(3.0, abs=1e-9)
    assert tr.t_s[-1] == pytest.approx(7.0, abs=1e-9)
    tr = load_trial(f, duration_s=5.0)
    assert tr.t_s[-1] == pytest.approx(5.0, abs=0.011)
    with pytest.raises(RollIdError, match='must be after'):
        load_trial(f, start_s=5.0, end_s=4.0)
    with pytest.raises(RollIdError, match='outside the record'):
        load_trial(f, start_s=99.0)


def test_pushed_release_found_at_first_extremum(tmp_path: Path) -> None:
    """Rest, a push that overshoots, let go: the decay starts at the push's extremum."""
    t = np.arange(0.0, 20.0, 0.01)
    phi = np.zeros(t.size)
    push = (t >= 3.0) & (t < 4.0)
    phi[push] = -math.radians(6.0) * np.sin(0.5 * np.pi * (t[push] - 3.0)) ** 2
    tt, free = truth_decay(phi0_deg=-6.0, hold_s=0.0, dur_s=16.0)
    phi[t >= 4.0] = free[: int(np.count_nonzero(t >= 4.0))]
    phi += math.radians(0.2)
    f = write_csv(tmp_path / 'push.csv', t, {'phi_rad': phi})
    tr = load_trial(f)
    assert tr.t_release_s == pytest.approx(4.0, abs=0.011)
    assert tr.meta['offset_method'] == 'pre'
    assert math.degrees(tr.offset_rad) == pytest.approx(0.2, abs=1e-6)
    # noise-free rest: the standard error is that of the record's noise over ~3 s
    assert 0.0 < float(tr.meta['offset_se_rad']) < 1e-4


def test_real_kvlcc2_loads_as_it_is() -> None:
    tr = load_trial(KVLCC2)
    assert tr.meta['units_file'].endswith('model_test_units.csv')
    # README: released near t = 24.9 s, |phi| ~ 9.6 deg; held at rest at 0.01 deg before.
    assert 24.85 <= tr.t_release_s <= 24.95
    assert abs(math.degrees(tr.phi[0])) == pytest.approx(9.57, abs=0.05)
    assert tr.meta['offset_method'] == 'pre'
    assert math.degrees(tr.offset_rad) == pytest.approx(0.01, abs=1e-6)
    assert tr.dt_s == pytest.approx(0.01, abs=1e-4)
    assert 'pitch' in tr.aux
    w = tr.window(0.0, 30.0)
    assert 2990 <= w.n <= 3010


# -- MT Manager ---------------------------------------------------------------------------


def _mt_text(t: NDArray[np.float64], roll: NDArray[np.float64], *, frame: str = 'ENU',
             comments: int = 5, wrap: bool = True) -> str:
    ticks0 = 2 ** 32 - 3000 if wrap else 1000      # wraps after 0.3 s
    lines = ['// General information:', '//  MT Manager version: 2022.0.0',
             '//  XDA version: 2022.0.0 build 100', f'// Coordinate system: {frame}']
    lines += [f'// extra line {i}' for i in range(comments)]
    lines.append('PacketCounter\tSampleTimeFine\tAcc_X\tAcc_Y\tAcc_Z\tGyr_X\tGyr_Y\tGyr_Z\t'
                 'Roll\tPitch\tYaw')
    rate = np.gradient(roll, t)
    for i in range(t.size):
        stf = (ticks0 + int(round(t[i] * 1e4))) % 2 ** 32
        r = f'{math.degrees(roll[i]):.6f}'
        gz = '' if i == 40 else '-0.020000'          # one empty aux value
        if i < 3:
            r = 'NaN'                                # the filter not yet settled
        lines.append(f'{i % 65536}\t{stf}\t0.0\t0.0\t9.90665\t{rate[i]:.6f}\t0.01\t{gz}\t'
                     f'{r}\t1.500000\t20.0')
    return '\n'.join(lines) + '\n'


def test_mt_export_hand_written(tmp_path: Path) -> None:
    t, phi = truth_decay(rate_hz=100.0, noise_deg=0.005)
    f = tmp_path / 'MT_012345_000.txt'
    f.write_text(_mt_text(t, phi, frame='NED', comments=7))
    assert detect_format(f) == 'mt'
    tr = load_trial(f)
    assert tr.meta['format'] == 'mt_export' and tr.meta['frame'] == 'NED'
    assert tr.meta['time'] == 'SampleTimeFine'
    t0 = (2 ** 32 - 3000) * 1e-4                                 # first SampleTimeFine
    assert tr.t_release_s - t0 == pytest.approx(2.0, abs=0.011)
    assert math.degrees(tr.phi[0]) == pytest.approx(5.0, abs=0.05)
    assert tr.dt_s == pytest.approx(0.01, abs=1e-9)            # wrap unwrapped
    assert tr.aux['pitch'][0] == pytest.approx(-math.radians(1.5))  # NED pitch -> REP-103
    assert tr.aux['heave_acc'][0] == pytest.approx(-(9.90665 - 9.80665) - 2 * 9.80665)
    assert 'yaw_rate' not in tr.aux                             # had an empty value
    assert 'phi_dot' in tr.aux
    # Header found by name whatever the number of comment lines; ENU keeps pitch.
    g = tmp_path / 'b.txt'
    g.write_text(_mt_text(t, phi, frame='ENU', comments=0, wrap=False))
    tg = load_trial(g)
    np.testing.assert_allclose(tg.phi, tr.phi, atol=1e-9)
    assert tg.aux['pitch'][0] == pytest.approx(math.radians(1.5))


def test_mt_export_lost_packets_are_a_gap(tmp_path: Path) -> None:
    """Blank roll fields (lost packets) are read as the gap they are, the same as rows left
    out of the export (they were refused: 'NaN gap')."""
    t, phi = truth_decay()
    text = _mt_text(t, phi).splitlines()
    hdr = next(i for i, ln in enumerate(text) if ln.startswith('PacketCounter'))
    blank = list(text)
    for j in range(hdr + 500, hdr + 505):
        cells = blank[j].split('\t')
        cells[8] = ''
        blank[j] = '\t'.join(cells)
    f = tmp_path / 'gap.txt'
    f.write_text('\n'.join(blank))
    g = tmp_path / 'rows_left_out.txt'
    g.write_text('\n'.join(text[:hdr + 500] + text[hdr + 505:]))
    a, b = load_trial(f), load_trial(g)
    assert a.t_s == pytest.approx(b.t_s) and a.phi == pytest.approx(b.phi)
    assert 'samples missing: 5' in a.meta['gaps'] and '5 samples with no value' in a.meta['gaps']


# -- MCAP ---------------------------------------------------------------------------------


def test_mcap_imu_roll_from_quaternion(tmp_path: Path) -> None:
    t, phi = truth_decay(offset_deg=-0.3)
    pitch = 0.05 + 0.01 * np.sin(t)
    f = write_imu_bag(tmp_path / 'tank.mcap', t, phi, pitch=pitch)
    assert detect_format(f) == 'mcap'
    tr = load_trial(f)
    assert tr.meta['topic'] == '/imu/data' and tr.meta['time'] == 'header.stamp'
    assert tr.meta['scheme'] == 'c' and tr.meta['frame'] == 'ENU'
    assert tr.meta['offset_method'] == 'extrema'     # not settled after 14 s
    assert float(tr.meta['offset_se_rad']) == 0.0
    assert tr.t_release_s - 1_700_000_000.0 == pytest.approx(2.0, abs=0.011)
    assert math.degrees(tr.offset_rad) == pytest.approx(-0.3, abs=0.01)
    i0 = int(round((tr.t_release_s - 1_700_000_000.0) * 100))
    np.testing.assert_allclose(tr.phi + tr.offset_rad, phi[i0:], atol=1e-9)
    np.testing.assert_allclose(tr.aux['pitch'], pitch[i0:], atol=1e-9)
    assert tr.aux['heave_acc'][0] == pytest.approx(0.1)
    assert tr.aux['yaw_rate'][0] == pytest.approx(-0.02)
    # The euler topic, in degrees, gives the same roll.
    te = load_trial(f, topic='/filter/euler')
    np.testing.assert_allclose(te.phi, tr.phi, atol=1e-9)


def _several_imu_bag(path: Path, t: NDArray[np.float64], roll: NDArray[np.float64],
                     topics: dict[str, str]) -> Path:
    """Imu topics of kinds 'good' (roll), 'raw' (no orientation: covariance[0] = -1) and
    'fixed' (a constant orientation, as a platform's IMU)."""
    q = quat_from_rpy(roll, np.zeros_like(roll))
    with BagWriter(path) as bag:
        for name in topics:
            bag.add_topic(name, 'sensor_msgs/msg/Imu')
        for i in range(t.size):
            ns = int(round((1_700_000_000.0 + t[i]) * 1e9))
            stamp = {'sec': ns // 10**9, 'nanosec': ns % 10**9}
            for name, kind in topics.items():
                msg = {'header': {'stamp': stamp}, 'orientation': dict(zip('xyzw', map(
                    float, q[i] if kind == 'good' else (0.0, 0.0, 0.0, 1.0))))}
                if kind == 'raw':
                    msg['orientation_covariance'] = [-1.0] + [0.0] * 8
                bag.write_msg(name, msg, ns)
    return path


def test_time_in_ms_read_as_seconds_is_flagged(tmp_path: Path) -> None:
    """A time column in ms without its unit gives a roll period of ~1400 s: the trial says
    it is implausible and names --units (it was fitted silently); the fit's k/Ix ~ 2e-5 is
    not called "at its lower bound 0" (a tolerance of 1e-9 of the 1e5 span did)."""
    from amphib_rollid.model import RollDecayModel

    t, phi = truth_decay()
    ok = load_trial(write_csv(tmp_path / 's.csv', t, {'phi_deg': np.degrees(phi)}))
    assert 'time_warning' not in ok.meta
    ms = load_trial(write_csv(tmp_path / 'ms.csv', 1e3 * t, {'phi_deg': np.degrees(phi)}))
    assert 'implausible for a roll decay' in ms.meta['time_warning']
    assert '--units time=ms' in ms.meta['time_warning']
    fit = RollDecayModel('linear', optimizer='fast').fit(ms)
    assert 0.0 < fit.params_['k/Ix'] < 1e-3
    assert not any('k/Ix at its lower bound' in w for w in fit.warnings_), fit.warnings_


def test_options_the_format_has_no_use_for_are_refused(tmp_path: Path) -> None:
    """--units on a bag, --frame on a CSV: refused in one line (they were ignored)."""
    t, phi = truth_decay()
    bag = write_imu_bag(tmp_path / 'b.mcap', t, phi)
    csv = write_csv(tmp_path / 'c.csv', t, {'phi_deg': np.degrees(phi)})
    with pytest.raises(RollIdError, match='--units applies to CSV files'):
        load_trial(bag, units='deg')
    with pytest.raises(RollIdError, match='--frame applies to IMU orientations'):
        load_trial(csv, frame='NED')
    assert load_trial(bag, frame='ENU').phi.size and load_trial(csv, units='deg').phi.size


def test_window_in_seconds_into_the_record(tmp_path: Path) -> None:
    """--start/--end as `rollid fit` prints the release (s into the record) work on a bag
    stamped in epoch seconds, the same as the source time (they were 'outside the
    record'); a time beyond the record's length stays refused."""
    t, phi = truth_decay()
    f = write_imu_bag(tmp_path / 'epoch.mcap', t, phi)
    t0 = 1_700_000_000.0
    absolute = load_trial(f, start_s=t0 + 2.5, end_s=t0 + 12.0)
    into = load_trial(f, start_s=2.5, end_s=12.0)
    assert into.t_release_s == absolute.t_release_s
    assert into.phi == pytest.approx(absolute.phi)
    with pytest.raises(RollIdError, match='outside the record'):
        load_trial(f, start_s=t[-1] + 5.0)


def test_mcap_with_several_imu_topics_takes_the_one_with_a_roll(tmp_path: Path) -> None:
    """A bag with the raw IMU (no orientation) on /imu/data, a platform's fixed IMU, and the
    MTi's filtered one: the roll comes from the one that has it, and the others are named as
    passed over (the loader refused the bag, or took the first topic, constant, and failed
    as 'too short'); none usable: every topic's reason in one line."""
    t, phi = truth_decay()
    f = _several_imu_bag(tmp_path / 'several.mcap', t, phi, {
        '/imu/data': 'raw', '/a/platform_imu': 'fixed', '/xsens/imu': 'good'})
    tr = load_trial(f)
    assert tr.meta['topic'] == '/xsens/imu'
    passed = tr.meta['topics_passed_over']
    assert '/imu/data carries no orientation' in passed and '/a/platform_imu roll is' in passed
    assert float(np.max(np.abs(tr.phi))) == pytest.approx(math.radians(5.0), abs=2e-3)
    assert load_trial(f, topic='/xsens/imu').phi == pytest.approx(tr.phi)
    with pytest.raises(RollIdError, match='carries no orientation'):
        load_trial(f, topic='/imu/data')    # asked for: its own reason, not another topic
    g = _several_imu_bag(tmp_path / 'none.mcap', t, phi, {
        '/imu/data': 'raw', '/a/platform_imu': 'fixed'})
    with pytest.raises(RollIdError, match=r'no usable roll topic \(/imu/data carries no '
                       r'orientation .*; /a/platform_imu roll is constant\); choose one '
                       r'with --topic'):
        load_trial(g)


def test_mcap_ned_frame_from_metadata_and_option(tmp_path: Path) -> None:
    t, phi = truth_decay()
    f = write_imu_bag(tmp_path / 'ned.mcap', t, phi, frame='NED', euler=False)
    tr = load_trial(f)
    assert tr.meta['frame'] == 'NED'
    assert tr.aux['pitch'][0] == pytest.approx(-0.02)          # FRD pitch up -> bow down
    assert tr.aux['yaw_rate'][0] == pytest.approx(0.02)
    assert math.degrees(tr.phi[0]) == pytest.approx(5.0, abs=0.01)   # roll keeps its sign
    assert load_trial(f, frame='ENU').aux['pitch'][0] == pytest.approx(0.02)
    with pytest.raises(RollIdError, match='frame'):
        load_trial(f, frame='XYZ')


def test_bag_folder(tmp_path: Path) -> None:
    t, phi = truth_decay()
    d = tmp_path / 'bag'
    d.mkdir()
    write_imu_bag(d / 'bag_0.mcap', t, phi, euler=False)
    (d / 'metadata.yaml').write_text('rosbag2_bagfile_information:\n  version: 9\n'
                                     '  storage_identifier: mcap\n')
    tr = load_trial(d)
    assert tr.name == 'bag' and tr.meta['format'] == 'mcap'


def _sim_bag(path: Path, *, idle: int = 60, pause_at_s: float = 8.0, pause: int = 80,
             reset: bool = False) -> tuple[Path, NDArray[np.float64], NDArray[np.float64]]:
    """A ``console run``-like bag of the sim (its sim time, 100 Hz): ``idle`` samples stamped
    0 while IDLE (the heel held), then the sim clock from 0.01 s; at ``pause_at_s`` the
    clock stands for ``pause`` samples (a PAUSE: the same stamp and state again). The
    receive times run on the wall clock (epoch 1.797e9 s, 0-4 ms jitter), through the
    IDLE and the pause. ``reset``: the clock goes back to 0.01 s at 12 s (a RESET).
    Returns (path, sim times of the distinct samples, their roll)."""
    t, phi = truth_decay(hold_s=2.0, dur_s=14.0)            # t[0] = 0: the state at START
    q = quat_from_rpy(phi, np.zeros_like(phi))
    order = [0] * idle + list(range(1, t.size))
    k = int(round(pause_at_s * 100))
    order = order[:idle + k] + [k] * pause + order[idle + k:]
    stamps = [0.0 if i == 0 else float(t[i]) for i in order]
    if reset:
        j = stamps.index(float(t[1200]))
        stamps[j:] = [float(s_) - float(t[1199]) for s_ in stamps[j:]]
    rng = np.random.default_rng(3)
    wall = 1_797_202_800.0 + 0.01 * np.arange(len(order)) + rng.uniform(0.0, 0.004, len(order))
    with BagWriter(path) as bag:
        bag.add_topic('/imu/data', 'sensor_msgs/msg/Imu')
        for i, st, w in zip(order, stamps, wall):
            ns = int(round(st * 1e9))
            bag.write_msg('/imu/data', {
                'header': {'stamp': {'sec': ns // 10**9, 'nanosec': ns % 10**9}},
                'orientation': dict(zip('xyzw', map(float, q[i])))}, int(round(w * 1e9)))
    return path, t[1:], phi[1:]


def test_sim_bag_stamps_with_idle_zeros_and_a_pause_are_the_time_base(tmp_path: Path) -> None:
    """A bag of the sim recorded by ``console run``: the sim stamps its IDLE samples 0 and
    its paused ones with the same stamp again; the loader fell back to the receive times
    (`np.all(stamps > 0)` failed), so the window included the 0.6 s of IDLE and the 0.8 s
    of pause (audit: 15.33 s of window for 15.01 s simulated). Now the sim's stamps, the
    standing ones dropped, and one line says so."""
    f, t_sim, phi_sim = _sim_bag(tmp_path / 'afloat.mcap')
    tr = load_trial(f)
    assert tr.meta['time'] == 'header.stamp'
    assert tr.t_release_s == pytest.approx(2.0, abs=0.011)       # the sim's release instant
    assert tr.t_s[-1] == pytest.approx(t_sim[-1] - tr.t_release_s, abs=1e-9)    # 13.99 s
    np.testing.assert_allclose(tr.t_s + tr.t_release_s, t_sim[t_sim >= tr.t_release_s],
                               atol=1e-9)
    np.testing.assert_allclose(tr.phi + tr.offset_rad, phi_sim[t_sim >= tr.t_release_s],
                               atol=1e-9)
    note = tr.meta['time_note']
    assert note.startswith('header stamps') and '140 samples with a standing stamp' in note
    assert '60 stamped 0 before the clock ran' in note and '80 repeating the previous' in note
    assert 'at 8.000 s' in note
    # the receive-time fallback stays, said in the same line, when the stamps go back
    g, _, _ = _sim_bag(tmp_path / 'reset.mcap', reset=True)
    back = load_raw(g)
    assert back.meta['time'] == 'log_time'
    assert back.meta['time_note'].startswith('receive times (the bag\'s log time')
    assert 'header stamps are unusable (they go back at sample' in back.meta['time_note']
    assert back.t_s[0] == pytest.approx(1_797_202_800.0, abs=0.01)


def test_a_lone_first_stamp_0_is_the_clocks_start_not_an_idle_sample() -> None:
    """``sim --batch`` stamps its first sample at sim time 0 and the next at 0.01 s: that
    sample is the run's first instant, kept, and nothing is said dropped (it was dropped
    as "stamped 0 before the clock ran (a sim IDLE before START)"); a run of zeros (IDLE)
    is still dropped whole."""
    from amphib_rollid.loaders import _time_base

    stamps = np.arange(200) * 0.01
    log = 1_797_202_800.0 + stamps
    t, keep, src, note = _time_base(stamps, log)
    assert src == 'header.stamp' and keep is None and t[0] == 0.0 and t.size == 200
    assert note == "header stamps (the sensor's or the sim's clock)"
    idle = np.concatenate([np.zeros(5), stamps[1:]])
    t, keep, src, note = _time_base(idle, 1_797_202_800.0 + np.arange(idle.size) * 0.01)
    assert src == 'header.stamp' and t[0] == pytest.approx(0.01) and t.size == 199
    assert '5 stamped 0 before the clock ran' in note


def test_the_time_line_is_printed_by_fit_diagnose_and_ladder(tmp_path: Path) -> None:
    """Which time base a bag's trial is on was said nowhere (the audit took receive times
    for sim time); ``fit`` prints it as its ``time`` line, diagnose and ladder in their
    trial heading (:func:`trial_lines`)."""
    from _rollid_cli import rollid

    from amphib_rollid.cli.common import trial_lines

    f, _, _ = _sim_bag(tmp_path / 'afloat.mcap')
    proc = rollid('fit', f, '--model', 'linear', '--optimizer', 'fast')
    assert proc.returncode == 0, proc.stderr
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith('time '))
    assert line == 'time      ' + load_trial(f).meta['time_note']
    assert 'release   1.990 s into the record (source time 2.000 s)' in proc.stdout
    assert 'window    0.00 .. 13.99 s after release' in proc.stdout
    assert trial_lines(load_trial(f))[1] == line


# -- Bad input ----------------------------------------------------------------------------


def _one_line(err: pytest.ExceptionInfo[RollIdError]) -> str:
    msg = str(err.value)
    assert '\n' not in msg and msg
    return msg


def test_bad_no_roll_channel(tmp_path: Path) -> None:
    t, phi = truth_decay()
    f = write_csv(tmp_path / 'x.csv', t, {'pitch_deg': phi})
    with pytest.raises(RollIdError, match='no roll column') as e:
        load_trial(f)
    _one_line(e)
    g = tmp_path / 'noroll.mcap'
    with BagWriter(g) as bag:
        bag.add_topic('/chatter', 'std_msgs/msg/String')
        bag.write_msg('/chatter', {'data': 'hi'}, 1)
    with pytest.raises(RollIdError, match='no roll channel'):
        load_trial(g)


def test_bad_wrong_topic_type_and_missing_topic(tmp_path: Path) -> None:
    g = tmp_path / 'str.mcap'
    with BagWriter(g) as bag:
        bag.add_topic('/imu/data', 'std_msgs/msg/String')
        bag.write_msg('/imu/data', {'data': 'hi'}, 1)
    with pytest.raises(RollIdError, match='not a roll source'):
        load_trial(g, topic='/imu/data')
    with pytest.raises(RollIdError, match='not in the bag'):
        load_trial(g, topic='/filter/euler')


def test_bad_too_short(tmp_path: Path) -> None:
    t, phi = truth_decay()
    f = write_csv(tmp_path / 's.csv', t[:10], {'phi_deg': phi[:10]})
    with pytest.raises(RollIdError, match='too short'):
        load_trial(f)
    g = write_csv(tmp_path / 's2.csv', t[:260], {'phi_deg': np.degrees(phi[:260])})
    with pytest.raises(RollIdError, match='too short'):
        load_trial(g)


def test_bad_no_decay(tmp_path: Path) -> None:
    t = np.arange(0.0, 10.0, 0.01)
    f = write_csv(tmp_path / 'flat.csv', t, {'phi_deg': 0.01 * np.sin(t)})
    with pytest.raises(RollIdError, match='no decay'):
        load_trial(f)
    g = write_csv(tmp_path / 'grow.csv', t, {'phi_deg': 2.0 * np.exp(0.1 * t) * np.cos(4 * t)})
    with pytest.raises(RollIdError, match='no decay'):
        load_trial(g, start_s=0.0)
    h = write_csv(tmp_path / 'over.csv', t, {'phi_deg': 5.0 * np.exp(-2.0 * t)})
    with pytest.raises(RollIdError, match='no decay'):
        load_trial(h)


def test_bad_nan_gap_and_time(tmp_path: Path) -> None:
    t, phi = truth_decay()
    p = np.degrees(phi)
    p[700:710] = np.nan                      # blank cells: a gap, as rows left out
    gap = load_trial(write_csv(tmp_path / 'n.csv', t, {'phi_deg': p}))
    keep = np.isfinite(p)
    cut = load_trial(write_csv(tmp_path / 'c.csv', t[keep], {'phi_deg': p[keep]}))
    assert gap.t_s == pytest.approx(cut.t_s) and gap.phi == pytest.approx(cut.phi)
    t2 = t.copy()
    t2[500] = t2[498]
    with pytest.raises(RollIdError, match='not strictly increasing'):
        load_trial(write_csv(tmp_path / 'm.csv', t2, {'phi_deg': np.degrees(phi)}))


def test_bad_truncated_mcap_and_unknown_format(tmp_path: Path) -> None:
    t, phi = truth_decay()
    f = write_imu_bag(tmp_path / 'full.mcap', t, phi)
    data = f.read_bytes()
    g = tmp_path / 'cut.mcap'
    g.write_bytes(data[: len(data) // 2])
    with pytest.raises(RollIdError) as e:
        load_trial(g)
    _one_line(e)
    b = tmp_path / 'noise.bin'
    b.write_bytes(bytes(range(256)) * 10)
    with pytest.raises(RollIdError, match='unknown format'):
        load_trial(b)
    with pytest.raises(RollIdError, match='no such file'):
        load_trial(tmp_path / 'missing.csv')
    (tmp_path / 'prose.txt').write_text('hello world\nthis is not data\n')
    with pytest.raises(RollIdError, match='unknown format'):
        load_raw(tmp_path / 'prose.txt')


def test_mt_export_quaternion_packetcounter_and_update_rate(tmp_path: Path) -> None:
    """Older exports: no SampleTimeFine, PacketCounter wraps at 65536, Update Rate line."""
    t, phi = truth_decay(rate_hz=50.0)
    q = quat_from_rpy(phi, np.full(phi.size, 0.01), yaw=1.0)
    lines = ['// MT Manager ASCII export', '// Update Rate: 50.0Hz', '// Coordinate system: ENU',
             'PacketCounter;Quat_q0;Quat_q1;Quat_q2;Quat_q3']
    for i in range(t.size):
        pc = (65536 - 100 + i) % 65536
        x, y, z, w = q[i]
        lines.append(f'{pc};{w:.9f};{x:.9f};{y:.9f};{z:.9f}')
    f = tmp_path / 'old.txt'
    f.write_text('\n'.join(lines) + '\n')
    tr = load_trial(f)
    assert tr.meta['time'] == 'PacketCounter/50Hz' and tr.meta['topic'] == 'Quat_q0..q3'
    assert tr.dt_s == pytest.approx(0.02)
    i0 = int(round(tr.t_release_s * 50.0)) - (65536 - 100)
    np.testing.assert_allclose(tr.phi + tr.offset_rad, phi[i0:], atol=1e-7)
    assert tr.aux['pitch'][0] == pytest.approx(0.01, abs=1e-7)
    # Without a time base the loader refuses.
    f.write_text('\n'.join([ln for ln in lines if 'Update Rate' not in ln]) + '\n')
    with pytest.raises(RollIdError, match='sample times are unknown'):
        load_trial(f)


def test_csv_semicolon_and_header_row_units_file(tmp_path: Path) -> None:
    t, phi = truth_decay()
    f = tmp_path / 'run_7.csv'
    f.write_text('t;heel\n' + ''.join(f'{a * 1000.0!r};{b!r}\n'
                                      for a, b in zip(map(float, t), map(float, phi))))
    (tmp_path / 'run_units.csv').write_text('t,heel\nms,rad\n')
    tr = load_trial(f)
    assert tr.t_release_s == pytest.approx(2.0, abs=0.011)          # ms -> s
    assert tr.meta['units_file'].endswith('run_units.csv')
    assert tr.phi[0] == pytest.approx(math.radians(5.0), abs=1e-3)


def test_rosbag2_folder_without_mcap_is_refused(tmp_path: Path) -> None:
    d = tmp_path / 'sqlite_bag'
    d.mkdir()
    (d / 'metadata.yaml').write_text('rosbag2_bagfile_information:\n'
                                     '  storage_identifier: sqlite3\n')
    (d / 'sqlite_bag_0.db3').write_bytes(b'SQLite format 3\x00')
    with pytest.raises(RollIdError, match='storage sqlite3'):
        load_trial(d)
