"""Plots and an HTML page for the error ladder (:mod:`amphib_rollid.ladder`).

:func:`plot_ladder` draws NRMSE (with the noise floor) and the dBIC (n_eff) of each step,
the number the ladder decided on (the raw-n BIC fell by ~12,700 on KVLCC2 where the
decisions were -142 and -53);
:func:`plot_steps` overlays the measured roll and each step's free run with the residuals;
:func:`write_ladder_page` writes ``index.html`` with both and the step table. The
``rollid ladder --report`` page of :mod:`amphib_rollid.report` (rollid-io) may use these.
"""

from __future__ import annotations

import html
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use('Agg')
from matplotlib.figure import Figure  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ['ladder_figure', 'plot_ladder', 'plot_steps', 'write_ladder_page']


def ladder_figure(d: dict[str, Any]) -> Figure:
    """The figure of :func:`plot_ladder`: NRMSE (%) per step (left) and each step's
    dBIC (n_eff) against the step before (right; negative = the added effect paid for its
    parameters), from ``Ladder.to_dict()``."""
    steps = d.get('steps', [])
    fig = Figure(figsize=(11.0, 3.8), layout='tight')
    a1, a2 = fig.subplots(1, 2)
    x = np.arange(len(steps))
    labels = ['start' if s.get('added') is None else str(s['added']) for s in steps]
    a1.plot(x, [100 * (s.get('nrmse') or np.nan) for s in steps], 'o-', label='NRMSE')
    nf = d.get('noise_floor_nrmse')
    if nf:
        a1.axhline(100 * nf, color='k', ls='--', lw=0.8, label='noise floor')
    a1.set_ylabel('NRMSE (%)')
    a1.set_yscale('log')
    a1.legend(fontsize=8)
    dbic = [np.nan if s.get('delta_bic') is None else float(s['delta_bic']) for s in steps]
    a2.bar(x, dbic, color=['tab:green' if v < 0 else 'tab:red' for v in dbic])
    a2.axhline(0.0, color='k', lw=0.8)
    a2.set_ylabel('dBIC (n_eff) of the step')
    for ax in (a1, a2):
        ax.set_xticks(x, labels, rotation=20, fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Error ladder: {d.get('trial', '')}")
    return fig


def plot_ladder(d: dict[str, Any], path: str | Path) -> Path:
    """Save :func:`ladder_figure` of ``Ladder.to_dict()`` as a PNG; returns its path."""
    out = Path(path)
    ladder_figure(d).savefig(out, dpi=110)
    return out


def plot_steps(trial: Any, lad: Any, path: str | Path) -> Path:
    """Measured roll and each step's free run (top), residuals (bottom)."""
    out = Path(path)
    t = np.asarray(trial.t_s, dtype=float)
    y = np.asarray(trial.phi, dtype=float)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(11.0, 6.0), sharex=True)
    a1.plot(t, np.degrees(y), color='k', lw=1.0, label='measured')
    for s in lad.steps:
        pred = np.asarray(s.model.predict(), dtype=float)
        lab = 'start' if s.added is None else f'+ {s.added}'
        a1.plot(t, np.degrees(pred), lw=0.8, label=lab)
        a2.plot(t, np.degrees(y - pred), lw=0.7, label=lab)
    a1.set_ylabel('roll (deg)')
    a2.set_ylabel('measured - model (deg)')
    a2.set_xlabel('time since release (s)')
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc='upper right')
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def write_ladder_page(out_dir: str | Path, trial: Any, lad: Any) -> Path:
    """``index.html`` of the ladder: table, NRMSE/dBIC plot, overlays; returns its path.

    The table's "BIC (n)" is the raw-n BIC of each step, "dBIC (n_eff)" and p the step's
    criteria with the effective sample size (:data:`amphib_rollid.cli.ladder.BIC_LEGEND`
    below the table says so); parameters carry the units of their term definitions.
    """
    from amphib_rollid.ladder import BIC_LEGEND, param_text

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    d = lad.to_dict()
    rng = float(np.ptp(np.asarray(trial.phi, dtype=float))) or 1.0
    d['noise_floor_nrmse'] = lad.noise_sigma_rad / rng
    plot_ladder(d, out / 'ladder.png')
    plot_steps(trial, lad, out / 'ladder_steps.png')
    rows = []
    for s, step in zip(d['steps'], lad.steps):
        fall = s.get('error_fall')
        units = {q.key: q.unit for q in step.model.terms.param_defs}
        rows.append('<tr>' + ''.join(f'<td>{html.escape(str(v))}</td>' for v in (
            s['index'], s.get('added') or '(start)', f"{100 * s['nrmse']:.3f}",
            '' if fall is None else f'{-100 * fall:+.0f} %', f"{s['bic']:.0f}",
            '' if s.get('delta_bic') is None else f"{s['delta_bic']:+.1f}",
            '' if s.get('p_value') is None else f"{s['p_value']:.1e}",
            param_text(s['params'], units))) + '</tr>')
    n = getattr(lad.steps[0].model, 'n', None)
    n_text = '' if n is None else f' = {n}'
    page = out / 'index.html'
    page.write_text(
        '<!doctype html><html><head><meta charset="utf-8">'
        f'<title>rollid ladder: {html.escape(str(d.get("trial")))}</title></head><body>'
        f'<h1>Error ladder: {html.escape(str(d.get("trial")))} ({d.get("mode")})</h1>'
        f'<p>{html.escape(str(d.get("summary")))}</p>'
        f'<p>noise floor: {math.degrees(lad.noise_sigma_rad):.4f} deg '
        f'(NRMSE {100 * d["noise_floor_nrmse"]:.3f} %)</p>'
        '<table border="1" cellpadding="3"><tr><th>step</th><th>added</th><th>NRMSE %</th>'
        '<th>error fall</th><th>BIC (n)</th><th>dBIC (n_eff)</th><th>p (n_eff)</th>'
        '<th>parameters</th></tr>'
        + ''.join(rows) + '</table>'
        + '<p>' + '<br>'.join(html.escape(item.format(n=n_text)) for item in BIC_LEGEND)
        + '</p>'
        + ''.join(f'<p>step {s["index"]}: {html.escape(s["note"])}</p>'
                  for s in d['steps'] if s['index'] > 0 and s.get('note')) +
        '<p><img src="ladder.png" alt="NRMSE and dBIC (n_eff) per step"></p>'
        '<p><img src="ladder_steps.png" alt="measured and model per step"></p>'
        '</body></html>\n', encoding='utf-8')
    return page
