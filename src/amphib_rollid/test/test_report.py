"""Tests of amphib_rollid.report (HTML + PNG) and of the cycle analysis it plots (decay.py).

The cycle analysis is checked against closed forms of a linear damped oscillator; the
report against a fit of a truth decay written here.
"""

from __future__ import annotations

from html.parser import HTMLParser
import math
from pathlib import Path
import re
import struct

import numpy as np
import pytest

from amphib_rollid.decay import cycles, extinction, noise_sigma, periods, rest_level
from amphib_rollid.summary import fit_trial, result_dict
from amphib_rollid.trial import Trial


def damped(t: np.ndarray, *, a: float = 0.1, zeta: float = 0.05, omega: float = 3.0,
           offset: float = 0.0) -> np.ndarray:
    wd = omega * math.sqrt(1 - zeta ** 2)
    # Released at rest: x(0) = a, x'(0) = 0.
    return offset + a * np.exp(-zeta * omega * t) * (np.cos(wd * t)
                                                      + zeta * omega / wd * np.sin(wd * t))


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n', f'{path} is not a PNG'
    w, h = struct.unpack('>II', data[16:24])
    return int(w), int(h)


def test_periods_and_extinction_match_closed_form() -> None:
    t = np.arange(0.0, 20.0, 0.01)
    zeta, omega = 0.05, 3.0
    x = damped(t, zeta=zeta, omega=omega)
    c = cycles(t, x, band=1e-4)
    wd = omega * math.sqrt(1 - zeta ** 2)
    amp, per = periods(c)
    assert per.size >= 15
    np.testing.assert_allclose(per, 2 * math.pi / wd, rtol=2e-3)
    mean_amp, dec = extinction(c)
    delta = zeta * omega * math.pi / wd            # log decrement per half cycle
    # Successive extrema of a linear decay: decrement / mean amplitude = 2 tanh(delta / 2).
    np.testing.assert_allclose(dec / mean_amp, 2 * math.tanh(delta / 2), rtol=0.02)
    assert np.all(np.diff(np.abs(c.amp)) < 0)


def test_cycles_drops_half_cycle_cut_by_the_record_end() -> None:
    t = np.arange(0.0, 10.0 * math.pi / 3.0 - 0.3, 0.01)     # ends before a maximum
    x = damped(t, zeta=0.0)
    c_all = cycles(t, x, 1e-4, drop_incomplete=False)
    c = cycles(t, x, 1e-4)
    assert c_all.idx[-1] == t.size - 1 and c.idx.size == c_all.idx.size - 1
    assert c.t_zero.size == c.idx.size - 1


def test_rest_level_and_noise_sigma() -> None:
    t = np.arange(0.0, 30.0, 0.01)
    x = damped(t, offset=0.013)
    c = cycles(t, x - 0.013, 1e-4)
    assert rest_level(x[c.idx]) == pytest.approx(0.013, abs=2e-4)
    rng = np.random.default_rng(1)
    assert noise_sigma(x + rng.normal(0, 1e-3, t.size)) == pytest.approx(1e-3, rel=0.1)


@pytest.fixture(scope='module')
def fitted() -> tuple[Trial, object, object]:
    t = np.arange(0.0, 15.0, 0.01)
    rng = np.random.default_rng(4)
    phi = damped(t, a=0.08, zeta=0.06, omega=2.5) + rng.normal(0, 3e-4, t.size)
    trial = Trial(name='synthetic', t_s=t, phi=phi, meta={'source': 'synthetic',
                                                          'format': 'test', 'topic': 'phi'})
    return trial, fit_trial(trial, 'paper', optimizer='fast'), fit_trial(trial, 'linear',
                                                                          optimizer='fast')


def test_fit_report_page_and_plots(fitted: tuple[Trial, object, object], tmp_path: Path) -> None:
    from amphib_rollid.report import write_fit_report
    from amphib_rollid.segments import identify_segments

    trial, model, linear = fitted
    segs = identify_segments(trial, None, k=2)
    res = result_dict(model, trial, spec='paper', segments=segs)
    page = write_fit_report(tmp_path / 'rep', trial, model, result=res, linear=linear,
                            segments=segs)
    html = page.read_text()
    imgs = re.findall(r'<img src="([^"]+)"', html)
    assert set(imgs) == {'fit.png', 'residual.png', 'segments.png', 'extinction.png',
                         'period.png', 'damping.png'}
    for name in imgs:
        w, h = png_size(tmp_path / 'rep' / name)
        assert w >= 500 and h >= 300
    assert png_size(tmp_path / 'rep' / 'fit.png') == (1100, 400)
    # The table shows the fitted numbers and the metrics.
    assert f"{res['params']['k/Ix']:.6g}" in html
    assert f"{100 * res['metrics']['nrmse']:.5g}" in html
    assert 'linear eq. (9)' in html and 'eta' in html


def test_printed_summary_and_report_write_a_missing_value_alike(
        fitted: tuple[Trial, object, object], tmp_path: Path) -> None:
    """``rollid fit``'s summary lines wrote a missing value ``n/a`` (a twin formatter of
    summary.py) while its report, the diagnose and ladder tables wrote an em dash."""
    import copy

    from amphib_rollid.report import write_fit_report
    from amphib_rollid.summary import fmt_num, segment_line, summary_lines

    trial, model, _ = fitted
    res = copy.deepcopy(result_dict(model, trial, spec='paper'))
    res['ci']['k/Ix'] = None                      # an interval the fit could not give
    res['metrics']['rer_linear'] = None
    res['metrics']['rer_model'] = 0.5
    lines = summary_lines(res)
    text = '\n'.join(lines)
    assert 'n/a' not in text, text
    k_line = next(ln for ln in lines if ln.lstrip().startswith('k/Ix ='))
    assert k_line.count('—') == 2, k_line         # both ends of the CI (no +- any more)
    assert 'linear eq. —, model 0.5' in text, text
    seg = segment_line({'index': 0, 't_start_s': 1.0, 't_start_std_s': None, 't_end_s': 5.0,
                        't_end_std_s': 0.25, 'n_over_ix': None, 'eta': 0.5, 'nrmse': None})
    assert seg == 'segment   1: 1.00 (± —) .. 5.00 (± 0.25) s  N/Ix —  eta 0.500  NRMSE — %'
    page = write_fit_report(tmp_path / 'rep', trial, model, result=res)
    assert 'n/a' not in page.read_text() and '—' in page.read_text()
    # NumPy scalars are numbers too (an np.int64 count used to print as missing)
    assert [fmt_num(np.int64(3)), fmt_num(np.float32(0.5), '.2f'), fmt_num(None),
            fmt_num('x')] == ['3', '0.50', '—', '—']


def test_schemes_plot(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from matplotlib.figure import Figure

    from amphib_rollid.report import write_schemes_report
    from amphib_rollid.schemes_study import COLUMNS

    titles: list[str] = []
    save = Figure.savefig

    def savefig(fig: Figure, *a: object, **k: object) -> None:
        titles.extend(ax.get_title() for ax in fig.axes if ax.get_title())
        save(fig, *a, **k)

    monkeypatch.setattr(Figure, 'savefig', savefig)

    rows = [{'scheme': s, 'k/Ix': k, 'd/Ix': 0.1, 'e/Ix': None, 'p/Ix': 1.0, 'N/Ix': 0.05,
             '(N/Ix)_lin': 0.06, 'eta': 0.05 / 0.06, 'period_s': 2 * math.pi / math.sqrt(k),
             'damping_ratio': 0.02, 'nrmse': 0.01, 'trial': s} for s, k in (('a', 9.0),
                                                                              ('b', 7.0))]
    page = write_schemes_report(tmp_path, rows)
    assert png_size(tmp_path / 'schemes.png') == (1400, 840)
    # a panel per column: T(A0) and zeta(A0) are read beside the A0 they were taken at
    assert titles == [f'{head} ({unit})' for _, head, unit in COLUMNS]
    text = page.read_text()
    assert '<td class="l">a</td>' in text and '0.8333' in text and '—' in text


# -- the "Where the baseline fails" section of the diagnosis report ------------------------


class _Section(HTMLParser):
    """Tables (header + rows of cell text) and text under each <h3> of the failures section,
    and the tag nesting errors of the whole page."""

    VOID = frozenset({'meta', 'img', 'br', 'hr', 'link', 'input'})

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.errors: list[str] = []
        self.inside = False                 # after <h2>Where the baseline fails</h2>
        self.heading: str | None = None
        self.h3 = ''
        self.text: dict[str, str] = {}
        self.tables: dict[str, list[list[str]]] = {}
        self.row: list[str] | None = None
        self.cell: str | None = None
        self.h: str | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag not in self.VOID:
            self.stack.append(tag)
        if tag in ('h2', 'h3'):
            self.h = ''
        elif tag == 'tr':
            self.row = []
        elif tag in ('td', 'th'):
            self.cell = ''

    def handle_endtag(self, tag: str) -> None:
        if tag in self.VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f'</{tag}> closes {self.stack[-1:] or "nothing"}')
        else:
            self.stack.pop()
        if tag == 'h2' and self.h is not None:
            self.inside = self.h.strip() == 'Where the baseline fails'
            self.h = None
        elif tag == 'h3' and self.h is not None:
            self.h3, self.h = self.h.strip(), None
            if self.inside:
                self.text[self.h3] = ''
                self.tables[self.h3] = []
        elif tag in ('td', 'th') and self.row is not None and self.cell is not None:
            self.row.append(self.cell.strip())
            self.cell = None
        elif tag == 'tr' and self.row is not None:
            if self.inside and self.h3:
                self.tables[self.h3].append(self.row)
            self.row = None

    def handle_data(self, data: str) -> None:
        if self.h is not None:
            self.h += data
        elif self.cell is not None:
            self.cell += data
        elif self.inside and self.h3:
            self.text[self.h3] += data


def _section(page: Path) -> tuple[str, _Section]:
    raw = page.read_text()
    p = _Section()
    p.feed(raw)
    p.close()
    start = raw.index('<h2>Where the baseline fails</h2>')
    return raw[start:], p


def _close(cell: str, value: float, scale: float = 1.0) -> bool:
    """``cell`` shows ``value * scale`` to the precision it is printed with."""
    if cell == '—':
        return False
    shown = float(cell.replace('−', '-'))
    digits = cell.split('.')[1] if '.' in cell else ''
    step = 10.0 ** -len(digits)
    return abs(shown - value * scale) <= max(0.51 * step, 5e-3 * abs(value * scale))


@pytest.fixture(scope='module')
def diagnosed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """A real diagnosis (linear baseline on a quadratically damped decay with a pitch
    channel) and its report."""
    from scipy.integrate import solve_ivp

    from amphib_rollid.diagnose import diagnose
    from amphib_rollid.report import write_diagnosis_report

    t = np.arange(0.0, 15.0, 0.01)
    rng = np.random.default_rng(7)
    sol = solve_ivp(lambda _t, y: [y[1], -6.25 * y[0] - 0.1 * y[1] - 3.0 * abs(y[1]) * y[1]],
                    (0.0, 15.0), [0.1, 0.0], t_eval=t, rtol=1e-9, atol=1e-12)
    trial = Trial(name='quadratic', t_s=t, phi=sol.y[0] + rng.normal(0, 3e-4, t.size),
                  aux={'pitch': 0.01 * np.sin(1.3 * t) + rng.normal(0, 1e-4, t.size)},
                  meta={'source': 'synthetic', 'format': 'test', 'topic': 'phi'})
    result = diagnose(trial, 'linear')
    d = result.to_dict()
    page = write_diagnosis_report(tmp_path_factory.mktemp('diag'), trial, d, diagnosis=result)
    return page, d


def test_diagnosis_failures_section_is_labelled_tables(diagnosed: tuple[Path, dict]) -> None:
    page, d = diagnosed
    f = d['failures']
    raw, sec = _section(page)
    assert sec.errors == [] and sec.stack == [], 'page does not nest'
    # No Python repr of the failures object, no keys of it shown raw.
    for bad in ("{'", '{&#x27;', "[{", "'nrmse'", '&#x27;', 'rmse_deg', 'phi_edges_deg'):
        assert bad not in raw, bad
    for h in ('Overall', 'Per cycle (in time)', 'In amplitude', 'Period vs amplitude',
              'In the phase plane', 'Against the other measured channels',
              'Whiteness of the residual'):
        assert h in sec.tables, h

    overall = {r[0]: r[1] for r in sec.tables['Overall'][1:]}
    o = f['overall']
    assert _close(overall['NRMSE (RMS error / roll range)'], o['nrmse'], 100.0)
    assert _close(overall['RMS error'], o['rmse_deg'])
    assert _close(overall['sensor noise sigma'], o['noise_sigma_deg'])
    assert overall['samples'] == str(o['n'])

    head, *rows = sec.tables['Per cycle (in time)']
    assert head[:5] == ['cycle', 'start (s)', 'end (s)', 'amplitude (deg)', 'RMS error (deg)']
    assert len(rows) == len(f['cycles']) >= 3
    for r, c in zip(rows, f['cycles']):
        assert r[0] == str(c['index'])
        assert _close(r[3], c['amplitude_deg']) and _close(r[4], c['rmse_deg'])
        assert _close(r[5], c['nrmse'], 100.0) and r[7] == ('yes' if c['worse'] else 'no')
    worst = ', '.join(str(i) for i in f['time']['worst_cycles']) or 'none'
    assert f'worst first: {worst}.' in sec.text['Per cycle (in time)']

    bins = sec.tables['In amplitude'][1:]
    assert len(bins) == len(f['amplitude']['bins'])
    for r, b in zip(bins, f['amplitude']['bins']):
        assert _close(r[1], b['amplitude_lo_deg']) and _close(r[3], b['rmse_deg'])

    fr = f['frequency']
    head, *rows = sec.tables['Period vs amplitude']
    assert head[2:4] == ['measured period (s)', 'model period (s)']
    assert len(rows) == len(fr['period_measured_s']) >= 3
    for r, a, pm, pmod in zip(rows, fr['amplitude_deg'], fr['period_measured_s'],
                              fr['period_model_s']):
        assert _close(r[1], a) and _close(r[2], pm)
        assert r[3] == '—' if pmod is None else _close(r[3], pmod)

    pp = f['phase_plane']
    corr = {r[1]: r for r in sec.tables['In the phase plane'][1:] if len(r) == 3}
    assert len(corr) >= 5
    shown = [float(r[2]) for r in sec.tables['In the phase plane'][1:1 + len(pp['correlations'])]]
    assert shown == sorted(shown, key=lambda v: -abs(v))           # strongest first
    assert sorted(shown) == pytest.approx(sorted(round(v, 2) for v in
                                                 pp['correlations'].values()), abs=0.006)
    grid = sec.tables['In the phase plane'][1 + len(pp['correlations']):]
    nx = len(pp['phi_edges_deg']) - 1
    assert grid[0][0] == 'roll rate (deg/s) \\ roll (deg)' and len(grid) == nx + 1
    for j, r in enumerate(grid[1:]):                 # rate from the top bin down
        for i, cell in enumerate(r[1:]):
            v = pp['mean_moment'][i][nx - 1 - j]
            assert cell == '—' if v is None else _close(cell, v)

    aux = sec.tables['Against the other measured channels']
    assert aux[0][:3] == ['channel', 'largest r', 'at lag (s)']
    assert [r[0] for r in aux[1:]] == list(f['aux'])
    assert _close(aux[1][1], f['aux']['pitch']['r']) and _close(aux[1][2],
                                                                f['aux']['pitch']['lag_s'])

    w = f['whiteness']
    lag_row, acf_row = sec.tables['Whiteness of the residual']
    assert len(lag_row) == len(acf_row) == len(w['acf']) + 1
    assert all(_close(c, v) for c, v in zip(acf_row[1:], w['acf']))
    words = sec.text['Whiteness of the residual']
    assert f"Q = {w['q']:.0f} on {w['dof']} lags" in words
    assert ('is white' if w['white'] else 'is not white') in words


def test_diagnosis_failures_section_escapes(tmp_path: Path,
                                            diagnosed: tuple[Path, dict]) -> None:
    from amphib_rollid.report import write_diagnosis_report

    _, d = diagnosed
    f = dict(d['failures'])
    f['aux'] = {'<b>roll&pitch</b>': dict(next(iter(f['aux'].values())))}
    f['note'] = {'text': '<script>x</script>', 'values': [1.5, None]}
    t = np.arange(0.0, 2.0, 0.01)
    page = write_diagnosis_report(tmp_path, Trial(name='esc', t_s=t, phi=0.01 * np.cos(3 * t)),
                                  {'verdict': {}, 'candidates': [], 'failures': f})
    raw, sec = _section(page)
    assert sec.errors == [] and sec.stack == []
    assert '<script>' not in raw and '<b>roll' not in raw
    assert '&lt;b&gt;roll&amp;pitch&lt;/b&gt;' in raw
    assert sec.tables['Other'][1:] == [['note.text', '<script>x</script>'],
                                       ['note.values', '1.5, —']]
