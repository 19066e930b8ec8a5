"""Hidden-effect generator: linear truth, calibrated effect share, nothing in the metadata."""

from __future__ import annotations

import math
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest

from amphib_dynamics.hidden_effects import EFFECTS, OUTSIDE, generate, make_trial

LINEAR_KEYS = ('linear_restoring', 'linear_damping')
#: the truth breakdown's name of an effect's moment, where it differs
MOMENT = {'delayed_memory': 'radiation_memory'}


def _share(rec, key: str) -> float:
    """Independent recomputation from the truth breakdown (RMS after release)."""
    post = rec.t_s >= rec.truth['t_release_s']
    m = rec.truth['moments_nm']
    total = np.sum([v[post] for v in m.values()], axis=0)
    return float(np.sqrt(np.mean(m[key][post] ** 2)) / np.sqrt(np.mean(total ** 2)))


@pytest.mark.parametrize('effect', EFFECTS + OUTSIDE)
def test_effect_carries_the_requested_share_and_nothing_else(effect: str) -> None:
    for seed in (0, 7):
        rec, spec = generate(effect, strength_frac=0.03, noise_deg=0.02, seed=seed)
        share = _share(rec, MOMENT.get(effect, effect))
        assert share >= 0.03
        # every effect's share is measured the same way (plain RMS share), the second mode's
        # included; it is calibrated, not just "large"
        assert share < 0.05
        assert spec.share == pytest.approx(share, rel=1e-9)
        for key, v in rec.truth['moments_nm'].items():
            if key not in LINEAR_KEYS + (MOMENT.get(effect, effect),):
                assert np.max(np.abs(v)) == 0.0, (effect, key)


def test_roll_damping_at_a_frequency_is_the_cosine_transform_of_the_kernel() -> None:
    from amphib_dynamics.roll import RollEffects, RollModel, RollParams
    eff = RollEffects(memory_a_ix=0.4, memory_tau_s=1.6, memory_omega_rps=3.1,
                      memory_delay_s=1.4)
    m = RollModel(RollParams(), eff, linear_damping_ix=0.25)
    s = np.linspace(0.0, 60.0, 600001)           # time after the delay
    kern = 0.4 * np.exp(-s / 1.6) * np.cos(3.1 * s)
    for w in (0.0, 1.3, 2.7, 3.1, 7.0):
        brute = 0.25 + float(np.trapezoid(kern * np.cos(w * (s + 1.4)), s))
        assert float(m.damping_at_ix(np.array([w]))[0]) == pytest.approx(brute, abs=1e-6)


def test_memory_truth_stays_passive_or_the_generator_says_why() -> None:
    # a delayed reflection can take damping away near the roll frequency; the generator
    # never makes a hull that would roll up by itself
    from amphib_dynamics.roll import RollModel
    with pytest.raises(ValueError, match=r'negative at .* an active hull .* at most '
                                         r'(\d+\.\d) %') as err:
        generate('delayed_memory', strength_frac=0.10, noise_deg=0.0, seed=4)
    limit = float(str(err.value).rsplit('at most ', 1)[1].split(' %')[0]) / 100.0
    assert 0.03 < limit < 0.10
    rec, spec = generate('delayed_memory', strength_frac=0.97 * limit, noise_deg=0.0, seed=4)
    # the accepted truth: damping >= 0 at every frequency, and the decay decays
    eff = rec.truth['effects']
    model = RollModel(rec.truth['roll_params'], eff, linear_damping_ix=spec.c_ix)
    assert float(np.min(model.damping_at_ix(np.linspace(0.0, 40.0, 40001)))) >= 0.0
    post = rec.t_s >= rec.truth['t_release_s']
    phi = rec.phi_rad[post]
    third = phi.size // 3
    assert np.max(np.abs(phi[-third:])) < np.max(np.abs(phi[:third]))


@pytest.mark.parametrize('seed', [0, 4])
def test_delayed_memory_truth_returns_after_its_transit_delay(seed: int) -> None:
    # the reflected wave of the tank truth: the memory moment is the undelayed kernel's
    # response taken tau_d earlier (0.3-1 roll periods); radiation_memory has no delay
    rec, spec = generate('delayed_memory', noise_deg=0.0, seed=seed)
    t0 = 2.0 * math.pi / math.sqrt(spec.k_ix)
    tau_d = spec.coefficients['tau_d']
    assert rec.truth['memory']['delay_s'] == pytest.approx(tau_d)
    assert 0.3 * t0 <= tau_d <= 1.0 * t0 * 1.3      # omega0 of the truth vs sqrt(k/I)
    rec0, spec0 = generate('radiation_memory', noise_deg=0.0, seed=seed)
    assert rec0.truth['memory']['delay_s'] == 0.0
    # the moment starts only tau_d after the motion does (nothing moves before the push)
    m = rec.truth['moments_nm']['radiation_memory']
    moving = np.flatnonzero(np.abs(rec.phi_dot_rps) > 1e-9)
    first = rec.t_s[np.flatnonzero(np.abs(m) > 1e-12)[0]]
    assert first >= rec.t_s[moving[0]] + tau_d - 0.02


@pytest.mark.parametrize('seed', [0, 1, 3])
def test_second_mode_reaches_a_15_percent_share(seed: int) -> None:
    # the inertially coupled mode (pivot above the roll axis) can carry a large share; the
    # former damping-only coupling saturated near 8 % and failed to generate this
    rec, spec = generate('second_mode', strength_frac=0.15, noise_deg=0.02, seed=seed)
    share = _share(rec, 'second_mode')
    assert 0.15 <= share < 0.2
    assert spec.coefficients['second_mode_kappa'] > 0.0
    assert 0.0 < spec.share_orthogonal <= share


def test_stronger_request_gives_stronger_effect() -> None:
    rec, _ = generate('cubic_damping', strength_frac=0.1, seed=3)
    assert _share(rec, 'cubic_damping') >= 0.1


def test_baseline_is_exactly_the_linear_decay() -> None:
    rec, spec = generate(None, noise_deg=0.02, seed=5)
    t0 = rec.truth['t_release_s']
    post = rec.t_s >= t0 - 1e-9
    t = rec.t_s[post] - t0
    w0 = math.sqrt(spec.k_ix)
    zeta = spec.c_ix / (2.0 * w0)
    wd = w0 * math.sqrt(1.0 - zeta ** 2)
    phi0 = rec.phi_rad[post][0]
    assert abs(math.degrees(phi0)) == pytest.approx(spec.heel0_deg, abs=1e-9)
    exact = phi0 * np.exp(-zeta * w0 * t) * (np.cos(wd * t) + zeta * w0 / wd * np.sin(wd * t))
    assert np.max(np.abs(rec.phi_rad[post] - exact)) < 1e-8
    for key, v in rec.truth['moments_nm'].items():
        if key not in LINEAR_KEYS:
            assert np.max(np.abs(v)) == 0.0, key
    # the measured roll scatters around the truth with the requested noise
    assert float(np.std(rec.euler_deg[:, 0] - np.degrees(rec.phi_rad))) == pytest.approx(
        0.02, rel=0.1)


def test_roll_offset_moves_the_rest_heel_away_from_the_pre_push_rest() -> None:
    rec, spec = generate('roll_offset', seed=2, duration_s=40.0)
    pre = rec.t_s < 0.9
    tail = rec.t_s > rec.t_s[-1] - 5.0
    shift = float(np.mean(rec.phi_rad[tail]) - np.mean(rec.phi_rad[pre]))
    assert shift == pytest.approx(spec.coefficients['m0/Ix'] / spec.k_ix, rel=0.05)


def test_seeds_vary_the_trial_and_repeat_bit_for_bit() -> None:
    specs = [generate(None, seed=s)[1] for s in range(6)]
    assert len({round(s.heel0_deg, 6) for s in specs}) == 6
    assert len({s.side for s in specs}) == 2
    assert len({round(s.k_ix, 6) for s in specs}) > 1 and len({s.c_ix for s in specs}) == 6
    assert all(3.0 <= s.heel0_deg <= 7.0 for s in specs)
    a, _ = generate('coupling', seed=11, noise_deg=0.1)
    b, _ = generate('coupling', seed=11, noise_deg=0.1)
    np.testing.assert_array_equal(a.imu_quat_xyzw, b.imu_quat_xyzw)


def _meta_and_topics(path: Path) -> tuple[dict, set[str]]:
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.topic for c in summary.channels.values()}
    return meta, topics


def test_make_trial_writes_mcap_whose_metadata_hides_the_effect(tmp_path: Path) -> None:
    metas = []
    for effect in (None, 'coulomb_friction', 'radiation_memory', 'second_mode'):
        path = make_trial(effect, strength_frac=0.03, noise_deg=0.1, seed=4,
                          out_path=tmp_path / f'{effect}.mcap')
        assert path.exists()
        meta, topics = _meta_and_topics(path)
        assert topics == {'/imu/data', '/filter/euler'}
        text = repr(meta).lower()
        for name in EFFECTS + OUTSIDE + ('linear', 'effect', 'friction', 'memory'):
            assert name not in text, name
        metas.append(meta)
    assert all(m == metas[0] for m in metas)          # identical: nothing to read


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match='effect'):
        generate('bilge_keel')
    with pytest.raises(ValueError, match='strength_frac'):
        generate('cubic_damping', strength_frac=0.9)
    with pytest.raises(ValueError, match='noise_deg'):
        generate(None, noise_deg=-1.0)
