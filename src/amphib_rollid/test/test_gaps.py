"""Records with lost samples (gaps): the free run goes through them, and the diagnosis
sees the same physics as on the complete record.

Truth: the hidden-effect generator (``amphib_dynamics.hidden_effects``), written to MCAP
and read back; the gaps are cut out of the loaded trial afterwards, as a recorder that lost
messages would have left them.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from amphib_rollid import terms as T
from amphib_rollid.cli import main as rollid
from amphib_rollid.diagnose import DiagnoseConfig, diagnose
from amphib_rollid.fast import near_gap, sg_window
from amphib_rollid.loaders import load_trial
from amphib_rollid.simulate import Problem, estimate_scales
from amphib_rollid.trial import GAP_FACTOR, Trial, describe_gaps, fill_gaps

DT = 0.01


def _cut(n: int, seed: int = 1) -> np.ndarray:
    """Kept samples: one 1.5 s gap at 5 s, 5 % of the rest lost one by one."""
    keep = np.ones(n, dtype=bool)
    keep[500:650] = False
    rng = np.random.default_rng(seed)
    keep[rng.choice(np.arange(1, n - 1), n // 20, replace=False)] = False
    return keep


def test_fill_gaps_puts_the_lost_instants_back_and_leaves_a_complete_record_alone() -> None:
    t = np.arange(2000) * DT
    keep = _cut(t.size)
    grid, take = fill_gaps(t[keep])
    assert take is not None
    np.testing.assert_array_equal(grid[take], t[keep])
    # the lost instants come back (a gap of k intervals is split into k steps)
    np.testing.assert_allclose(grid, t, atol=1e-12)
    assert np.max(np.diff(grid)) <= GAP_FACTOR * DT
    # an interval a little above the factor that is not a multiple of dt: steps below it
    odd = np.r_[np.arange(10) * DT, 0.09 + 0.017 + np.arange(10) * DT]
    g2, t2 = fill_gaps(odd)
    assert t2 is not None and np.max(np.diff(g2)) <= GAP_FACTOR * np.median(np.diff(odd))
    # no gap (jitter only): the samples themselves, nothing to take
    jit = t + np.random.default_rng(0).uniform(-1e-3, 1e-3, t.size)
    g3, t3 = fill_gaps(jit)
    assert t3 is None and g3 is not None and np.array_equal(g3, jit)
    assert describe_gaps(jit) == ''
    words = describe_gaps(t[keep])
    assert words.startswith(f'{int(np.sum(np.diff(take) > 1))} (samples missing: '
                            f'{int(np.sum(~keep))};')
    assert 'longest 1.510 s after t = 4.990 s' in words


@pytest.mark.parametrize('spec', ['linear', 'paper', 'linear,radiation_memory',
                                  'linear,delayed_memory,roll_offset'])
def test_free_run_through_gaps_equals_the_run_on_the_complete_grid(spec: str) -> None:
    t = np.arange(2000) * DT
    y = math.radians(5.0) * np.exp(-0.1 * t) * np.cos(2.8 * t)
    keep = _cut(t.size)
    lib = T.terms_from_spec(spec)
    scales = estimate_scales(t, y)
    full = Problem(lib, t, y, {}, 2, scales)
    cut = Problem(lib, t[keep], y[keep], {}, 2, scales)
    th = full.start()
    values = {'N/Ix': 0.08, 'k/Ix': 7.8, 'd/Ix': 0.6, 'p/Ix': 3.0, 'q/Ix': 20.0,
              'a_r': 0.4, 'tau_r': 0.8, 'omega_r': 2.5, 'tau_d': 0.6, 'b': 0.001}
    for i, key in enumerate(lib.keys):
        if key in values:
            th[i] = values[key]
    th[lib.n_params] = y[0]
    y_full, v_full = full.simulate(th)
    y_cut, v_cut = cut.simulate(th)
    assert cut.n == int(np.sum(keep))
    np.testing.assert_allclose(y_cut, y_full[keep], rtol=0, atol=1e-10)
    np.testing.assert_allclose(v_cut, v_full[keep], rtol=0, atol=1e-9)
    # the batch paths (a few columns: scalar or affine; many: the NumPy loop) and the
    # Jacobian on the samples too
    for rows in (3, 20):
        ths = np.repeat(th[None, :], rows, axis=0) * (1.0 + 0.01 * np.arange(rows))[:, None]
        yb_full, _ = full.simulate_batch(ths)
        yb_cut, _ = cut.simulate_batch(ths)
        np.testing.assert_allclose(yb_cut, yb_full[keep], rtol=0, atol=1e-9)
    if full.tangent_available():
        j_full = full.jacobian_tangent(th)
        j_cut = cut.jacobian_tangent(th)
        scale = np.max(np.abs(j_full), axis=0)
        np.testing.assert_allclose(j_cut / scale, j_full[keep] / scale, rtol=0, atol=1e-7)


def test_near_gap_marks_the_samples_whose_filter_window_reaches_into_a_gap() -> None:
    t = np.arange(2000) * DT
    keep = np.ones(t.size, dtype=bool)
    keep[500:650] = False
    omega = 2.8
    bad = near_gap(t[keep], omega)
    half = sg_window(DT, omega, t.size) // 2
    tk = t[keep]
    # the lost instants are 5.00 .. 6.49 s; a window reaches them from half of it away
    expect = (tk >= 5.0 - half * DT - 1e-9) & (tk <= 6.49 + half * DT + 1e-9)
    np.testing.assert_array_equal(bad, expect)
    assert not near_gap(t, omega).any()


def _generated(effect: str, tmp_path: Path) -> Trial:
    he = pytest.importorskip('amphib_dynamics.hidden_effects')
    path = tmp_path / f'{effect}.mcap'
    he.make_trial(effect, strength_frac=0.10, noise_deg=0.02, seed=3, out_path=path)
    return load_trial(path)


def test_diagnosis_through_lost_samples_names_the_hidden_effect_of_the_complete_record(
        tmp_path: Path) -> None:
    tr = _generated('quadratic_damping', tmp_path)
    keep = np.ones(tr.n, dtype=bool)
    keep[800:900] = False        # 1 s lost at 8 s (before the fix: wave excitation, 85 s)
    gapped = Trial(name='gapped', t_s=tr.t_s[keep], phi=tr.phi[keep],
                   aux={k: v[keep] for k, v in tr.aux.items()}, t_release_s=tr.t_release_s,
                   offset_rad=tr.offset_rad, meta=tr.meta)
    cfg = DiagnoseConfig(workers=1)
    ref = diagnose(tr, 'linear', config=cfg)
    d = diagnose(gapped, 'linear', config=cfg)
    assert ref.missing_effect == 'quadratic_damping'
    assert d.missing_effect == 'quadratic_damping' and not d.unexplained, d.summary
    best, best_ref = d.candidates[0], ref.candidates[0]
    assert best.effect == best_ref.effect == 'quadratic_damping'
    # the same eddy damping from the 95 % of the samples that are left
    assert best.added_params['d/Ix'] == pytest.approx(best_ref.added_params['d/Ix'], rel=0.05)
    assert best.error_over_noise <= 1.2


def test_loaded_record_with_a_gap_says_so(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    t = np.arange(2000) * DT
    phi = 5.0 * np.exp(-0.1 * t) * np.cos(2.8 * t)
    keep = np.ones(t.size, dtype=bool)
    keep[800:900] = False
    path = tmp_path / 'gap.csv'
    path.write_text('time_s,roll_deg\n' + ''.join(
        f'{a:.4f},{b:.6f}\n' for a, b in zip(t[keep], phi[keep])))
    trial = load_trial(path)
    assert 'samples missing: 100;' in trial.meta['gaps']
    assert rollid(['fit', str(path), '--model', 'linear']) == 0
    out = capsys.readouterr().out
    assert 'gaps      1 (samples missing: 100; longest 1.010 s' in out
    full = tmp_path / 'full.csv'
    full.write_text('time_s,roll_deg\n' + ''.join(
        f'{a:.4f},{b:.6f}\n' for a, b in zip(t, phi)))
    assert 'gaps' not in load_trial(full).meta


def test_a_record_that_lost_more_than_it_kept_is_refused_in_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    t = np.arange(2000) * DT
    phi = 5.0 * np.exp(-0.1 * t) * np.cos(2.8 * t)
    keep = np.ones(t.size, dtype=bool)
    keep[300:1500] = False                 # 12 s lost of 20
    path = tmp_path / 'lossy.csv'
    path.write_text('time_s,roll_deg\n' + ''.join(
        f'{a:.4f},{b:.6f}\n' for a, b in zip(t[keep], phi[keep])))
    assert rollid(['fit', str(path), '--model', 'linear']) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'lost in gaps' in err and '--start/--end' in err
