"""Tests of the ``rollid`` CLI, run as the installed executable (what ``ros2 run`` execs).

Bad input of every class must give one line on stderr and exit status 1, never a
traceback; fits are checked against a truth model written here (linear + quadratic damped
roll oscillator integrated by scipy) that the identifier never sees.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import subprocess
import sys

from _rollid_cli import rollid
import numpy as np
from numpy.typing import NDArray
import pytest
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parents[3]
# The shared data sit beside the repository (CI copies shared/ next to its clone).
KVLCC2 = (Path(__file__).resolve().parents[4] / 'shared' / 'data' / 'kvlcc2-roll-decay'
          / 'model_test_21337.csv')


def assert_one_line_error(proc: subprocess.CompletedProcess[str], *, verb: str = 'fit',
                          match: str = '') -> str:
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    assert 'Traceback' not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f'rollid {verb}: '), lines[0]
    assert match in lines[0], lines[0]
    return lines[0]


def truth_decay(*, n_s: float = 0.05, d: float = 0.4, k: float = 20.0, phi0_deg: float = 6.0,
                hold_s: float = 2.0, dur_s: float = 20.0, noise_deg: float = 0.02,
                seed: int = 0, h: float = 0.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Held at phi0 for hold_s, released: phi'' = -2n phi' - d|phi'|phi' - h|phi|phi' - k phi
    (+ noise); ``h`` is the heel damping of src/amphib_rollid/examples/heel_damping.py."""
    t = np.arange(0.0, hold_s + dur_s, 0.01)
    free = t >= hold_s
    sol = solve_ivp(lambda _t, y: [y[1], -2 * n_s * y[1] - d * abs(y[1]) * y[1]
                                   - h * abs(y[0]) * y[1] - k * y[0]],
                    (t[free][0], t[-1]), [math.radians(phi0_deg), 0.0], t_eval=t[free],
                    rtol=1e-10, atol=1e-12)
    phi = np.full(t.size, math.radians(phi0_deg))
    phi[free] = sol.y[0]
    rng = np.random.default_rng(seed)
    return t, phi + rng.normal(0.0, math.radians(noise_deg), t.size)


def write_csv(path: Path, t: NDArray[np.float64], phi_deg: NDArray[np.float64]) -> Path:
    path.write_text('time,roll_deg\n' + ''.join(f'{float(a)!r},{float(b)!r}\n'
                                             for a, b in zip(t, phi_deg)))
    return path


@pytest.fixture(scope='module')
def decay_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    t, phi = truth_decay()
    return write_csv(tmp_path_factory.mktemp('cli') / 'decay.csv', t, np.degrees(phi))


def test_no_verb_prints_help_and_bad_option_is_argparse_2() -> None:
    proc = rollid()
    assert proc.returncode == 0 and 'fit' in proc.stdout and 'schemes' in proc.stdout
    proc = rollid('fit', '--no-such-option', 'x.csv')
    assert proc.returncode == 2 and 'Traceback' not in proc.stderr


def test_fit_recovers_truth_and_writes_json(decay_csv: Path, tmp_path: Path) -> None:
    out = tmp_path / 'fit.json'
    proc = rollid('fit', decay_csv, '--model', 'linear_damping,quadratic_damping',
                  '--optimizer', 'fast', '--json', out)
    assert proc.returncode == 0, proc.stderr
    for word in ('equation', 'N/Ix', 'k/Ix', 'd/Ix', 'NRMSE', 'period', 'damping ratio', 'BIC'):
        assert word in proc.stdout
    res = json.loads(out.read_text())
    assert sorted(res['terms']) == ['linear_damping', 'linear_restoring', 'quadratic_damping']
    p = res['params']
    assert p['N/Ix'] == pytest.approx(0.05, rel=0.02)
    assert p['k/Ix'] == pytest.approx(20.0, rel=0.02)
    assert p['d/Ix'] == pytest.approx(0.4, rel=0.10)
    for key in ('N/Ix', 'k/Ix', 'd/Ix'):
        lo, hi = res['ci'][key]
        assert lo <= p[key] <= hi
    for key in ('nrmse', 'rmse_deg', 'aic', 'bic'):
        assert isinstance(res['metrics'][key], float)
    # Free-run RMS error close to the 0.02 deg sensor noise.
    assert res['metrics']['rmse_deg'] < 1.2 * 0.02
    assert res['trial']['t_release_s'] == pytest.approx(2.0, abs=0.011)
    assert res['natural_period_s'] == pytest.approx(2 * math.pi / math.sqrt(20.0), rel=0.01)
    # Equivalent linear damping of the truth (harmonic balance of d|phi'|phi'):
    # zeta(a) = (N + 4 d a omega / (3 pi)) / omega, larger at larger amplitude.
    omega = math.sqrt(20.0)
    rows = res['vs_amplitude']['rows']
    for amp_deg, zeta, _period in rows:
        a = math.radians(amp_deg)
        assert zeta == pytest.approx((0.05 + 4 * 0.4 * a * omega / (3 * math.pi)) / omega,
                                     rel=0.05)
    assert rows[0][1] > rows[-1][1]


def test_fit_json_to_stdout_and_paper_model(decay_csv: Path) -> None:
    proc = rollid('fit', decay_csv, '--model', 'paper', '--optimizer', 'fast', '--json', '-')
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout)               # the summary went to stderr
    assert set(res['params']) >= {'N/Ix', 'd/Ix', 'e/Ix', 'k/Ix', 'p/Ix'}
    assert 'equation' in proc.stderr


def test_fit_same_seed_same_result(decay_csv: Path) -> None:
    args = ('fit', decay_csv, '--model', 'linear', '--optimizer', 'ga', '--seed', '3',
            '--duration', '6', '--json', '-')
    a = rollid(*args)
    b = rollid(*args)
    assert a.returncode == 0 and b.returncode == 0
    assert json.loads(a.stdout)['params'] == json.loads(b.stdout)['params']


def test_schemes_table_json_and_plot(tmp_path: Path) -> None:
    files = []
    for name, k in (('a', 30.0), ('b', 20.0), ('c', 12.0)):
        t, phi = truth_decay(k=k, seed=ord(name))
        files.append(write_csv(tmp_path / f'scheme_{name}.csv', t, np.degrees(phi)))
    out = tmp_path / 'schemes.json'
    proc = rollid('schemes', *files, '--optimizer', 'fast', '--json', out,
                  '--report', tmp_path / 'rep')
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    rows = {r['scheme']: r for r in doc['schemes']}
    assert set(rows) == {'a', 'b', 'c'}
    for name, k in (('a', 30.0), ('b', 20.0), ('c', 12.0)):
        assert rows[name]['k/Ix'] == pytest.approx(k, rel=0.03)
        assert rows[name]['eta'] == pytest.approx(rows[name]['N/Ix'] / rows[name]['(N/Ix)_lin'])
        assert rows[name]['period_s'] == pytest.approx(2 * math.pi / math.sqrt(k), rel=0.02)
    # Quadratic damping in the truth: the linear equation's N/Ix takes it in, so eta < 1.
    assert all(r['eta'] < 1.0 for r in rows.values())
    assert Path(doc['plot']).stat().st_size > 10_000
    assert (tmp_path / 'rep' / 'index.html').exists()
    for name in ('a', 'b', 'c'):
        assert any(line.startswith(name) for line in proc.stdout.splitlines())


def test_schemes_requires_json(decay_csv: Path) -> None:
    proc = rollid('schemes', decay_csv)
    assert proc.returncode == 2 and 'Traceback' not in proc.stderr


# -- bad input: one line, status 1 ---------------------------------------------------------


def _bag_with_string_topic(path: Path) -> Path:
    sys.path.insert(0, str(ROOT / 'src' / 'amphib_dynamics'))
    from amphib_dynamics.mcap_bag import BagWriter

    with BagWriter(path) as bag:
        bag.add_topic('/imu/data', 'std_msgs/msg/String')
        bag.write_msg('/imu/data', {'data': 'x'}, 1)
    return path


def _imu_bag(path: Path, t: NDArray[np.float64], phi: NDArray[np.float64]) -> Path:
    sys.path.insert(0, str(ROOT / 'src' / 'amphib_dynamics'))
    from amphib_dynamics.mcap_bag import BagWriter

    with BagWriter(path) as bag:
        bag.add_topic('/imu/data', 'sensor_msgs/msg/Imu')
        for ti, p in zip(t, phi):
            ns = int(round((1000.0 + ti) * 1e9))
            bag.write_msg('/imu/data', {
                'header': {'stamp': {'sec': ns // 10**9, 'nanosec': ns % 10**9}},
                'orientation': {'x': math.sin(p / 2), 'y': 0.0, 'z': 0.0,
                                'w': math.cos(p / 2)}}, ns)
    return path


@pytest.mark.parametrize('case', ['no_roll', 'wrong_type', 'too_short', 'no_decay',
                                  'non_monotonic', 'truncated', 'unknown', 'missing',
                                  'no_units', 'not_an_angle'])
def test_bad_input_one_line(case: str, tmp_path: Path) -> None:
    t, phi = truth_decay(dur_s=8.0)
    deg = np.degrees(phi)
    args: list[str | Path] = []
    if case == 'no_roll':
        f = tmp_path / 'x.csv'
        f.write_text('time,yaw_deg\n' + ''.join(f'{a},{b}\n' for a, b in zip(t, deg)))
        match = 'no roll column'
    elif case == 'wrong_type':
        f = _bag_with_string_topic(tmp_path / 's.mcap')
        args = ['--topic', '/imu/data']
        match = 'not a roll source'
    elif case == 'too_short':
        f = write_csv(tmp_path / 's.csv', t[:15], deg[:15])
        match = 'too short'
    elif case == 'no_decay':
        f = write_csv(tmp_path / 'n.csv', t, 0.01 * np.sin(t))
        match = 'no decay'
    elif case == 'non_monotonic':
        t2 = t.copy()
        t2[300] = t2[100]
        f = write_csv(tmp_path / 'm.csv', t2, deg)
        match = 'not strictly increasing'
    elif case == 'truncated':
        full = _imu_bag(tmp_path / 'full.mcap', t, phi)
        f = tmp_path / 'cut.mcap'
        f.write_bytes(full.read_bytes()[: full.stat().st_size // 2])
        match = 'cut.mcap'
    elif case == 'unknown':
        f = tmp_path / 'b.bin'
        f.write_bytes(bytes(range(256)) * 8)
        match = 'unknown format'
    elif case == 'missing':
        f = tmp_path / 'nope.csv'
        match = 'no such file'
    elif case == 'not_an_angle':          # a column in other units: 1e100 deg overflowed
        f = write_csv(tmp_path / 'h.csv', t, 1.0e100 * deg)
        match = 'beyond +-180 deg'
    else:
        f = tmp_path / 'u.csv'
        f.write_text('time,phi\n' + ''.join(f'{a},{b}\n' for a, b in zip(t, phi)))
        match = '--units'
    assert_one_line_error(rollid('fit', f, *args), match=match)


def test_bad_options_one_line(decay_csv: Path) -> None:
    assert_one_line_error(rollid('fit', decay_csv, '--model', 'no_such_term'),
                          match='no_such_term')
    assert_one_line_error(rollid('fit', decay_csv, '--segments', 'many'), match='--segments')
    assert_one_line_error(rollid('fit', decay_csv, '--start', '5', '--end', '3'),
                          match='must be after')
    assert_one_line_error(rollid('fit', decay_csv, '--units', 'furlong'), match='--units')
    assert_one_line_error(rollid('fit', decay_csv, '--frame', 'ned'), match='--frame applies')
    assert_one_line_error(rollid('fit', decay_csv, '--duration', 'inf'), match='finite')
    assert_one_line_error(rollid('ladder', decay_csv, '--add', ','), verb='ladder',
                          match='no effect named')
    # argparse's refusals (usage line + one error line, exit 2): a negative seed, an empty
    # output path (which used to write nothing and exit 0)
    for verb, opt, val in (('fit', '--seed', '-1'), ('diagnose', '--seed', '-1'),
                           ('ladder', '--seed', '-1'), ('fit', '--json', ''),
                           ('diagnose', '--report', '')):
        proc = rollid(verb, decay_csv, f'{opt}={val}')
        assert proc.returncode == 2 and 'Traceback' not in proc.stderr, proc.stderr
        assert f'argument {opt}' in proc.stderr.strip().splitlines()[-1], proc.stderr


def test_ctrl_c_is_130_and_oserror_is_one_line(monkeypatch: pytest.MonkeyPatch,
                                               decay_csv: Path, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    from amphib_rollid import cli
    from amphib_rollid.cli.fit import FitVerb

    def interrupted(self: FitVerb, *, args: object) -> int:
        raise KeyboardInterrupt

    monkeypatch.setattr(FitVerb, 'main', interrupted)
    assert cli.main(['fit', str(decay_csv)]) == 130
    assert 'Traceback' not in capsys.readouterr().err
    monkeypatch.undo()
    blocker = tmp_path / 'file'
    blocker.write_text('')
    rc = cli.main(['fit', str(decay_csv), '--model', 'linear', '--optimizer', 'fast',
                   '--json', str(blocker / 'sub' / 'out.json')])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and err[0].startswith('rollid fit: ')


# -- output paths: checked before the run, no folder tree made, a failed write named -----------

@pytest.mark.parametrize('verb', ['fit', 'schemes', 'diagnose', 'ladder', 'vehicle-diagnose',
                                  'vehicle-ladder'])
def test_output_paths_are_checked_before_the_run(verb: str, tmp_path: Path) -> None:
    """``--json`` into a folder that does not exist is refused before anything is loaded
    or fitted (the input is missing too: the output's error comes first), and no folder is
    made (``/nonexistent/x.json`` created ``/nonexistent/``); ``--report`` under a missing
    parent likewise."""
    missing = tmp_path / 'nope' / 'x.json'
    line = assert_one_line_error(rollid(verb, tmp_path / 'no_input.csv', '--json', missing),
                                 verb=verb, match=f'--json {missing}: folder ')
    assert 'does not exist' in line and not missing.parent.exists()
    deep = tmp_path / 'a' / 'b'
    line = assert_one_line_error(rollid(verb, tmp_path / 'no_input.csv', '--json', '-',
                                        '--report', deep), verb=verb,
                                 match=f'--report {deep}: folder {deep.parent} does not exist')
    assert not deep.parent.exists()


def test_report_folder_rules_and_a_failed_write_names_the_file(decay_csv: Path,
                                                               tmp_path: Path) -> None:
    """A report folder is created when its parent exists; a file of that name is refused;
    ``--json /dev/full`` says which file could not be written (it said only ``No space
    left on device``)."""
    fast = ('--model', 'linear', '--optimizer', 'fast')
    proc = rollid('fit', decay_csv, *fast, '--report', tmp_path / 'new')
    assert proc.returncode == 0 and (tmp_path / 'new' / 'index.html').is_file(), proc.stderr
    blocker = tmp_path / 'file'
    blocker.write_text('')
    assert_one_line_error(rollid('fit', decay_csv, *fast, '--report', blocker),
                          match=f'--report {blocker}: exists and is not a folder')
    assert_one_line_error(rollid('fit', decay_csv, *fast, '--json', tmp_path),
                          match=f'--json {tmp_path}: is a directory')
    if Path('/dev/full').exists():
        assert_one_line_error(rollid('fit', decay_csv, *fast, '--json', '/dev/full'),
                              match='--json /dev/full: write failed (No space left on device)')


def test_a_report_write_that_fails_names_the_folder(monkeypatch: pytest.MonkeyPatch,
                                                    decay_csv: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """A disk that fills while the report is written: one line naming ``--report DIR``."""
    import errno

    from amphib_rollid import cli, report

    def full(*args: object, **kw: object) -> Path:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(report, 'write_fit_report', full)
    out = tmp_path / 'rep'
    rc = cli.main(['fit', str(decay_csv), '--model', 'linear', '--optimizer', 'fast',
                   '--report', str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and err == [f'rollid fit: --report {out}: write failed (No space left on '
                               'device)'], err


# -- the real KVLCC2 record ------------------------------------------------------------------


@pytest.mark.parametrize('model,limit', [('linear', 0.0095), ('paper', 0.0081)])
def test_kvlcc2_30s_after_release(model: str, limit: float, tmp_path: Path) -> None:
    """Issue 5: NRMSE <= 0.95 % (eq. 9) and <= 0.81 % (eq. 10), damping coefficients >= 0."""
    out = tmp_path / f'{model}.json'
    proc = rollid('fit', KVLCC2, '--model', model, '--duration', '30', '--json', out)
    assert proc.returncode == 0, proc.stderr
    res = json.loads(out.read_text())
    assert res['trial']['window_s'][1] == pytest.approx(30.0, abs=0.011)
    assert res['metrics']['nrmse'] <= limit
    for key in ('N/Ix', 'd/Ix', 'e/Ix'):
        if key in res['params']:
            assert res['params'][key] >= 0.0
    assert res['natural_period_s'] == pytest.approx(2.54, abs=0.05)   # measured: 2.53-2.55 s


def test_fit_of_a_named_effect_reaches_the_ladders_fit(tmp_path: Path) -> None:
    """`fit --model linear,wave_excitation` is the model the KVLCC2 diagnosis names: `fit`
    must find the fit `ladder --add` finds (the wave's frequency by its scan), not stay at
    A_w = 0 from the plain starts (it did: NRMSE 0.545 %, the linear model's, vs 0.098 %)."""
    fit_json, lad_json = tmp_path / 'fit.json', tmp_path / 'ladder.json'
    proc = rollid('fit', KVLCC2, '--model', 'linear,wave_excitation', '--duration', '30',
                  '--json', fit_json)
    assert proc.returncode == 0, proc.stderr
    proc = rollid('ladder', KVLCC2, '--add', 'wave_excitation', '--duration', '30',
                  '--json', lad_json)
    assert proc.returncode == 0, proc.stderr
    fit = json.loads(fit_json.read_text())
    step = json.loads(lad_json.read_text())['steps'][-1]
    assert fit['params']['A_w'] > 0.0
    assert fit['metrics']['nrmse'] <= 1.02 * step['nrmse'], (fit['metrics'], step)


# -- end to end: the virtual tank test's MCAP -> rollid fit ---------------------------------

TANK_TEST = ROOT / 'install' / 'amphib_dynamics' / 'lib' / 'amphib_dynamics' / 'tank_test'


@pytest.mark.parametrize('scheme,side,heel,fmt', [('c', 'right', 5.0, 'mcap'),
                                                   ('a', 'left', 3.0, 'mt')])
def test_tank_test_end_to_end(scheme: str, side: str, heel: float, fmt: str,
                              tmp_path: Path) -> None:
    """tank_test executable -> file -> rollid fit --json: N/Ix and k/Ix within 2 %.

    The truth is the tank's physical model (linear truth: GM restoring, linear damping),
    taken from its Python API, never from the file. The tank's damping moment is
    ``-n_lin phi_dot`` while eq. (9) writes ``2 N phi_dot``, so the eq. (9) coefficient is
    ``N/Ix = zeta sqrt(k/Ix)`` with the tank's damping ratio ``zeta = n_lin / (2 sqrt(k I))``.
    """
    sys.path.insert(0, str(ROOT / 'src' / 'amphib_dynamics'))
    from amphib_dynamics.tank import TankTestConfig, parse_effects, run_tank_test

    bag = tmp_path / 'tank.mcap'
    export = tmp_path / 'tank.txt'
    gen = subprocess.run([str(TANK_TEST), '--scheme', scheme, '--side', side, '--heel-deg',
                          str(heel), '--duration', '12', '--noise-deg', '0.02', '--seed', '11',
                          '--effect', 'linear', '--out', str(bag), '--mt-export', str(export)],
                         capture_output=True, text=True, timeout=120)
    assert gen.returncode == 0, gen.stderr
    truth = run_tank_test(TankTestConfig(scheme=scheme, side=side, heel0_deg=heel,
                                         effects=parse_effects(['linear']))).truth
    k_true = truth['k_ix']
    n_true = truth['damping_ratio'] * math.sqrt(k_true)            # eq. (9)'s N/Ix
    out = tmp_path / 'fit.json'
    proc = rollid('fit', bag if fmt == 'mcap' else export, '--model', 'linear', '--json', out)
    assert proc.returncode == 0, proc.stderr
    res = json.loads(out.read_text())
    assert res['params']['k/Ix'] == pytest.approx(k_true, rel=0.02)
    assert res['params']['N/Ix'] == pytest.approx(n_true, rel=0.02)
    assert res['metrics']['rmse_deg'] < 1.2 * 0.02           # issue 5: within 1.2x the noise
    if fmt == 'mcap':
        assert res['trial']['scheme'] == scheme
        assert res['trial']['t_release_s'] - 1_767_225_600.0 == pytest.approx(
            truth['t_release_s'], abs=0.021)
    assert res['trial']['amplitude_deg'] == pytest.approx(heel, abs=0.1)


def test_diagnose_verb_dispatches_and_writes_json(decay_csv: Path, tmp_path: Path) -> None:
    """The truth has quadratic damping the linear baseline lacks: it must rank first."""
    out = tmp_path / 'diag.json'
    proc = rollid('diagnose', decay_csv, '--json', out, '--report', tmp_path / 'rep')
    assert proc.returncode == 0, proc.stderr
    d = json.loads(out.read_text())
    assert set(d) >= {'baseline', 'failures', 'candidates', 'verdict'}
    assert d['candidates'][0]['effect'] == 'quadratic_damping'
    assert d['verdict']['missing_effect'] == 'quadratic_damping'
    assert 'verdict' in proc.stdout and 'quadratic_damping' in proc.stdout
    assert (tmp_path / 'rep' / 'candidates.png').exists()
    # the named effect's nearest rival (cubic damping, far apart at this noise): one line,
    # and the report's plot of where in the record their free runs differ
    rv = d['verdict']['rival']
    assert rv is not None and rv['effect'] != 'quadratic_damping'
    assert rv['separation_sigma'] > 3.29 and rv['confusion_probability'] < 0.05
    assert f"rival     {rv['effect']}: free runs" in proc.stdout
    assert (tmp_path / 'rep' / 'rival.png').exists()
    assert 'nearest rival' in (tmp_path / 'rep' / 'index.html').read_text()
    assert_one_line_error(rollid('diagnose', decay_csv, '--model', 'bogus'), verb='diagnose',
                          match='bogus')
    # the record and window, as fit's JSON gives them (it was only the name): the same
    # window cut again from them gives the same trial
    fit_json = tmp_path / 'fit.json'
    assert rollid('fit', decay_csv, '--model', 'linear', '--json', fit_json).returncode == 0
    rec = d['trial']
    assert rec == json.loads(fit_json.read_text())['trial']
    from amphib_rollid.loaders import load_trial

    again = load_trial(rec['source'], start_s=rec['t_release_s'],
                       end_s=rec['t_release_s'] + rec['window_s'][1])
    assert again.n == rec['n'] and math.degrees(again.offset_rad) == pytest.approx(
        rec['offset_deg'], abs=0.05)


def test_diagnose_noise_corr_passes_a_filtered_sensor_noise(tmp_path: Path) -> None:
    """The right model on a record whose noise an output filter coloured (MA(2), 0.02 s):
    under the default white-noise assumption that colour is structure left; told the
    noise's correlation time, nothing is missing."""
    t, phi = truth_decay(noise_deg=0.0)
    w = np.random.default_rng(3).standard_normal(t.size + 2)
    coloured = np.convolve(w, [1.0, 0.6, 0.3], 'valid') / math.sqrt(1.45)
    csv = write_csv(tmp_path / 'filtered.csv', t, np.degrees(phi) + 0.05 * coloured)
    verdicts, floors = {}, {}
    for corr in ('0', '0.03'):
        out = tmp_path / f'd{corr}.json'
        proc = rollid('diagnose', csv, '--model', 'quadratic_damping', '--noise-corr', corr,
                      '--json', out)
        assert proc.returncode == 0, proc.stderr
        d = json.loads(out.read_text())
        verdicts[corr], floors[corr] = d['verdict'], d['baseline']['metrics']['noise_sigma_deg']
    assert verdicts['0']['unexplained'] is True
    assert verdicts['0.03']['unexplained'] is False
    assert verdicts['0.03']['missing_effect'] is None
    # and the noise floor is the coloured noise's own sigma (0.05 deg), not what the
    # neighbours' difference sees of it (~0.03 deg)
    assert floors['0.03'] == pytest.approx(0.05, rel=0.1) and floors['0'] < 0.035
    assert_one_line_error(rollid('diagnose', csv, '--noise-corr', '5'), verb='diagnose',
                          match='--noise-corr')


def test_ladder_verb_dispatches_and_writes_json(decay_csv: Path, tmp_path: Path) -> None:
    """Automatic ladder on the quadratic-damping truth: the first step adds it."""
    out = tmp_path / 'ladder.json'
    proc = rollid('ladder', decay_csv, '--json', out, '--report', tmp_path / 'rep')
    assert proc.returncode == 0, proc.stderr
    d = json.loads(out.read_text())
    steps = d['steps']
    assert steps[0]['added'] is None and steps[1]['added'] == 'quadratic_damping'
    assert steps[-1]['nrmse'] < 0.5 * steps[0]['nrmse']
    assert 'quadratic_damping' in proc.stdout
    assert (tmp_path / 'rep' / 'ladder.png').exists()
    assert_one_line_error(rollid('ladder', decay_csv, '--add', 'nonsense'), verb='ladder',
                          match='nonsense')


@pytest.mark.parametrize('verb', ['vehicle-diagnose', 'vehicle-ladder'])
def test_vehicle_verbs_are_dispatched_by_the_installed_rollid(verb: str, tmp_path: Path) -> None:
    """The vehicle loop's verbs are reachable through `ros2 run amphib_rollid rollid`."""
    assert_one_line_error(rollid(verb, tmp_path / 'missing.mcap'), verb=verb,
                          match='no such file')
    helptext = rollid(verb, '--help')
    assert helptext.returncode == 0 and 'RUN' in helptext.stdout.upper()


# -- audit: period and damping ratio at one stated amplitude; labelled BIC columns -----------

def _tank_period_at(potential: object, inertia: float, amp_rad: float) -> float:
    """Undamped period (s) of the tank's roll at amplitude ``amp_rad``: the energy integral
    ``T = 4 int_0^A dphi / sqrt(2 (V(A) - V(phi)) / I)`` of its restoring potential (the
    exact GZ of hull and side bodies), with ``phi = A sin(theta)`` (midpoint rule)."""
    n = 4000
    th = (np.arange(n) + 0.5) * (0.5 * math.pi / n)
    phi = amp_rad * np.sin(th)
    assert callable(potential)
    dv = float(potential(np.array([amp_rad]))[0]) - potential(phi)
    integrand = amp_rad * np.cos(th) / np.sqrt(2.0 * dv / inertia)
    return float(4.0 * np.sum(integrand) * (0.5 * math.pi / n))


def test_schemes_period_and_zeta_at_the_trials_initial_amplitude(tmp_path: Path) -> None:
    """User audit: `rollid schemes` printed 'period' = the eq. (10) fit extrapolated to zero
    amplitude next to 'zeta' at the initial amplitude A0, unlabelled, and at the tested
    6 deg that ordered schemes b and c the other way round from the tank. Now T(A0) and
    zeta(A0) (describing function at A0) side by side, the small-amplitude T_n apart, all
    labelled. Truth: the tank's own hydrostatics (amphib_dynamics' Python API, never the
    file): its undamped period at A0 from the energy integral."""
    sys.path.insert(0, str(ROOT / 'src' / 'amphib_dynamics'))
    from amphib_dynamics.roll import RollModel  # noqa: PLC0415
    from amphib_dynamics.tank import TankTestConfig, run_tank_test  # noqa: PLC0415

    bags, tank = [], {}
    for scheme in ('b', 'c'):
        bag = tmp_path / f'{scheme}.mcap'
        gen = subprocess.run([str(TANK_TEST), '--scheme', scheme, '--heel-deg', '6', '--side',
                              'left', '--out', str(bag)], capture_output=True, text=True,
                             timeout=120)
        assert gen.returncode == 0, gen.stderr
        bags.append(bag)
        truth = run_tank_test(TankTestConfig(scheme=scheme, side='left', heel0_deg=6.0)).truth
        tank[scheme] = RollModel(truth['roll_params'], truth['effects'])
    out = tmp_path / 's.json'
    proc = rollid('schemes', *bags, '--optimizer', 'fast', '--json', out)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    rows = {r['scheme']: r for r in doc['schemes']}
    t_true = {s: _tank_period_at(tank[s].restoring_potential, tank[s].inertia,
                                 math.radians(rows[s]['amplitude_deg']))
              for s in rows}
    for s, r in rows.items():
        assert r['amplitude_deg'] == pytest.approx(6.0, abs=0.1)
        # period and damping ratio at the same, stated amplitude: the fit's A0
        a0, zeta, period = r['fit']['vs_amplitude']['rows'][0]
        assert a0 == pytest.approx(r['amplitude_deg'])
        assert r['period_at_a0_s'] == pytest.approx(period)
        assert r['damping_ratio_at_a0'] == pytest.approx(zeta) == r['damping_ratio']
        assert r['natural_period_s'] == pytest.approx(r['fit']['natural_period_s'])
        assert r['period_s'] == r['natural_period_s']                  # kept key, same meaning
        assert r['period_at_a0_s'] == pytest.approx(t_true[s], rel=0.07)
    # the tank's period at the tested amplitude orders b and c; the reported one must too
    assert (rows['b']['period_at_a0_s'] < rows['c']['period_at_a0_s']) == \
        (t_true['b'] < t_true['c'])
    cols = {c['key']: c for c in doc['columns']}
    assert cols['period_at_a0_s']['unit'] == 's' and 'A0' in cols['period_at_a0_s']['header']
    assert 'A0' in cols['damping_ratio_at_a0']['header']
    assert cols['natural_period_s']['unit'] == 's' and cols['amplitude_deg']['unit'] == 'deg'
    assert all('amplitude' in cols[k]['description']
               for k in ('period_at_a0_s', 'damping_ratio_at_a0', 'natural_period_s'))
    # the printed table: each labelled column holds its own value
    lines = proc.stdout.splitlines()
    head = lines[0].split()
    for s, r in rows.items():
        cells = next(ln.split() for ln in lines if ln.split()[:1] == [s])
        for key in ('period_at_a0_s', 'damping_ratio_at_a0', 'natural_period_s',
                    'amplitude_deg'):
            assert cells[head.index(cols[key]['header'])] == f'{r[key]:.4g}', key


def test_ladder_cli_table_labels_both_bics_and_shows_dbic_and_p(decay_csv: Path,
                                                                 tmp_path: Path) -> None:
    """User audit: `rollid ladder` printed the raw-n BIC as 'BIC' and left out the dBIC
    (effective sample size) and p that Ladder.table() and the docs show; parameters had no
    units. The quadratic-damping truth of truth_decay, manual ladder."""
    import re  # noqa: PLC0415

    out = tmp_path / 'ladder.json'
    proc = rollid('ladder', decay_csv, '--add', 'quadratic_damping', '--json', out)
    assert proc.returncode == 0, proc.stderr
    steps = json.loads(out.read_text())['steps']
    lines = proc.stdout.splitlines()
    i_head = next(i for i, ln in enumerate(lines) if ln.startswith('step'))
    assert 'BIC (n)' in lines[i_head] and 'dBIC (n_eff)' in lines[i_head]
    row = lines[i_head + 2].split()       # step, added, NRMSE, fall, BIC, dBIC, p, terms
    assert row[:2] == ['1', 'quadratic_damping']
    assert float(row[4]) == pytest.approx(steps[1]['bic'], abs=0.06)
    assert float(row[5]) == pytest.approx(steps[1]['delta_bic'], abs=0.06)
    assert float(row[6]) == pytest.approx(steps[1]['p_value'], rel=0.06)
    words = ' '.join(proc.stdout.split())
    assert 'raw sample count n = ' in words and 'effective sample size n_eff' in words
    assert re.search(r'^ +1: .*d/Ix = [-+0-9.e]+ 1/rad', proc.stdout, re.MULTILINE)
    assert re.search(r'^ +1: .*N/Ix = [-+0-9.e]+ 1/s,', proc.stdout, re.MULTILINE)


HEEL_DAMPING = (ROOT / 'src' / 'amphib_rollid' / 'examples' / 'heel_damping.py')


@pytest.fixture(scope='module')
def heel_damping_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A decay whose truth holds the user effect of the worked example (h/Ix = 8)."""
    t, phi = truth_decay(d=0.0, h=8.0, seed=5)
    return write_csv(tmp_path_factory.mktemp('also') / 'heel.csv', t, np.degrees(phi))


def test_diagnose_and_ladder_try_a_users_effect_given_with_also(heel_damping_csv: Path,
                                                                tmp_path: Path) -> None:
    """`--also FILE.py:Class` ranks the user's effect with the library, from the command
    line (it took Python before); the ladder adds it once and stops."""
    spec = f'{HEEL_DAMPING}:HeelDamping'
    out = tmp_path / 'd.json'
    proc = rollid('diagnose', heel_damping_csv, '--also', spec, '--json', out)
    assert proc.returncode == 0, proc.stderr
    d = json.loads(out.read_text())
    assert d['verdict']['missing_effect'] == spec and not d['verdict']['unexplained']
    assert d['candidates'][0]['effect'] == 'heel_damping'
    assert d['candidates'][0]['params']['h/Ix'] == pytest.approx(8.0, rel=0.1)
    assert 'heel_damping' in proc.stdout
    out = tmp_path / 'l.json'
    proc = rollid('ladder', heel_damping_csv, '--also', spec, '--json', out)
    assert proc.returncode == 0, proc.stderr
    added = [s['added'] for s in json.loads(out.read_text())['steps'][1:]]
    assert added[:1] == [spec] and added.count(spec) == 1, added


def test_also_refuses_an_unknown_effect_and_a_manual_ladder(heel_damping_csv: Path) -> None:
    assert_one_line_error(rollid('diagnose', heel_damping_csv, '--also', 'no_such_effect'),
                          verb='diagnose', match='--also')
    assert_one_line_error(rollid('ladder', heel_damping_csv, '--also', 'quadratic_damping',
                                 '--add', 'cubic_damping'), verb='ladder', match='--also')


def test_fit_model_line_names_a_users_effect_with_its_path_once(heel_damping_csv: Path,
                                                                tmp_path: Path) -> None:
    """`rollid fit --model linear,path/heel_damping.py:HeelDamping` printed the spec as
    typed on its `model` line (the whole path where the tables say `heel_damping`): the line
    names the effect, its path once in brackets; the JSON keeps the spec as typed."""
    spec = f'{HEEL_DAMPING}:HeelDamping'
    out = tmp_path / 'fit.json'
    proc = rollid('fit', heel_damping_csv, '--model', f'linear,{spec}', '--optimizer', 'fast',
                  '--json', out)
    assert proc.returncode == 0, proc.stderr
    res = json.loads(out.read_text())
    (line,) = [ln for ln in proc.stdout.splitlines() if ln.startswith('model ')]
    assert line == (f"model     linear,heel_damping [heel_damping = {spec}]  (optimizer "
                    f"{res['optimizer']})"), line
    assert res['model'] == f'linear,{spec}' and res['terms'][-1] == 'heel_damping'
    assert res['params']['h/Ix'] == pytest.approx(8.0, rel=0.1)
    assert proc.stdout.count(str(HEEL_DAMPING)) == 1, proc.stdout   # not on the caveat too
