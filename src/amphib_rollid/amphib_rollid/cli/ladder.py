"""``rollid ladder``: add effects one by one and watch the error fall."""

from __future__ import annotations

import argparse
import textwrap
from typing import Any

from amphib_rollid.cli.common import (
    add_diagnose_arguments,
    add_output_arguments,
    add_seed_argument,
    add_trial_arguments,
    also_specs,
    diagnose_config,
    fmt_num,
    load_args,
    table_stream,
    trial_lines,
    write_json,
    writing_report,
)
from amphib_rollid.errors import RollIdError
from amphib_rollid.ladder import BIC_LEGEND, param_text, step_units
from amphib_rollid.summary import parse_terms, trial_dict
from amphib_rollid.terms import is_user_term, terms_from_spec


def ladder_steps(d: dict[str, Any]) -> list[dict[str, Any]]:
    """The steps of ``Ladder.to_dict()`` (a list under 'steps', or the dict is the list)."""
    steps = d.get('steps', d) if isinstance(d, dict) else d
    return list(steps) if isinstance(steps, list) else []


def ladder_lines(d: dict[str, Any], *, n: int | None = None) -> list[str]:
    """Human table of an error ladder: NRMSE, error fall, BIC (raw n), dBIC (n_eff), p per
    step, then each step's parameters with their units. ``n``: the sample count (said in
    the legend)."""
    steps = ladder_steps(d)
    out = [f"{'step':<5}{'added':<26}{'NRMSE %':>10}{'fall':>7}{'BIC (n)':>12}"
           f"{'dBIC (n_eff)':>14}{'p':>10}  terms"]
    for i, s in enumerate(steps):
        m = s.get('metrics', {}) or {}
        nr = s.get('nrmse', m.get('nrmse'))
        bic = s.get('bic', m.get('bic'))
        fall = s.get('error_fall')
        db = s.get('delta_bic')
        pv = s.get('p_value')
        terms = s.get('terms', [])
        out.append(f"{i:<5}{effect_label(s.get('added')) or '(start)':<26}"
                   f"{fmt_num(None if nr is None else 100 * nr, '.3f'):>10}"
                   f"{'' if fall is None else fmt_num(-100 * fall, '+.0f') + '%':>7}"
                   f"{fmt_num(bic, '.1f'):>12}"
                   f"{'' if db is None else fmt_num(db, '+.1f'):>14}"
                   f"{'' if pv is None else fmt_num(pv, '.1e'):>10}  "
                   f"{','.join(terms) if isinstance(terms, list) else terms}")
    nn = '' if n is None else f' = {n}'
    for item in BIC_LEGEND:
        out += textwrap.wrap(item.format(n=nn), 100, initial_indent=' ' * 10,
                             subsequent_indent=' ' * 12)
    if isinstance(d, dict) and d.get('mode') == 'manual' and len(steps) > 1:
        own = ', '.join(f"step {i}: {fmt_num(s.get('n_eff'), '.1f')}"
                        for i, s in enumerate(steps) if i > 0)
        out += textwrap.wrap(
            f'Here each step is scored on its own residual\'s n_eff ({own}); rollid '
            'diagnose ranks its candidates on one n_eff, the largest among them, so the '
            'same effect has a larger dBIC there; its footnote gives a user effect\'s dBIC '
            'on its own n_eff, the one to compare with this.', 100, initial_indent=' ' * 10,
            subsequent_indent=' ' * 12)
    out += [f"{' ' * 10}{effect_label(s['added'])} = {s['added']} (user effect)"
            for s in steps if s.get('added') and effect_label(s['added']) != s['added']]
    for i, s in enumerate(steps):
        if s.get('params'):
            out.append(f"{'params' if i == 0 else '':<10}{i}: "
                       f"{param_text(s['params'], step_units(s))}")
    out += [f"     step {i}: {s['note']}" for i, s in enumerate(steps)
            if i > 0 and s.get('note')]    # step 0's note is 'start'
    if isinstance(d, dict) and d.get('summary'):
        out.append(f"summary   {d['summary']}")
    return out


def effect_label(spec: str | None) -> str:
    """A step's effect in the table: its spec, but a user effect given by file by the
    ``name`` it declares (as :func:`amphib_rollid.diagnose.candidate_label`); its path is
    said once below the table."""
    if not spec or '.py:' not in spec:
        return str(spec or '')
    try:
        return ','.join(t.name for t in terms_from_spec(spec) if is_user_term(t)) or spec
    except (RollIdError, ValueError, KeyError):
        return spec


class LadderVerb:
    """Error ladder: add the best significant effect until none is significant.

    Automatic (default: start from --start-model, add the best significant library effect,
    or effect of --also, each step) or manual (--add a,b,c: the user's order); prints each
    step's NRMSE, error fall, BIC (raw sample count n), dBIC and F-test p (effective sample
    size n_eff), model and parameters (with the units of their term definitions) and what
    was added; --json lists the steps, --report plots them.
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
        parse_terms(args.start_model, '--start-model')
        manual = None
        if args.add is not None:
            manual = [s.strip() for s in args.add.split(',') if s.strip()]
            if not manual:
                raise RollIdError(f'--add {args.add!r}: no effect named (a comma list of terms)')
            for spec in manual:         # each effect on its own: the error names it
                parse_terms(spec, '--add')
            parse_terms(','.join(manual), '--add')
            # effects that clash with the first step's model (a coefficient key, a name)
            try:
                terms_from_spec(','.join([args.start_model, *manual]))
            except (RollIdError, ValueError, KeyError) as err:
                raise RollIdError(f'--add {args.add} with --start-model {args.start_model}: '
                                  f'{err}') from err
        also = also_specs(args)
        if manual is not None and also:
            raise RollIdError('--also is for the automatic ladder (it adds the candidates the '
                              'ladder may choose from); a manual ladder takes them in --add')
        try:
            from amphib_rollid.ladder import ladder
        except ImportError as err:
            raise RollIdError(f'error ladder not available in this build ({err})') from err
        trial = load_args(args, args.trial)
        cfg = diagnose_config(args)
        result = ladder(trial, start=args.start_model, manual=manual, seed=args.seed,
                        config=cfg, library=tuple(cfg.library) + tuple(also))
        d = result.to_dict()
        d['trial'] = trial_dict(trial)    # the record and window, as fit's JSON has it
        out = table_stream(args)
        print('\n'.join(trial_lines(trial)), file=out)
        print('\n'.join(ladder_lines(d, n=result.steps[0].model.n)), file=out)
        if args.json:
            write_json(d, args.json)
        if args.report:
            from amphib_rollid.ladder_report import write_ladder_page

            with writing_report(args.report):
                page = write_ladder_page(args.report, trial, result)
            print(f'report    {page}', file=out)
        return 0
