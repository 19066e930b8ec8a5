"""``rollid ladder``: add effects one by one and watch the error fall."""

from __future__ import annotations

import argparse
from typing import Any

from amphib_rollid.cli.common import (
    add_diagnose_arguments,
    add_output_arguments,
    add_seed_argument,
    add_trial_arguments,
    diagnose_config,
    fmt_num,
    load_args,
    table_stream,
    trial_lines,
    write_json,
)
from amphib_rollid.errors import RollIdError
from amphib_rollid.summary import parse_terms


def ladder_steps(d: dict[str, Any]) -> list[dict[str, Any]]:
    """The steps of ``Ladder.to_dict()`` (a list under 'steps', or the dict is the list)."""
    steps = d.get('steps', d) if isinstance(d, dict) else d
    return list(steps) if isinstance(steps, list) else []


def ladder_lines(d: dict[str, Any]) -> list[str]:
    """Human table of an error ladder."""
    out = [f"{'step':<5}{'added':<26}{'NRMSE %':>10}{'BIC':>12}  terms"]
    for i, s in enumerate(ladder_steps(d)):
        m = s.get('metrics', {}) or {}
        nr = s.get('nrmse', m.get('nrmse'))
        bic = s.get('bic', m.get('bic'))
        terms = s.get('terms', [])
        out.append(f"{i:<5}{str(s.get('added') or '(start)'):<26}"
                   f"{fmt_num(None if nr is None else 100 * nr, '.3f'):>10}"
                   f"{fmt_num(bic, '.1f'):>12}  "
                   f"{','.join(terms) if isinstance(terms, list) else terms}")
    out += [f"     step {i}: {s['note']}" for i, s in enumerate(ladder_steps(d))
            if i > 0 and s.get('note')]    # step 0's note is 'start'
    if isinstance(d, dict) and d.get('summary'):
        out.append(f"summary   {d['summary']}")
    return out


class LadderVerb:
    """Error ladder: add the best significant effect until none is significant.

    Automatic (default: start from --start-model, add the best significant library effect
    each step) or manual (--add a,b,c: the user's order); prints each step's model, NRMSE,
    BIC and what was added; --json lists the steps, --report plots them.
    """

    NAME = 'ladder'

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        add_trial_arguments(parser)
        parser.add_argument('--start-model', metavar='TERMS', default='linear',
                            help='first step (default linear, eq. 9)')
        parser.add_argument('--add', metavar='TERM[,TERM...]', default=None,
                            help='manual ladder: add these effects in this order')
        add_seed_argument(parser)
        add_diagnose_arguments(parser)
        add_output_arguments(parser)

    def main(self, *, args: argparse.Namespace) -> int | str:
        parse_terms(args.start_model)
        manual = None
        if args.add:
            manual = [s.strip() for s in args.add.split(',') if s.strip()]
            if not manual:
                raise RollIdError(f'--add {args.add!r}: no effect named (a comma list of terms)')
            parse_terms(','.join([args.start_model, *manual]))
        try:
            from amphib_rollid.ladder import ladder
        except ImportError as err:
            raise RollIdError(f'error ladder not available in this build ({err})') from err
        trial = load_args(args, args.trial)
        result = ladder(trial, start=args.start_model, manual=manual, seed=args.seed,
                        config=diagnose_config(args))
        d = result.to_dict()
        out = table_stream(args)
        print('\n'.join(trial_lines(trial)), file=out)
        print('\n'.join(ladder_lines(d)), file=out)
        if args.json:
            write_json(d, args.json)
        if args.report:
            from amphib_rollid.ladder_report import write_ladder_page

            page = write_ladder_page(args.report, trial, result)
            print(f'report    {page}', file=out)
        return 0
