"""``rollid diagnose``: where the model fails and which physical effect is missing."""

from __future__ import annotations

import argparse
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
from amphib_rollid.diagnose import (
    candidate_label,
    implausible_notes,
    rank_note,
    significance_label,
    spec_label,
    user_effect_notes,
)
from amphib_rollid.errors import RollIdError
from amphib_rollid.summary import parse_terms, trial_dict

#: What the verdict's summary says of a leftover within ``floor_ratio`` of the noise floor
#: (:func:`amphib_rollid.diagnose._near_floor`): its ``missing`` line then does not call it
#: structure no library effect explains (user audit: read as a large leftover).
NEAR_FLOOR = 'x the noise floor: too small to attribute'


def diagnosis_lines(d: dict[str, Any]) -> list[str]:
    """Human summary of ``Diagnosis.to_dict()`` (contract F)."""
    base = d.get('baseline', {}) or {}
    metrics = base.get('metrics', {}) or {}
    nr = metrics.get('nrmse')
    nr_pct = None if nr is None else 100 * nr
    terms = base.get('terms', '')
    terms = ','.join(terms) if isinstance(terms, list) else str(terms)
    # the BIC of the decisions is the n_eff one; the raw-n one (unlabelled here before)
    # is ~9000 lower on a 3000-sample KVLCC2 record and means nothing beside the dBICs
    out = [f"baseline  {terms}  NRMSE {fmt_num(nr_pct, '.3f')} %  BIC (n_eff) "
           f"{fmt_num(metrics.get('bic_eff'), '.1f')}  (n_eff "
           f"{fmt_num(metrics.get('n_eff'), '.1f')} of {fmt_num(metrics.get('n'), '.0f')} "
           f"samples; raw-n BIC "
           f"{fmt_num(metrics.get('bic'), '.1f')})"]
    cands = d.get('candidates', []) or []
    if cands:
        out.append(f"{'rank':<5}{'effect':<28}{'dBIC':>10}{'NRMSE %':>10}{'error fall':>12}"
                   f"{'p':>10}{'significant':>13}")
        for i, c in enumerate(cands, start=1):
            nrc = c.get('nrmse')
            fall = c.get('error_fall')
            name = candidate_label(c)
            out.append(f"{i:<5}{name:<28}{fmt_num(c.get('delta_bic'), '.1f'):>10}"
                       f"{fmt_num(None if nrc is None else 100 * nrc, '.3f'):>10}"
                       f"{fmt_num(None if fall is None else 100 * fall, '.1f') + ' %':>12}"
                       f"{fmt_num(c.get('p_value'), '.1e'):>10}"
                       f"{significance_label(c):>13}")
        out.append(f'     ({rank_note(cands)})')
        out += user_effect_notes(cands, '     ')
        out += implausible_notes(cands, '     ')
    verdict = d.get('verdict', {}) or {}
    out.append(f"verdict   {verdict.get('summary', '')}")
    note = ('' if not verdict.get('unexplained') else
            '  (a leftover at the noise floor remains: too small to attribute)'
            if NEAR_FLOOR in str(verdict.get('summary', '')) else
            '  (structure remains that no library effect explains)')
    out.append(f"missing   {spec_label(verdict.get('missing_effect'), cands) or 'none'}{note}")
    rival = verdict.get('rival')
    if rival:
        pc = 100 * rival['confusion_probability']
        conf = (f'an ideal test confuses them in {fmt_num(pc, ".2g")} %' if pc >= 0.01 else
                'an ideal test would practically never confuse them')
        out.append(f"rival     {spec_label(rival['effect'], cands)}: free runs "
                   f"{fmt_num(rival['separation_sigma'], '.1f')} noise sigma apart over the "
                   f"record ({conf}; in 5 % at a noise of "
                   f"{fmt_num(rival['noise_needed_deg'], '.2g')} deg)")
    return out


class DiagnoseVerb:
    """Compare the model with the trial, localise the misfit, rank the missing effects.

    Fits the baseline (--model, default linear = eq. 9), localises the misfit (cycles,
    amplitude, phase plane, period, auxiliary channels, whiteness), tries every effect of
    the term library on top, and your own effects given with --also (warm-started refit,
    delta BIC, error fall, significance), and gives a verdict in words; --json writes
    baseline, failures, candidates and verdict.
    """

    NAME = 'diagnose'

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        add_trial_arguments(parser)
        parser.add_argument('--model', metavar='TERMS', default='linear',
                            help='baseline terms (default linear, eq. 9)')
        add_seed_argument(parser)
        add_diagnose_arguments(parser)
        add_output_arguments(parser)

    def main(self, *, args: argparse.Namespace) -> int | str:
        parse_terms(args.model)
        also = also_specs(args)
        try:
            from amphib_rollid.diagnose import diagnose
        except ImportError as err:
            raise RollIdError(f'diagnosis not available in this build ({err})') from err
        trial = load_args(args, args.trial)
        result = diagnose(trial, args.model, seed=args.seed, config=diagnose_config(args),
                          extra_terms=also)
        d = result.to_dict()
        d['trial'] = trial_dict(trial)    # the record and window, as fit's JSON has it
        out = table_stream(args)
        print('\n'.join(trial_lines(trial)), file=out)
        print('\n'.join(diagnosis_lines(d)), file=out)
        if args.json:
            write_json(d, args.json)
        if args.report:
            from amphib_rollid.report import write_diagnosis_report

            with writing_report(args.report):
                page = write_diagnosis_report(args.report, trial, d, diagnosis=result)
            print(f'report    {page}', file=out)
        return 0
