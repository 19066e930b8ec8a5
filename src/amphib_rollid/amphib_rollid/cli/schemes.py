"""``rollid schemes``: the scheme study of Fig. 9 over several trials."""

from __future__ import annotations

import argparse
from pathlib import Path

from amphib_rollid.cli.common import (
    add_fit_arguments,
    add_output_arguments,
    add_trial_arguments,
    check_output_file,
    load_args,
    table_stream,
    write_json,
    writing_report,
)
from amphib_rollid.errors import RollIdError
from amphib_rollid.schemes_study import COLUMNS, LEGACY_KEYS, NOTES, study, table_lines
from amphib_rollid.summary import parse_terms


class SchemesVerb:
    """Identify a set of trials and tabulate k/Ix, d/Ix, e/Ix, p/Ix, N/Ix, eta per scheme.

    The scheme study of the paper's Fig. 9: each trial is fitted with the nonlinear model
    (--model, default eq. 10) and the linear equation (eq. 9); the table gives k/Ix, d/Ix,
    e/Ix, p/Ix, N/Ix, (N/Ix)_lin, eta = (N/Ix)/(N/Ix)_lin, the period T(A0) and damping
    ratio zeta(A0) both at the trial's initial amplitude A0 (describing function of the
    nonlinear model), the small-amplitude natural period T_n and A0 per scheme (name from
    the bag's 'amphib_tank_test' metadata, else the file name), printed, as JSON, as a PNG
    plot next to the JSON and, with --report, as an HTML page.
    """

    NAME = 'schemes'

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        add_trial_arguments(parser, many=True)
        add_fit_arguments(parser)
        add_output_arguments(parser, json_required=True)

    def main(self, *, args: argparse.Namespace) -> int | str:
        parse_terms(args.model)
        png = None if args.json == '-' else Path(args.json).with_suffix('.png')
        if png is not None:         # the plot beside the JSON, checked before the fits
            check_output_file(png, 'plot beside --json')
        trials = [load_args(args, path) for path in args.trials]
        names = [t.meta.get('scheme') or t.name for t in trials]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup and all(t.meta.get('scheme') for t in trials):
            raise RollIdError(f'scheme {", ".join(dup)} given more than once')
        rows = study(trials, model=args.model, optimizer=args.optimizer, seed=args.seed)
        out = table_stream(args)
        print('\n'.join(table_lines(rows)), file=out)
        doc = {'model': args.model, 'optimizer': args.optimizer, 'seed': args.seed,
               'columns': [{'key': k, 'header': h, 'unit': u,
                            **({'description': NOTES[k]} if k in NOTES else {})}
                           for k, h, u in COLUMNS],
               'legacy_keys': {k: f'same as {v} (kept for compatibility)'
                               for k, v in LEGACY_KEYS.items()},
               'schemes': rows}
        from amphib_rollid.report import plot_schemes, write_schemes_report

        if png is not None:
            with writing_report(png, 'plot beside --json'):
                png = plot_schemes(rows, png)
            doc['plot'] = str(png)
            print(f'plot      {png}', file=out)
        if args.report:
            with writing_report(args.report):
                page = write_schemes_report(args.report, rows)
            doc['report'] = str(page)
            print(f'report    {page}', file=out)
        write_json(doc, args.json)
        return 0
