"""Bad input to ``rollid`` (and the ``identify`` node) from a fuzz audit: each gets one line
on stderr and exit status 1, never a traceback, a silent success or a wrong message.

User effects (files written here into ``tmp_path``) that fail at import, lack attributes,
have no coefficients, or whose moment raises, returns NaN/inf/None/text or calls exit;
effects that clash with the library; CSV cells that are not numbers; ``--units`` given
twice or for no column; a term named twice; a record with no release; a window given the
wrong way round; errors naming the option that was given; a recording cut short; garbage
quaternions. The run is the installed executable (what ``ros2 run`` execs).
"""

from __future__ import annotations

from collections.abc import Callable
import math
from pathlib import Path
import subprocess
import time
from typing import Any

from _rollid_cli import rollid
import numpy as np
from numpy.typing import NDArray
import pytest
from scipy.integrate import solve_ivp

from amphib_dynamics.mcap_bag import BagWriter


def one_line_error(proc: subprocess.CompletedProcess[str], verb: str, *match: str) -> str:
    assert proc.returncode == 1, (proc.returncode, proc.stdout[-500:], proc.stderr[-2000:])
    assert 'Traceback' not in proc.stderr, proc.stderr[-2000:]
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr[-2000:]
    assert lines[0].startswith(f'rollid {verb}: '), lines[0]
    for m in match:
        assert m in lines[0], lines[0]
    return lines[0]


def truth_decay(*, dur_s: float = 14.0, hold_s: float = 2.0, seed: int = 0
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Held at 6 deg for hold_s, released: phi'' = -0.1 phi' - 0.4|phi'|phi' - 20 phi (rad),
    + 0.02 deg noise."""
    t = np.arange(0.0, hold_s + dur_s, 0.01)
    free = t >= hold_s
    sol = solve_ivp(lambda _t, y: [y[1], -0.1 * y[1] - 0.4 * abs(y[1]) * y[1] - 20.0 * y[0]],
                    (t[free][0], t[-1]), [math.radians(6.0), 0.0], t_eval=t[free],
                    rtol=1e-10, atol=1e-12)
    phi = np.full(t.size, math.radians(6.0))
    phi[free] = sol.y[0]
    return t, phi + np.random.default_rng(seed).normal(0.0, math.radians(0.02), t.size)


def write_csv(path: Path, t: NDArray[np.float64], cells: list[str], header: str = 'time,roll_deg'
              ) -> Path:
    path.write_text(header + '\n' + ''.join(f'{float(a)!r},{c}\n' for a, c in zip(t, cells)))
    return path


@pytest.fixture(scope='module')
def decay_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    t, phi = truth_decay()
    return write_csv(tmp_path_factory.mktemp('bad') / 'decay.csv', t,
                     [repr(float(v)) for v in np.degrees(phi)])


def imu_bag(path: Path, t: NDArray[np.float64], phi: NDArray[np.float64],
            t0: float = 1_767_225_600.0, garbage: slice | None = None) -> Path:
    """An Imu bag of roll ``phi`` stamped ``t0 + t`` (epoch seconds, as a real bag); the
    messages of ``garbage`` carry a quaternion of 1e200 components (a damaged chunk's
    bytes read as numbers)."""
    with BagWriter(path) as bag:
        bag.add_topic('/imu/data', 'sensor_msgs/msg/Imu')
        for i, (ti, p) in enumerate(zip(t, phi)):
            ns = int(round((t0 + ti) * 1e9))
            q = {'x': math.sin(p / 2), 'y': 0.0, 'z': 0.0, 'w': math.cos(p / 2)}
            if garbage is not None and i in range(*garbage.indices(t.size)):
                q = {'x': 3e200, 'y': -2e200, 'z': 1e200, 'w': 5e200}
            bag.write_msg('/imu/data', {
                'header': {'stamp': {'sec': ns // 10**9, 'nanosec': ns % 10**9}},
                'orientation': q}, ns)
    return path


# -- user effects ------------------------------------------------------------------------

EFFECT = '''from dataclasses import dataclass
import math
from amphib_rollid.terms import ParamDef, Term


@dataclass(frozen=True)
class E(Term):
    name: str = {name!r}
    symbol: str = {symbol!r}
    equation: str = 'test effect'
    meaning: str = 'a test effect'
    params: tuple = {params}
    role: str = {role!r}

    def accel(self, phi, phi_dot, t, coef, aux, state):
        {body}
'''
ONE = "(ParamDef('h/Ix', '1/s', 0.0, 1.0e4, 0.0),)"


def effect(tmp_path: Path, stem: str, body: str = 'return -coef[0] * phi_dot', *,
           name: str | None = None, params: str = ONE, role: str = 'damping',
           symbol: str = '-(h/Ix)*phi_dot') -> str:
    f = tmp_path / f'{stem}.py'
    f.write_text(EFFECT.format(name=name or f'e_{stem}', params=params, role=role, body=body,
                               symbol=symbol))
    return f'{f}:E'


def test_an_effect_file_that_raises_at_import_is_one_line(decay_csv: Path,
                                                            tmp_path: Path) -> None:
    """Only ImportError, SyntaxError and NameError were caught: a RuntimeError at the file's
    top level was a traceback, in fit, in diagnose --also and at the node's start-up."""
    f = tmp_path / 'raises_at_import.py'
    f.write_text("raise RuntimeError('boom at import')\n")
    line = one_line_error(rollid('fit', decay_csv, '--model', f'linear,{f}:X'), 'fit',
                          f'--model linear,{f}:X: ', f'{f}: importing it raised RuntimeError: '
                          'boom at import')
    assert line.endswith('boom at import')
    one_line_error(rollid('diagnose', decay_csv, '--also', f'{f}:X'), 'diagnose', '--also',
                   'importing it raised RuntimeError: boom at import')
    g = tmp_path / 'exits_at_import.py'
    g.write_text('import sys\nsys.exit(3)\n')
    one_line_error(rollid('fit', decay_csv, '--model', f'linear,{g}:X'), 'fit',
                   'importing it raised SystemExit: 3')


def test_an_effect_without_coefficients_is_fitted(decay_csv: Path, tmp_path: Path) -> None:
    """A known moment with no coefficient (params = ()) generated ``(,)`` in the RK4 loop: a
    SyntaxError traceback in fit and ladder --add, 80 lines from a diagnose worker."""
    spec = effect(tmp_path, 'tether', 'return -0.1 * phi_dot', params='()')
    proc = rollid('fit', decay_csv, '--model', f'linear,{spec}', '--optimizer', 'fast')
    assert proc.returncode == 0 and not proc.stderr, proc.stderr[-2000:]
    assert 'model     linear,' in proc.stdout and 'N/Ix' in proc.stdout
    proc = rollid('ladder', decay_csv, '--add', spec, '--duration', '6')
    assert proc.returncode == 0 and 'Traceback' not in proc.stderr, proc.stderr[-2000:]
    assert 'e_tether' not in proc.stderr
    proc = rollid('diagnose', decay_csv, '--also', spec, '--duration', '6')
    assert proc.returncode == 0 and 'Traceback' not in proc.stderr, proc.stderr[-2000:]
    assert spec in proc.stdout           # ranked with the library


def test_an_effect_missing_its_attributes_is_refused_at_load(decay_csv: Path,
                                                             tmp_path: Path) -> None:
    f = tmp_path / 'missing.py'
    f.write_text('from dataclasses import dataclass\nfrom amphib_rollid.terms import Term\n\n\n'
                 '@dataclass(frozen=True)\nclass Missing(Term):\n    pass\n')
    one_line_error(rollid('fit', decay_csv, '--model', f'linear,{f}:Missing'), 'fit',
                   '--model', 'Missing sets no name')
    one_line_error(rollid('ladder', decay_csv, '--add', f'{f}:Missing'), 'ladder',
                   '--add', 'sets no name')
    nosym = effect(tmp_path, 'nosym', symbol='')
    one_line_error(rollid('fit', decay_csv, '--model', f'linear,{nosym}'), 'fit',
                   'symbol is not set')


@pytest.mark.parametrize('stem, body, says', [
    ('raises', "raise ValueError('bad moment')", 'its moment raised ValueError: bad moment'),
    ('zerodiv', 'return 1/0', 'its moment raised ZeroDivisionError: division by zero'),
    ('keyerr', "return aux['nope'] * phi", "its moment raised KeyError: 'nope'"),
    ('nan', "return phi * float('nan')", 'its moment returned NaN at t = '),
    ('inf', 'return phi * math.inf + coef[0]', 'its moment returned '),
    ('huge', 'return coef[0] * 1e300 * phi_dot * 1e300', 'returned -inf at t = '),
    ('none', 'return None', 'its moment returned None, not a float array'),
    ('text', "return 'abc'", 'its moment returned str, not a float array'),
    ('exits', 'raise SystemExit(0)', 'its moment raised SystemExit: 0'),
])
def test_a_misbehaving_moment_is_one_line_naming_the_effect(
        decay_csv: Path, tmp_path: Path, stem: str, body: str, says: str) -> None:
    """ValueError, numpy's 'SVD did not converge', ZeroDivisionError or TypeError from the
    equation-error start were tracebacks; SystemExit(0) in the moment ended fit with status 0
    and no output."""
    spec = effect(tmp_path, stem, body)
    one_line_error(rollid('fit', decay_csv, '--model', f'linear,{spec}', '--optimizer', 'fast'),
                   'fit', f'effect e_{stem}: ', says)


@pytest.mark.parametrize('verb, body', [
    ('fit', 'while True: pass'),
    ('fit', "__import__('time').sleep(3600)"),
    ('diagnose', 'while True: pass'),
])
def test_a_moment_that_never_returns_is_one_line(decay_csv: Path, tmp_path: Path, verb: str,
                                                 body: str) -> None:
    """A moment in an endless loop (or asleep) hung the tool forever; the probe along the
    record now gives up after terms.EFFECT_PROBE_LIMIT_S (10 s). The subprocess timeout
    is only the guard against the old hang, no speed assertion."""
    spec = effect(tmp_path, 'hang', body)
    args = ('--model', f'linear,{spec}', '--optimizer', 'fast') if verb == 'fit' else \
        ('--duration', '6', '--also', spec)
    one_line_error(rollid(verb, decay_csv, *args, timeout=150.0), verb,
                   'effect e_hang: its moment did not return within 10 s, evaluated once '
                   'along the record (coefficients h/Ix = ')


def test_a_misbehaving_moment_in_ladder_add(decay_csv: Path, tmp_path: Path) -> None:
    spec = effect(tmp_path, 'zd', 'return 1/0')
    one_line_error(rollid('ladder', decay_csv, '--add', spec, '--duration', '6'), 'ladder',
                   'effect e_zd: its moment raised ZeroDivisionError')


@pytest.mark.parametrize('stem, body, says', [
    ('raises', "raise ValueError('bad moment')", 'its moment raised ValueError: bad moment'),
    ('nan', "return phi * float('nan')", 'its moment returned NaN'),
])
def test_a_broken_effect_of_also_is_an_error_not_left_out(
        decay_csv: Path, tmp_path: Path, stem: str, body: str, says: str) -> None:
    """The user asked for the effect by name: it vanished from the ranking, exit 0."""
    spec = effect(tmp_path, stem, body)
    one_line_error(rollid('diagnose', decay_csv, '--duration', '6', '--also', spec),
                   'diagnose', f'effect e_{stem}: ', says)


@pytest.mark.parametrize('kw, says', [
    ({'role': 'banana'}, "role 'banana' is not one of damping, restoring, external, memory, "
                         'output'),
    ({'name': 'quadratic_damping'}, "effect name 'quadratic_damping' is the library's"),
    ({'name': 'paper'}, "effect name 'paper' is the library's"),
    ({'name': 'bad name, with comma'}, "effect name 'bad name, with comma': only letters"),
])
def test_an_effect_that_clashes_is_refused_at_load(decay_csv: Path, tmp_path: Path,
                                                   kw: dict[str, str], says: str) -> None:
    """A role the code does not know, a library term's name (it stood twice in the table,
    indistinguishable) or a name with commas or spaces were taken."""
    spec = effect(tmp_path, 'clash', **kw)
    one_line_error(rollid('fit', decay_csv, '--model', f'linear,{spec}'), 'fit', '--model',
                   says)
    one_line_error(rollid('diagnose', decay_csv, '--also', spec), 'diagnose', '--also', says)


def test_a_term_named_twice_is_refused(decay_csv: Path, tmp_path: Path) -> None:
    """The doubled spec was printed as the model."""
    one_line_error(rollid('fit', decay_csv, '--model', 'quadratic_damping,quadratic_damping'),
                   'fit', '--model quadratic_damping,quadratic_damping: quadratic_damping is '
                   'named twice')
    one_line_error(rollid('fit', decay_csv, '--model', 'paper,paper'), 'fit',
                   'paper is named twice')
    one_line_error(rollid('ladder', decay_csv, '--add', 'cubic_damping,cubic_damping'),
                   'ladder', '--add', 'cubic_damping is named twice')
    one_line_error(rollid('diagnose', decay_csv, '--also', 'coupling[pitch],coupling[pitch]'),
                   'diagnose', '--also', 'coupling[pitch] is named twice')
    a, b = effect(tmp_path, 'one', name='mine'), effect(tmp_path, 'two', name='mine')
    one_line_error(rollid('fit', decay_csv, '--model', f'linear,{a},{b}'), 'fit',
                   'mine is named twice')
    # a term a shorthand already brings is taken once, as before
    proc = rollid('fit', decay_csv, '--model', 'paper,quadratic_damping', '--optimizer', 'fast')
    assert proc.returncode == 0, proc.stderr


def test_errors_name_the_option_given(decay_csv: Path) -> None:
    """ladder --add bogus said '--model linear,bogus', --start-model bogus '--model bogus'."""
    line = one_line_error(rollid('ladder', decay_csv, '--add', 'bogus'), 'ladder',
                          "--add bogus: unknown term 'bogus'")
    assert '--model' not in line
    line = one_line_error(rollid('ladder', decay_csv, '--start-model', 'bogus'), 'ladder',
                          "--start-model bogus: unknown term 'bogus'")
    assert '--model' not in line


# -- records -----------------------------------------------------------------------------

@pytest.mark.parametrize('cell, says', [('abc', "'abc' is not a number"),
                                        ('inf', "'inf' is not a finite number"),
                                        ('-Infinity', "'-Infinity' is not a finite number")])
def test_a_csv_cell_that_is_not_a_number_is_refused(tmp_path: Path, cell: str,
                                                    says: str) -> None:
    """Text or inf in the roll column was read as a gap ('1 samples with no value dropped')."""
    t, phi = truth_decay()
    cells = [repr(float(v)) for v in np.degrees(phi)]
    cells[700] = cell
    f = write_csv(tmp_path / 'text.csv', t, cells)
    one_line_error(rollid('fit', f), 'fit', f'{f}: line 702, column \'roll_deg\': {says}')
    # a text column the loader does not read is no error
    g = tmp_path / 'notes.csv'
    g.write_text('time,roll_deg,note\n' + ''.join(
        f'{float(a)!r},{float(b)!r},{"ok" if i != 700 else "pushed"}\n'
        for i, (a, b) in enumerate(zip(t, np.degrees(phi)))))
    proc = rollid('fit', g, '--optimizer', 'fast')
    assert proc.returncode == 0, proc.stderr


def test_blank_and_nan_cells_are_gaps_said_in_one_time_base(tmp_path: Path) -> None:
    """The gap was 'after t = 5.070 s' (after the release) and its dropped sample 'first
    after t = 29.990 s' (file time) in one line."""
    t, phi = truth_decay()
    t = t + 20.0                                  # the file's clock does not start at 0
    cells = [repr(float(v)) for v in np.degrees(phi)]
    cells[700] = 'nan'
    cells[900] = ''
    f = write_csv(tmp_path / 'gap.csv', t, cells)
    proc = rollid('fit', f, '--optimizer', 'fast')
    assert proc.returncode == 0, proc.stderr
    gaps = next(ln for ln in proc.stdout.splitlines() if ln.startswith('gaps'))
    release = float(next(ln for ln in proc.stdout.splitlines()
                         if ln.startswith('release')).split()[1])
    first = t[700] - t[0] - release               # after the release
    assert f'2 samples with no value (blank or NaN cells) dropped, the first at {first:.3f} s ' \
           'after the release' in gaps, gaps
    assert f'{t[700]:.3f}' not in gaps and f'{t[699]:.3f}' not in gaps, gaps


@pytest.mark.parametrize('units, says', [
    ('roll=rad,roll=deg', "column 'roll' is given twice (roll=rad, roll=deg)"),
    ('nope=rad', "--units nope=rad: no column 'nope' (columns: time, roll)"),
    ('roll=deg,nope=rad', "no column 'nope'"),
])
def test_units_given_twice_or_for_no_column_are_refused(tmp_path: Path, units: str,
                                                        says: str) -> None:
    """The last of two units was taken silently; a unit for no column was ignored."""
    t, phi = truth_decay()
    f = write_csv(tmp_path / 'u.csv', t, [repr(float(v)) for v in phi], header='time,roll')
    one_line_error(rollid('fit', f, '--units', units), 'fit', says)
    proc = rollid('fit', f, '--units', 'ROLL=rad,time=s', '--optimizer', 'fast')
    assert proc.returncode == 0, proc.stderr       # a column named in any case


def test_a_record_without_a_release_says_so(tmp_path: Path) -> None:
    """A constant roll, or a vehicle on land (no heel let go), said 'too short: 1 samples
    after the release at t = 91.650 s'."""
    t = np.arange(0.0, 30.0, 0.01)
    f = write_csv(tmp_path / 'const.csv', t, ['0.573'] * t.size)
    line = one_line_error(rollid('fit', f), 'fit', 'no release found: the roll is constant '
                          '(0.573 deg)', 'a free decay needs a heel released')
    assert 'too short' not in line
    jitter = np.random.default_rng(1).normal(0.0, 0.02, t.size)   # deg: an IMU at rest
    b = imu_bag(tmp_path / 'land.mcap', t, np.radians(jitter))
    line = one_line_error(rollid('fit', b), 'fit', 'no release found: the roll never leaves '
                          'its rest level (it spans ')
    assert 'too short' not in line and '1767' not in line


def test_a_window_the_wrong_way_round_says_the_numbers_given(tmp_path: Path) -> None:
    """A bag stamped in epoch seconds said '--end 1.76723e+09 s must be after --start
    1.76723e+09 s'."""
    t, phi = truth_decay()
    b = imu_bag(tmp_path / 'a.mcap', t, phi)
    one_line_error(rollid('fit', b, '--start', '8', '--end', '7'), 'fit',
                   '--end 7 s must be after --start 8 s')
    one_line_error(rollid('fit', b, '--start', '1767225608', '--end', '1767225607.5'), 'fit',
                   '--end 1767225607.5 s must be after --start 1767225608 s')


def test_a_recording_cut_short_is_said_in_replays_words(tmp_path: Path) -> None:
    """A cut bag showed the reader's 'unreadable MCAP (RecordLengthLimitExceeded: ... length
    8674806532673119773 ...)'."""
    t, phi = truth_decay()
    full = imu_bag(tmp_path / 'full.mcap', t, phi)
    data = full.read_bytes()
    for frac in (0.5, 0.9):
        cut = tmp_path / f'cut{frac}.mcap'
        cut.write_bytes(data[: int(len(data) * frac)])
        line = one_line_error(rollid('fit', cut), 'fit', f'{cut}: recording cut short',
                              f'amphib_console recover {cut} FIXED.mcap')
        assert 'RecordLength' not in line and 'unreadable' not in line


def test_garbage_quaternions_give_no_numpy_warnings(tmp_path: Path) -> None:
    """Components of 1e200 (a damaged chunk's bytes) printed numpy's 'RuntimeWarning:
    overflow' lines from rpy_from_quat before the result; they are no orientation (a gap)."""
    t, phi = truth_decay()
    b = imu_bag(tmp_path / 'garbage.mcap', t, phi, garbage=slice(800, 803))
    proc = rollid('fit', b, '--optimizer', 'fast')
    assert proc.returncode == 0, proc.stderr
    assert 'Warning' not in proc.stderr and not proc.stderr.strip(), proc.stderr
    assert 'samples with no value' in proc.stdout


def test_rpy_from_quat_is_nan_where_the_norm_is_not_finite() -> None:
    import warnings

    from amphib_rollid.loaders import rpy_from_quat

    x = np.array([1e200, 0.0, np.inf, math.sin(0.1)])
    w = np.array([1e200, 1.0, 1.0, math.cos(0.1)])
    z = np.zeros(4)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        roll, pitch = rpy_from_quat(x, z, z, w)
    assert np.isnan(roll[[0, 2]]).all() and roll[1] == 0.0
    assert roll[3] == pytest.approx(0.2)


# -- library level -----------------------------------------------------------------------

def test_effect_errors_from_the_library(tmp_path: Path) -> None:
    """The same checks for Python callers: a bad effect file is a ValueError (and a
    RollIdError), a misbehaving moment an EffectError, not swallowed by the estimators'
    ``except ValueError`` (the free run's 'diverged')."""
    from amphib_rollid.errors import RollIdError
    from amphib_rollid.model import RollDecayModel
    from amphib_rollid.terms import EffectError, terms_from_spec

    with pytest.raises(ValueError, match="role 'banana'"):
        terms_from_spec(f"linear,{effect(tmp_path, 'r', role='banana')}")
    lib = terms_from_spec(f"linear,{effect(tmp_path, 'v', 'raise ValueError(7)')}")
    t, phi = truth_decay()
    with pytest.raises(EffectError, match='its moment raised ValueError: 7') as exc:
        RollDecayModel(lib, optimizer='fast').fit(t[200:] - t[200], phi[200:])
    assert isinstance(exc.value, RollIdError) and not isinstance(exc.value, ValueError)
    # a known moment without coefficients: -0.1 phi_dot, which linear damping then lacks
    zero = terms_from_spec(f"linear,{effect(tmp_path, 'z', 'return -0.1 * phi_dot', params='()')}")
    m0 = RollDecayModel('linear', optimizer='fast').fit(t[200:] - t[200], phi[200:])
    m1 = RollDecayModel(zero, optimizer='fast').fit(t[200:] - t[200], phi[200:])
    assert m0.params_['N/Ix'] - m1.params_['N/Ix'] == pytest.approx(0.05, abs=0.005)


# -- the identify node -------------------------------------------------------------------

def _node(**overrides: object) -> object:
    from rclpy.parameter import Parameter

    from amphib_rollid.nodes.identify import IdentifyNode

    params = [Parameter(k, value=v) for k, v in {'model': 'linear', 'optimizer': 'fast',
                                                  **overrides}.items()]
    return IdentifyNode(parameter_overrides=params)


def test_the_node_names_its_parameters_and_survives_a_bad_effect_file(ros: None,
                                                                      tmp_path: Path) -> None:
    """It said 'invalid parameters: --model nope' / '--segments 0' (the CLI's options), and
    an effect file raising at import crashed its start-up with a traceback."""
    f = tmp_path / 'raises_at_import.py'
    f.write_text("raise RuntimeError('boom at import')\n")
    for overrides, says in (({'model': 'nope'}, "invalid parameters: model = nope: unknown "
                                                "term 'nope'"),
                            ({'segments': '0'}, 'invalid parameters: segments = 0: the number '
                                                'of stages must be 1..10'),
                            ({'model': f'linear,{f}:X'}, 'importing it raised RuntimeError: '
                                                         'boom at import')):
        with pytest.raises(SystemExit) as exc:
            _node(**overrides).destroy_node()   # type: ignore[attr-defined]
        text = str(exc.value.code)
        assert says in text and '\n' not in text and '--' not in text, text


def test_the_installed_node_names_a_mistyped_parameter(launch: Callable[..., Any]) -> None:
    """``identify --ros-args -p trigger:=2.0`` (meant: trigger_deg) ran with the default
    without a word; now one warning at start-up names the override it ignored."""
    proc = launch('amphib_rollid', 'identify', '--ros-args', '-p', 'trigger:=2.0',
                  '-p', 'topic:=/nobody', '-p', 'idle_timeout_s:=600.0')
    deadline = time.monotonic() + 20.0
    while 'waiting for roll decays' not in proc.stderr:
        assert proc.popen.poll() is None, proc.stderr
        assert time.monotonic() < deadline, proc.stderr
        time.sleep(0.05)
    time.sleep(0.3)
    assert proc.stop() == 0, proc.stderr
    said = [ln for ln in proc.stderr.splitlines() if 'not declared' in ln]
    assert len(said) == 1 and '[WARN]' in said[0] and said[0].endswith(
        'ignored: trigger (did you mean trigger_deg?)'), proc.stderr
