"""``rollid``: identify roll motion from free-decay trials (the paper's eqs. 9-12).

Verbs, one class each (ros2cli style, ``docs/style.md`` 1.2): the docstring's first line is
the verb's help, ``add_arguments(parser)`` adds its options, ``main(*, args)`` returns 0 or
a one-line message, which :func:`main` prints on stderr with exit status 1. Before a verb
runs, the dispatcher checks its ``--json`` and ``--report`` paths
(:func:`~amphib_rollid.cli.common.check_outputs`: a path that cannot be written is one line
before any fit, no folder tree is created). The dispatcher catches
:class:`~amphib_rollid.errors.RollIdError` and ``OSError`` (one line, status 1), turns
Ctrl-C into 130 and leaves argparse its 2; anything else is a bug and keeps its traceback.

Examples
--------
``rollid fit run.mcap --model paper --json fit.json --report out/``
``rollid schemes a.mcap b.mcap c.mcap --json schemes.json``
``rollid diagnose run.mcap --json diag.json`` / ``rollid ladder run.mcap``
``rollid vehicle-diagnose field_run.mcap --json vdiag.json`` (the same loop for the vehicle)
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import os
import sys

from amphib_rollid.cli.common import check_outputs
from amphib_rollid.cli.diagnose import DiagnoseVerb
from amphib_rollid.cli.fit import FitVerb
from amphib_rollid.cli.ladder import LadderVerb
from amphib_rollid.cli.schemes import SchemesVerb
from amphib_rollid.cli.vehicle_diagnose import VehicleDiagnoseVerb
from amphib_rollid.cli.vehicle_ladder import VehicleLadderVerb
from amphib_rollid.errors import RollIdError

__all__ = ['VERBS', 'main']

#: The verbs of ``rollid``, in help order.
VERBS = (FitVerb, SchemesVerb, DiagnoseVerb, LadderVerb, VehicleDiagnoseVerb, VehicleLadderVerb)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='rollid', description='Identify roll motion from free-decay trials '
        '(MCAP bags, MT Manager exports, CSV) with the models of the paper (eqs. 9-12).')
    sub = parser.add_subparsers(dest='verb', metavar='VERB', title='verbs')
    for cls in VERBS:
        doc = (cls.__doc__ or '').strip()
        verb_parser = sub.add_parser(
            cls.NAME, help=doc.splitlines()[0] if doc else '', description=doc,
            formatter_class=argparse.RawDescriptionHelpFormatter)
        verb = cls()
        verb.add_arguments(verb_parser)
        verb_parser.set_defaults(_verb=verb)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``rollid``; returns the exit status (0, 1 with a message on stderr, 2, 130)."""
    parser = _parser()
    args = parser.parse_args(argv)
    verb = getattr(args, '_verb', None)
    if verb is None:
        parser.print_help()
        return 0
    try:
        check_outputs(args)             # before any work: a bad path costs no run
        rc = verb.main(args=args)
    except BrokenPipeError:
        # stdout closed early (``rollid fit x | head``): nothing left to say to anyone.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except RollIdError as err:
        rc = f'rollid {verb.NAME}: {err}'
    except OSError as err:
        where = f'{err.filename}: ' if err.filename else ''
        rc = f'rollid {verb.NAME}: {where}{err.strerror or err}'
    except KeyboardInterrupt:
        print(f'rollid {verb.NAME}: interrupted', file=sys.stderr)
        return 130
    if isinstance(rc, str):
        print(rc, file=sys.stderr)
        return 1
    return int(rc)
