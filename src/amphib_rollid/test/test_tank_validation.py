"""Identification of virtual tank tests of amphib_dynamics (dyn-roll's truth model and
MTi sensor model). The identifier sees only the recorded roll (MTi Euler roll, cut at the
release the test harness knows, offset = mean before the push); the truth is read from
the generator's side. Skipped when amphib_dynamics.tank is not installed.

Convention check: the comparison uses the damping ratio zeta = (N/Ix)/sqrt(k/Ix) and k/Ix,
which do not depend on how the generator names its linear damping coefficient."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amphib_rollid.model import RollDecayModel

tank = pytest.importorskip('amphib_dynamics.tank')
roll = pytest.importorskip('amphib_dynamics.roll')


def _record(effects: object, seed: int) -> tuple[np.ndarray, np.ndarray, dict, float]:
    cfg = tank.TankTestConfig(scheme='a', heel0_deg=5.0, duration_s=20.0, seed=seed,
                              effects=effects)
    rec = tank.run_tank_test(cfg)
    phi = np.radians(rec.euler_deg[:, 0])
    offset = float(np.mean(phi[rec.t_s < cfg.rest_s]))
    sel = rec.t_s >= rec.truth['t_release_s'] - 1e-9
    t = rec.t_s[sel] - rec.t_s[sel][0]
    return t, phi[sel] - offset, rec.truth, math.radians(cfg.noise.orient_noise_deg)


def test_tank_linear_truth_recovered_within_2_percent() -> None:
    t, y, truth, noise = _record(roll.RollEffects.linear(), seed=3)
    m = RollDecayModel('linear', optimizer='fast').fit(t, y)
    zeta = m.params_['N/Ix'] / math.sqrt(m.params_['k/Ix'])
    assert m.params_['k/Ix'] == pytest.approx(truth['k_ix'], rel=0.02)
    assert zeta == pytest.approx(truth['damping_ratio'], rel=0.02)
    assert m.natural_period_s() == pytest.approx(truth['natural_period_s'], rel=0.01)
    assert math.radians(m.metrics_.rmse_deg) <= 1.2 * noise


def test_tank_quadratic_damping_recovered_within_10_percent() -> None:
    t, y, truth, noise = _record(roll.RollEffects.linear(quadratic_damping_scale=1.0), 4)
    lib = 'linear_damping,quadratic_damping,linear_restoring'
    m = RollDecayModel(lib, optimizer='fast').fit(t, y)
    zeta = m.params_['N/Ix'] / math.sqrt(m.params_['k/Ix'])
    assert m.params_['k/Ix'] == pytest.approx(truth['k_ix'], rel=0.02)
    assert zeta == pytest.approx(truth['damping_ratio'], rel=0.02)
    assert m.params_['d/Ix'] == pytest.approx(truth['d_ix'], rel=0.10)
    assert math.radians(m.metrics_.rmse_deg) <= 1.2 * noise
    lin = RollDecayModel('linear', optimizer='fast').fit(t, y)
    assert m.metrics_.bic < lin.metrics_.bic

