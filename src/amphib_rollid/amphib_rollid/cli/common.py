"""Options and helpers shared by the ``rollid`` verbs."""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from contextlib import contextmanager
import json
import os
from pathlib import Path
import sys
from typing import TYPE_CHECKING, Any, TextIO

from amphib_dynamics.outputs import OutputError, check_new_file, write_error
from amphib_rollid.errors import RollIdError
from amphib_rollid.loaders import load_raw, load_trial, trial_from_raw
from amphib_rollid.summary import finite_or_none, fmt_num
from amphib_rollid.summary import parse_segments as segments_k
from amphib_rollid.terms import terms_from_spec
from amphib_rollid.trial import Trial

if TYPE_CHECKING:
    from amphib_rollid.diagnose import DiagnoseConfig

__all__ = ['REPORT_HELP', 'add_diagnose_arguments', 'add_fit_arguments', 'add_output_arguments',
           'add_seed_argument', 'add_trial_arguments', 'also_specs', 'check_output_file',
           'check_outputs', 'check_report_folder', 'diagnose_config', 'fmt_num', 'load_args',
           'load_args_and_rest', 'path_type', 'seed_type', 'segments_k', 'table_stream',
           'write_json', 'writing_report']

#: How ``--report DIR`` is taken (the help of every verb that has it).
REPORT_HELP = ('the folder is created if its parent exists (a missing parent is refused); '
               'files of an earlier report there are replaced')


def add_trial_arguments(parser: argparse.ArgumentParser, *, many: bool = False) -> None:
    """TRIAL (or TRIAL...) and the loader's options."""
    if many:
        parser.add_argument('trials', nargs='+', metavar='TRIAL',
                            help='MCAP bags/bag folders, MT Manager exports or CSV files')
    else:
        parser.add_argument('trial', metavar='TRIAL',
                            help='MCAP bag or bag folder, MT Manager export, or CSV file')
    parser.add_argument('--topic', metavar='T', default=None,
                        help='bag topic (default: the first with a roll of /imu/data, '
                        '/filter/euler, /filter/quaternion, then the other Imu, euler, '
                        'quaternion and odometry topics) or the roll column of an MT '
                        'export/CSV')
    parser.add_argument('--start', metavar='S', type=float, default=None,
                        help='release instant, s in the file\'s time base or s into the '
                        'record (as fit prints it) (default: found automatically, the first '
                        'extremum after the model is let go)')
    parser.add_argument('--end', metavar='S', type=float, default=None,
                        help='end of the fitted window, s in the file\'s time base or s into '
                        'the record')
    parser.add_argument('--duration', metavar='S', type=float, default=None,
                        help='fit at most this long after the release, s')
    parser.add_argument('--units', metavar='U', default=None,
                        help='CSV units: deg | rad (roll column), NAME=UNIT[,...] or a units '
                        'file (default: <stem>_units.csv next to the CSV, else the header\'s '
                        '"name [unit]" / "name (unit)", else a _deg / _rad suffix)')
    parser.add_argument('--frame', choices=('ENU', 'NWU', 'NED'), type=str.upper, default=None,
                        help='earth frame of the IMU orientation (default: from the file, '
                        'else ENU)')


def seed_type(text: str) -> int:
    """``--seed``: an integer 0 .. 2^31-1 (argparse's one error line otherwise)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not an integer') from None
    if not 0 <= v <= 2 ** 31 - 1:
        raise argparse.ArgumentTypeError(f'{v} is outside 0 .. 2^31-1')
    return v


def add_fit_arguments(parser: argparse.ArgumentParser, *, model_default: str = 'paper') -> None:
    """--model, --optimizer, --seed."""
    parser.add_argument('--model', metavar='TERMS', default=model_default,
                        help='linear (eq. 9), paper (eq. 10) or a comma list of terms, e.g. '
                        'quadratic_damping,quadratic_restoring (linear_damping and '
                        f'linear_restoring are always in; default {model_default})')
    parser.add_argument('--optimizer', choices=('auto', 'ga', 'fast'), default='auto',
                        help='genetic algorithm, fast least squares + output error, or the '
                        'better of both (default auto)')
    add_seed_argument(parser)


def add_seed_argument(parser: argparse.ArgumentParser) -> None:
    """--seed N (:func:`seed_type`), one declaration for every verb that draws at random."""
    parser.add_argument('--seed', metavar='N', type=seed_type, default=0,
                        help='random seed, 0 .. 2^31-1 (same seed, same result; default 0)')


def add_diagnose_arguments(parser: argparse.ArgumentParser) -> None:
    """--noise-corr S (the diagnosis's noise assumption) and --also TERMS (user effects)."""
    parser.add_argument('--noise-corr', metavar='S', type=float, default=0.0,
                        help='correlation time of the sensor noise, s (0 .. 1; default 0: '
                        'white). A noise that the sensor\'s output filter colours over a '
                        'few samples is otherwise taken for structure that the model leaves')
    parser.add_argument('--also', metavar='TERM[,TERM...]', default=None,
                        help='try these effects too, ranked with the library: your own '
                        '(FILE.py:Class, or an installed amphib_rollid.terms entry point; '
                        'docs/adding-an-effect.md) or a library term with its argument, '
                        'e.g. coupling[yaw_rate]')


def also_specs(args: argparse.Namespace) -> list[str]:
    """The term specs of ``--also``, each checked (RollIdError in one line for a bad one)."""
    if args.also is None:
        return []
    specs = [s.strip() for s in args.also.split(',') if s.strip()]
    if not specs:
        raise RollIdError(f'--also {args.also!r}: no effect named (a comma list of terms)')
    for i, spec in enumerate(specs):
        if spec in specs[:i]:
            raise RollIdError(f'--also {args.also}: {spec} is named twice: name each effect '
                              'once')
        try:
            terms_from_spec(spec)
        except RollIdError as err:
            raise RollIdError(f'--also: {err}') from err
    return specs


def diagnose_config(args: argparse.Namespace) -> DiagnoseConfig:
    """The DiagnoseConfig of the command-line options (RollIdError for a bad value)."""
    from amphib_rollid.diagnose import DiagnoseConfig
    try:
        return DiagnoseConfig(noise_corr_s=args.noise_corr)
    except ValueError as err:
        raise RollIdError(f'--noise-corr: {err}') from err


def path_type(text: str) -> str:
    """``--json`` / ``--report``: a path, not an empty string (which would write nothing)."""
    if not text.strip():
        raise argparse.ArgumentTypeError('empty path')
    return text


def add_output_arguments(parser: argparse.ArgumentParser, *, json_required: bool = False
                         ) -> None:
    """--json OUT and --report DIR."""
    parser.add_argument('--json', metavar='OUT', type=path_type, default=None,
                        required=json_required,
                        help='write the result as JSON to OUT (- for stdout; its folder must '
                        'exist, an existing file is replaced)')
    parser.add_argument('--report', metavar='DIR', type=path_type, default=None,
                        help=f'write an HTML report with PNG plots into DIR ({REPORT_HELP})')


def load_args(args: argparse.Namespace, path: str) -> Trial:
    """Load one trial with the loader options of ``args``."""
    return load_trial(path, topic=args.topic, start_s=args.start, end_s=args.end,
                      units=args.units, frame=args.frame, duration_s=args.duration)


def load_args_and_rest(args: argparse.Namespace, path: str) -> tuple[Trial, Trial]:
    """:func:`load_args`' trial and the record from the same release (and offset) to its
    end, from one read of the file: the record a start sweep with windows as long as the
    fitted one moves along (the release does not depend on ``--end``/``--duration``)."""
    raw = load_raw(path, topic=args.topic, units=args.units, frame=args.frame)
    trial = trial_from_raw(raw, start_s=args.start, end_s=args.end, duration_s=args.duration)
    return trial, trial_from_raw(raw, start_s=args.start)


def trial_lines(trial: Trial) -> list[str]:
    """The trial's heading of ``rollid diagnose`` / ``ladder``: release, fitted span, the
    time source (a bag's header stamps or receive times), gaps."""
    into = trial.t_release_s - float(trial.meta.get('record_start_s', 0.0) or 0.0)
    source = (f', source time {trial.t_release_s:.3f} s'
              if abs(into - trial.t_release_s) > 1e-9 else '')
    lines = [f'trial     {trial.name}  (release {into:.3f} s into the record{source}; '
             f'{trial.duration_s:.2f} s fitted)']
    if trial.meta.get('time_note'):
        lines.append(f"time      {trial.meta['time_note']}")
    if trial.meta.get('gaps'):
        lines.append(f"gaps      {trial.meta['gaps']}")
    if trial.meta.get('time_warning'):
        lines.append(f"warning   {trial.meta['time_warning']}")
    return lines


def table_stream(args: argparse.Namespace) -> TextIO:
    """Where a verb's human-readable table goes: stderr when ``--json -`` takes stdout."""
    return sys.stderr if args.json == '-' else sys.stdout


def check_output_file(path: str | os.PathLike[str], what: str) -> Path:
    """An output file of a verb (``--json OUT``, the plot beside it), checked before any
    work by :func:`amphib_dynamics.outputs.check_new_file` (an existing file is replaced, a
    missing folder is refused, not created): RollIdError in one line naming it."""
    try:
        return check_new_file(path, what, overwrite=True)
    except OutputError as err:
        raise RollIdError(str(err)) from None


def check_report_folder(folder: str | os.PathLike[str]) -> Path:
    """``--report DIR``, checked before any work (RollIdError in one line naming it).

    An existing folder is written into (its ``index.html`` must be writable; the files of
    an earlier report are replaced); a missing one is created by the report, one level
    only: its parent must be an existing folder in which it can be created (a typo in a
    path creates no tree of folders); anything else of that name is refused.
    """
    p = Path(folder)
    try:
        if p.is_dir():
            check_new_file(p / 'index.html', '--report', overwrite=True)
        elif p.exists() or p.is_symlink():
            raise OutputError(f'--report {p}: exists and is not a folder')
        else:       # may it be created there? (a file of that name, made and removed)
            check_new_file(p, '--report')
    except OutputError as err:
        raise RollIdError(str(err)) from None
    return p


def check_outputs(args: argparse.Namespace) -> None:
    """``--json`` and ``--report`` of any verb, before it loads or fits anything (the
    dispatcher calls it): a path that cannot be written costs no run."""
    out = getattr(args, 'json', None)
    if out and out != '-':
        check_output_file(out, '--json')
    folder = getattr(args, 'report', None)
    if folder:
        check_report_folder(folder)


@contextmanager
def writing_report(path: str | os.PathLike[str], what: str = '--report') -> Iterator[None]:
    """Around the writing of a ``--report`` folder (or a plot, ``what`` names it): a write
    that fails without naming its file (a full disk: ``No space left on device``) is one
    line naming it."""
    try:
        yield
    except OSError as err:
        if err.filename:            # open() names it: the dispatcher says which
            raise
        raise RollIdError(str(write_error(path, err, what))) from None


def write_json(obj: Any, out: str) -> None:
    """Write JSON (NaN -> null) to a file, or to stdout for ``-``.

    The file's folder must exist (:func:`check_outputs` said so before the run; nothing
    is created); a failed write is a RollIdError naming the file (``--json /dev/full:
    write failed (No space left on device)``).
    """
    text = json.dumps(finite_or_none(obj), indent=2, allow_nan=False)
    if out == '-':
        sys.stdout.write(text + '\n')
        return
    try:
        with open(out, 'w', encoding='utf-8') as f:
            f.write(text + '\n')
    except OSError as err:
        raise RollIdError(str(write_error(out, err, '--json'))) from None
