"""The radiation-memory candidate of diagnose.py reaches its global optimum.

Truth: dyn-roll's hidden-effect generator (``amphib_dynamics.hidden_effects``), written to
MCAP and read back through the loader; the diagnosing code sees only the record.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from amphib_rollid.diagnose import DiagnoseConfig, diagnose
from amphib_rollid.terms import RadiationMemory


def _generated(effect: str, seed: int, noise: float, tmp_path: Path):
    he = pytest.importorskip('amphib_dynamics.hidden_effects')
    from amphib_rollid.loaders import load_trial
    path = tmp_path / f'{effect}_{seed}_{noise}.mcap'
    he.make_trial(effect, strength_frac=0.03, noise_deg=noise, seed=seed, out_path=path)
    return load_trial(path), he.generate(effect, strength_frac=0.03, noise_deg=noise,
                                         seed=seed)[1]


def test_memory_kernel_is_passive():
    a_r = RadiationMemory().params[0]
    assert a_r.key == 'a_r' and a_r.lower == 0.0


@pytest.mark.slow
def test_memory_found_where_the_scan_start_kept_the_baseline_stiffness(tmp_path):
    """Seed 6: the kernel moves k/Ix by 2 % and N/Ix by 16 %; a start with the baseline's
    k and N led the refinement to a local optimum and cubic restoring was ranked first."""
    trial, spec = _generated('radiation_memory', 6, 0.02, tmp_path)
    d = diagnose(trial, 'linear', config=DiagnoseConfig(workers=1))
    best = d.candidates[0]
    assert best.effect == 'radiation_memory' and best.significant
    assert d.missing_effect == 'radiation_memory'
    c = spec.coefficients
    assert best.added_params['tau_r'] == pytest.approx(c['tau_r'], rel=0.15)
    assert best.added_params['omega_r'] == pytest.approx(c['omega_r'], rel=0.05)
    assert best.error_over_noise < 1.1


@pytest.mark.slow
def test_wave_is_not_taken_for_an_active_memory_kernel(tmp_path):
    """Seed 1, 0.1 deg: an unconstrained kernel (a_r < 0, tau_r ~ 9 s) mimics the wave."""
    trial, _ = _generated('wave_excitation', 1, 0.1, tmp_path)
    d = diagnose(trial, 'linear', config=DiagnoseConfig(workers=1))
    assert d.candidates[0].effect == 'wave_excitation'
    assert d.missing_effect == 'wave_excitation'


def test_wave_candidate_moves_the_damping_with_a_resonant_forcing():
    """Real record (KVLCC2, 30 s): a forcing at the roll frequency that decays along the
    record acts as a changing damping; its scan start must move the baseline's damping with
    it (without: the fit stays at A_w = 0 and the candidate scores dBIC +14)."""
    from amphib_rollid.loaders import load_trial  # noqa: PLC0415
    kvlcc2 = (Path(__file__).resolve().parents[4] / 'shared' / 'data' / 'kvlcc2-roll-decay'
              / 'model_test_21337.csv')
    trial = load_trial(kvlcc2).window(0.0, 30.0)
    d = diagnose(trial, 'linear', config=DiagnoseConfig(workers=1))
    wave = next(c for c in d.candidates if c.effect == 'wave_excitation')
    assert wave.significant and wave.delta_bic < -100.0, wave.delta_bic
    assert wave.error_fall > 0.7
    w0 = d.baseline.params_['k/Ix'] ** 0.5
    assert abs(wave.added_params['omega_w'] / w0 - 1.0) < 0.05      # at the roll frequency


@pytest.mark.slow
def test_geodesic_steps_converge_where_wave_and_delayed_memory_trade_off(monkeypatch):
    """Real record (KVLCC2, 30 s), linear model + wave excitation, delayed memory tried on
    top: the two effects are close in what they do to one decay, their coefficients lie in
    a long, curved valley, and plain Levenberg-Marquardt steps crawl along it (30 trial
    points end ~18 % above the optimum, which 300 reach). With the geodesic acceleration
    the same budget reaches it; the ladder's choice between effects rests on that."""
    import functools  # noqa: PLC0415

    from amphib_rollid import diagnose as dg  # noqa: PLC0415
    from amphib_rollid.fast import FastConfig  # noqa: PLC0415
    from amphib_rollid.ladder import _rebind  # noqa: PLC0415
    from amphib_rollid.loaders import load_trial  # noqa: PLC0415
    from amphib_rollid.terms import TermLibrary, terms_from_spec  # noqa: PLC0415
    kvlcc2 = (Path(__file__).resolve().parents[4] / 'shared' / 'data' / 'kvlcc2-roll-decay'
              / 'model_test_21337.csv')
    trial = load_trial(kvlcc2).window(0.0, 30.0)
    cfg = DiagnoseConfig(workers=1)
    _, rec, base = dg.fit_baseline(trial, 'linear')
    wave = dg.rank_candidates(rec, base.terms, base, 1e-4, cfg, ['wave_excitation'])[0].model
    rec = _rebind(rec, wave)
    lib = TermLibrary(wave.terms.terms + terms_from_spec('delayed_memory').terms[-1:])
    sse = {}
    for geo in (False, True):
        monkeypatch.setattr(dg, 'FastConfig', functools.partial(FastConfig, geodesic=geo))
        sse[geo] = dg.fit_added(lib, rec, wave.params_, wave.x0_, cfg).sse
    assert sse[True] < 0.9 * sse[False], sse
    # and it is the optimum: a polish with ten times the budget finds < 0.1 % more
    monkeypatch.setattr(dg, 'FastConfig', FastConfig)
    fm = dg.fit_added(lib, rec, wave.params_, wave.x0_, cfg)
    long = dg.fit_added(lib, rec, {}, (0.0, 0.0), cfg, nfev=300, theta0=fm.theta_)
    assert long.sse > 0.999 * sse[True], (long.sse, sse)


@pytest.mark.slow
@pytest.mark.parametrize('delay_s', [None, 0.0])
def test_the_tank_reflected_wave_and_its_transit_delay_are_identified(delay_s, tmp_path):
    """Virtual tank, scheme a, the paper's eq. 10 as the model under test. The tank's truth
    (dyn-roll's RollModel: side bodies leaving the water, their drag and radiation) has a
    reflected-wave memory kernel that starts after the transport delay 2 gap / c_g (1.95 s
    here, about one roll period). The diagnosis must name the delayed memory and recover
    the kernel from the record; with the delay set to 0, a memory without delay."""
    tank = pytest.importorskip('amphib_dynamics.tank')
    from amphib_dynamics.roll import RollEffects
    from amphib_rollid.loaders import load_trial
    cfg = tank.TankTestConfig(scheme='a', heel0_deg=5.0, seed=1,
                              effects=RollEffects(memory_delay_s=delay_s))
    rec = tank.run_tank_test(cfg)
    true = rec.truth['memory']
    assert (true['delay_s'] > 1.5) == (delay_s is None)
    path = tmp_path / 'tank_a.mcap'
    tank.write_mcap(rec, path)
    d = diagnose(load_trial(path), 'paper', config=DiagnoseConfig(workers=1))
    assert not d.unexplained, d.summary
    best = d.best
    assert best is not None and best.error_over_noise < 1.1, d.summary
    if delay_s is None:
        assert d.missing_effect == 'delayed_memory', d.summary
        p = best.added_params
        assert p['tau_d'] == pytest.approx(true['delay_s'], rel=0.05)
        assert p['a_r'] == pytest.approx(true['a_ix'], rel=0.1)
        assert p['omega_r'] == pytest.approx(true['omega_rps'], rel=0.05)
        assert f"tau_d = {p['tau_d']:.3g} s" in d.summary     # the delay, in words
    else:
        assert d.missing_effect in ('radiation_memory', 'delayed_memory'), d.summary
        assert best.added_params.get('tau_d', 0.0) < 0.1
