"""``rollid fit``: identify a roll-decay model from one trial."""

from __future__ import annotations

import argparse

from amphib_rollid.cli.common import (
    add_fit_arguments,
    add_output_arguments,
    add_trial_arguments,
    load_args,
    segments_k,
    table_stream,
    write_json,
    writing_report,
)
from amphib_rollid.summary import fit_trial, parse_terms, result_dict, run_segments, summary_lines


class FitVerb:
    """Identify a roll-decay model (eq. 9, eq. 10 or a term list) from one trial.

    Prints the equation, the coefficients with 95 % intervals, natural period, damping
    ratio, NRMSE, RMS error (deg), AIC/BIC and any warning; --json writes the same numbers,
    --report an HTML page with plots, --segments identifies the decay stage by stage.
    """

    NAME = 'fit'

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        add_trial_arguments(parser)
        add_fit_arguments(parser)
        parser.add_argument('--segments', metavar='auto|none|K', default='none',
                            help='segmented identification: auto, none (default) or K stages')
        add_output_arguments(parser)

    def main(self, *, args: argparse.Namespace) -> int | str:
        terms = parse_terms(args.model)
        k = segments_k(args.segments)
        trial = load_args(args, args.trial)
        model = fit_trial(trial, terms, optimizer=args.optimizer, seed=args.seed)
        segments = (run_segments(trial, k, args.optimizer, args.seed) if k is not None
                    else None)
        res = result_dict(model, trial, spec=args.model, segments=segments)
        out = table_stream(args)
        print('\n'.join(summary_lines(res)), file=out)
        if args.json:
            write_json(res, args.json)
        if args.report:
            from amphib_rollid.report import write_fit_report

            linear = None if terms.is_linear_model() else fit_trial(
                trial, 'linear', optimizer=args.optimizer, seed=args.seed)
            with writing_report(args.report):
                page = write_fit_report(args.report, trial, model, result=res, linear=linear,
                                        segments=segments)
            print(f'report    {page}', file=out)
        return 0
