"""Classical extinction analysis (amphib_rollid.decay.extinction_fit, cycle_table).

Truths: closed-form linear decays, and decays integrated here by scipy's solve_ivp (never
rollid's RK4); the real KVLCC2 record against an independent hand analysis written in this
file (the ITTC audit's method: scipy peaks, a parabola through +-15 samples, offset = mean
before the push), which reproduces the audit's numbers.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import find_peaks

from amphib_rollid.decay import band_for, cycle_table, cycles, extinction_fit, noise_sigma
from amphib_rollid.errors import RollIdError
from amphib_rollid.loaders import load_trial

DATA = Path(__file__).resolve().parents[4] / 'shared' / 'data' / 'kvlcc2-roll-decay'
KVLCC2 = DATA / 'model_test_21337.csv'
T = np.arange(0.0, 40.0, 0.01)


def _linear_decay(t: np.ndarray, zeta: float, omega0: float, amp: float) -> np.ndarray:
    """Exact free decay of phi'' + 2 zeta omega0 phi' + omega0^2 phi = 0 released at rest."""
    wd = omega0 * math.sqrt(1.0 - zeta * zeta)
    s = zeta * omega0
    return amp * np.exp(-s * t) * (np.cos(wd * t) + s / wd * np.sin(wd * t))


def _nonlinear_decay(t: np.ndarray, b1: float, b2: float, omega0: float, amp: float
                     ) -> np.ndarray:
    def rhs(_: float, z: np.ndarray) -> list[float]:
        return [z[1], -b1 * z[1] - b2 * abs(z[1]) * z[1] - omega0 ** 2 * z[0]]
    sol = solve_ivp(rhs, (t[0], t[-1]), [amp, 0.0], t_eval=t, method='DOP853', rtol=1e-11,
                    atol=1e-13)
    return np.asarray(sol.y[0])


def test_linear_decay_matches_the_closed_form_decrement() -> None:
    """Per half cycle the amplitude ratio is r = exp(-pi zeta / sqrt(1 - zeta^2)), so
    dphi / phi_m = 2 (1 - r) / (1 + r) exactly; B1/I = 2 omega a / pi is 2 zeta omega0 to
    O(zeta^2); the half-cycle zeta and the period of the table are exact."""
    zeta, w0 = 0.02, 2.5
    x = _linear_decay(T, zeta, w0, 0.15)
    c = cycles(T, x, band_for(x), refine=True)
    f = extinction_fit(c, quadratic=False)
    r = math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta ** 2))
    # the parabola vertices share a relative bias of -8e-5 (+-1e-5), which cancels
    assert f.a == pytest.approx(2.0 * (1.0 - r) / (1.0 + r), rel=3e-4)
    assert f.b == 0.0 and not f.quadratic
    wd = w0 * math.sqrt(1.0 - zeta ** 2)
    assert f.period_s == pytest.approx(2.0 * math.pi / wd, rel=1e-5)
    assert f.b1_ix == pytest.approx(2.0 * zeta * w0, rel=1e-3)
    assert f.n_ix == pytest.approx(zeta * w0, rel=1e-3)           # rollid's N/Ix
    assert f.zeta_linear == pytest.approx(zeta, rel=1e-3)
    assert f.b1_ix_ci[0] < f.b1_ix < f.b1_ix_ci[1]
    rows = cycle_table(c)
    assert len(rows) == c.amp.size - 1 == f.n
    for row in rows:
        assert row.zeta == pytest.approx(zeta, rel=5e-4)
        assert row.decrement_rad == pytest.approx(row.amp_start_rad - row.amp_end_rad)
        assert row.t_start_s < row.t_s < row.t_end_s
    periods = [row.period_s for row in rows]
    assert math.isnan(periods[0]) and math.isnan(periods[-1])
    np.testing.assert_allclose(periods[1:-1], 2.0 * math.pi / wd, rtol=1e-5)
    # the quadratic fit of a linear decay finds b ~ 0
    fq = extinction_fit(c)
    assert abs(fq.b2_ix) < 1e-3 and fq.b1_ix == pytest.approx(f.b1_ix, rel=1e-3)


def test_quadratic_damping_by_the_energy_balance() -> None:
    """dphi = a phi_m + b phi_m^2 with B1/I = 2 omega a / pi and B2/I = 3 b / 4 (a factor
    1 instead of 3/4 would be 33 % off)."""
    b1, b2, w0 = 0.02, 0.15, 2.5
    x = _nonlinear_decay(T, b1, b2, w0, 0.17)
    f = extinction_fit(cycles(T, x, band_for(x), refine=True))
    assert f.b2_ix == pytest.approx(b2, rel=0.02)
    assert f.b1_ix == pytest.approx(b1, rel=0.05)
    assert f.amp_max_rad < 0.17 and f.amp_min_rad > 0.0
    # zeta_eq at an amplitude: the standard equivalent linearisation of the same damping
    a = 0.1
    assert f.zeta_eq(a) == pytest.approx(
        (f.b1_ix + 8.0 / (3.0 * math.pi) * f.omega_rps * a * f.b2_ix) / (2.0 * f.omega_rps))
    d = f.to_dict()
    assert d['b2_ix'] == f.b2_ix and d['n_ix'] == f.n_ix and isinstance(d['b2_ix_ci'], list)


def test_refined_extrema_average_the_quantisation() -> None:
    """A record quantised in 0.005 deg steps with 0.003 deg noise (KVLCC2's): the parabola
    vertices scatter less than the largest samples."""
    x = _nonlinear_decay(T, 0.02, 0.15, 2.5, 0.17)
    step = math.radians(0.005)
    xq = np.round((x + np.random.default_rng(3).normal(0.0, math.radians(0.003), x.size))
                  / step) * step
    raw = extinction_fit(cycles(T, xq, band_for(xq)))
    ref = extinction_fit(cycles(T, xq, band_for(xq), refine=True))
    assert ref.rms_rad < 0.7 * raw.rms_rad
    assert ref.b2_ix == pytest.approx(0.15, rel=0.1)
    assert ref.b2_ix_ci[0] < 0.15 < ref.b2_ix_ci[1]
    assert ref.b1_ix_ci[0] < 0.02 < ref.b1_ix_ci[1]


def _hand_extinction(t_max_s: float | None) -> tuple[float, float, float]:
    """The audit's hand analysis (/tmp/audit13/hand.py) of the raw CSV: offset = mean before
    20 s, extrema by a parabola through +-15 samples of scipy's peaks from 24.85 s on,
    half-cycle decrements, OLS; period from zero crossings (spurious ones < 1 s apart
    dropped; only in the 30 s window: the loop misses crossings through an exact 0 of the
    quantised record later on). Returns (B2/I, its standard error, mean period)."""
    d = np.genfromtxt(KVLCC2, delimiter=',', names=True)
    t, phi = d['time'], np.degrees(d['phi'])
    phi = phi - np.mean(phi[t < 20.0])
    m = t >= 24.5
    tt, ph = t[m], phi[m]
    pk = []
    for s in (1.0, -1.0):
        idx, _ = find_peaks(s * ph, distance=80, prominence=0.5)
        for i in idx:
            j = slice(i - 15, i + 16)
            cc = np.polyfit(tt[j] - tt[i], ph[j], 2)
            tp = -cc[1] / (2.0 * cc[0])
            pk.append((tt[i] + tp, np.polyval(cc, tp)))
    arr = np.array(sorted(pk))
    arr = arr[arr[:, 0] >= 24.85]
    amp, tp = np.abs(arr[:, 1]), arr[:, 0]
    da, am = amp[:-1] - amp[1:], 0.5 * (amp[:-1] + amp[1:])
    sel = (tp[1:] - tp[0]) <= t_max_s if t_max_s is not None else np.ones(da.size, bool)
    a = np.vstack([am[sel], am[sel] ** 2]).T
    coef = np.linalg.lstsq(a, da[sel], rcond=None)[0]
    r = da[sel] - a @ coef
    cov = r @ r / (r.size - 2) * np.linalg.inv(a.T @ a)
    zc = [tt[k] - ph[k] * (tt[k + 1] - tt[k]) / (ph[k + 1] - ph[k])
          for k in range(ph.size - 1) if ph[k] * ph[k + 1] < 0 and tt[k] > 24.9]
    zc_a = np.array(zc)
    zc_a = zc_a[np.r_[True, np.diff(zc_a) > 1.0]]
    per = zc_a[2:] - zc_a[:-2]
    if t_max_s is not None:
        per = per[zc_a[2:] < 24.92 + t_max_s]
    deg = 180.0 / math.pi
    return 0.75 * coef[1] * deg, 0.75 * math.sqrt(cov[1, 1]) * deg, float(np.mean(per))


@pytest.mark.parametrize('window_s, audit_b2, audit_pm', [(30.0, 0.161, 0.044),
                                                          (None, 0.125, 0.018)])
def test_kvlcc2_extinction_agrees_with_the_hand_analysis(window_s: float | None,
                                                         audit_b2: float,
                                                         audit_pm: float) -> None:
    """rollid's extinction fit of the loaded record (release at the first extremum, the
    loader's offset) against the hand analysis. The audit's B2/I 0.161 +- 0.044 1/rad (30 s)
    and 0.125 +- 0.018 (full record; +- = 1.96 se) and period 2.5397 s are reproduced by
    the hand function; rollid agrees with it within 0.05 se (rollid: 0.1609 +- 0.0436 and
    0.1249 +- 0.0179). The first extremum differs by its parabola: rollid's window starts
    at the release (an even parabola through the samples after it), the hand's runs
    through the hold before it."""
    hand_b2, hand_se, hand_t = _hand_extinction(window_s)
    assert hand_b2 == pytest.approx(audit_b2, abs=0.0015)
    assert 1.96 * hand_se == pytest.approx(audit_pm, abs=0.0015)
    trial = load_trial(KVLCC2)
    if window_s is not None:
        trial = trial.window(0.0, window_s)
    x = np.asarray(trial.phi)
    c = cycles(trial.t_s, x, band_for(x), refine=True)
    f = extinction_fit(c)
    assert f.n == (23 if window_s is not None else 52)
    assert abs(f.b2_ix - hand_b2) < 0.05 * hand_se
    assert f.b2_ix_se == pytest.approx(hand_se, rel=0.03)
    if window_s is not None:
        assert f.period_s == pytest.approx(hand_t, abs=5e-4)
        assert hand_t == pytest.approx(2.5397, abs=1e-4)
        # B1 slightly negative and B1, B2 nearly collinear (audit: corr -0.99)
        assert f.b1_ix < 0.0 and f.corr_ab < -0.98
        assert f.b1_ix_ci[0] < 0.0 < f.b1_ix_ci[1]
    rows = cycle_table(c)
    assert len(rows) == f.n
    assert rows[0].t_start_s == 0.0 and rows[0].amp_start_rad == pytest.approx(
        math.radians(9.57), abs=math.radians(0.01))


def test_band_and_bad_input() -> None:
    x = _linear_decay(T, 0.05, 2.5, 0.1) + np.random.default_rng(1).normal(0, 1e-4, T.size)
    assert band_for(x) == max(3.0 * noise_sigma(x), 0.02 * float(np.max(np.abs(x))))
    short = cycles(T[:300], x[:300], band_for(x))             # 3 s: 2 extrema
    with pytest.raises(RollIdError, match='at least 3 needed'):
        extinction_fit(short)
    c = cycles(T, x, band_for(x))
    for bad in (0.0, -1.0, float('nan')):
        with pytest.raises(RollIdError, match='omega_rps'):
            extinction_fit(c, omega_rps=bad)
    with pytest.raises(RollIdError, match='level'):
        extinction_fit(c, level=0.0)
    assert extinction_fit(c, omega_rps=2.5).omega_rps == 2.5
