"""Tests of amphib_rollid.report (HTML + PNG) and of the cycle analysis it plots (decay.py).

The cycle analysis is checked against closed forms of a linear damped oscillator; the
report against a fit of a truth decay written here.
"""

from __future__ import annotations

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


def test_schemes_plot(tmp_path: Path) -> None:
    from amphib_rollid.report import write_schemes_report

    rows = [{'scheme': s, 'k/Ix': k, 'd/Ix': 0.1, 'e/Ix': None, 'p/Ix': 1.0, 'N/Ix': 0.05,
             '(N/Ix)_lin': 0.06, 'eta': 0.05 / 0.06, 'period_s': 2 * math.pi / math.sqrt(k),
             'damping_ratio': 0.02, 'nrmse': 0.01, 'trial': s} for s, k in (('a', 9.0),
                                                                              ('b', 7.0))]
    page = write_schemes_report(tmp_path, rows)
    assert png_size(tmp_path / 'schemes.png') == (1200, 800)
    text = page.read_text()
    assert '<td class="l">a</td>' in text and '0.8333' in text and '—' in text
