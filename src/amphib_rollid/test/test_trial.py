"""Tests of amphib_rollid.trial.Trial (contract F) and the error type."""

from __future__ import annotations

import numpy as np
import pytest

from amphib_rollid.errors import RollIdError
from amphib_rollid.trial import Trial


def _trial(n: int = 101) -> Trial:
    t = np.linspace(0.0, 10.0, n)
    phi = 0.1 * np.exp(-0.1 * t) * np.cos(2.0 * t)
    return Trial(name='x', t_s=t, phi=phi, aux={'phi_dot': np.gradient(phi, t)},
                 t_release_s=24.9, offset_rad=0.01, meta={'format': 'csv'})


def test_trial_is_read_only_and_typed() -> None:
    tr = _trial()
    assert tr.t_s.dtype == np.float64 and tr.phi.dtype == np.float64
    with pytest.raises(ValueError):
        tr.phi[0] = 1.0
    with pytest.raises(TypeError):
        tr.meta['x'] = 'y'  # type: ignore[index]
    with pytest.raises(AttributeError):
        tr.name = 'y'  # type: ignore[misc]
    assert tr.n == 101 and tr.duration_s == pytest.approx(10.0)
    assert tr.dt_s == pytest.approx(0.1)


def test_window_keeps_time_base_and_aux() -> None:
    tr = _trial()
    w = tr.window(2.0, 5.0)
    assert w.t_s[0] == pytest.approx(2.0) and w.t_s[-1] == pytest.approx(5.0)
    assert w.n == 31
    np.testing.assert_array_equal(w.phi, tr.phi[20:51])
    np.testing.assert_array_equal(w.aux['phi_dot'], tr.aux['phi_dot'][20:51])
    assert w.t_release_s == 24.9 and w.offset_rad == 0.01
    assert w.meta['format'] == 'csv' and 'window' in w.meta


@pytest.mark.parametrize('t0,t1', [(5.0, 2.0), (20.0, 30.0), (1.0, 1.1)])
def test_bad_window_is_one_line_error(t0: float, t1: float) -> None:
    with pytest.raises(RollIdError) as err:
        _trial().window(t0, t1)
    assert '\n' not in str(err.value)


def test_invalid_trials_rejected() -> None:
    t = np.linspace(0, 1, 10)
    with pytest.raises(RollIdError, match='strictly increasing'):
        Trial(name='a', t_s=t[::-1], phi=np.zeros(10))
    with pytest.raises(RollIdError, match='finite'):
        Trial(name='a', t_s=t, phi=np.r_[np.zeros(9), np.nan])
    with pytest.raises(RollIdError, match='samples'):
        Trial(name='a', t_s=t, phi=np.zeros(9))
    with pytest.raises(RollIdError, match='aux'):
        Trial(name='a', t_s=t, phi=np.zeros(10), aux={'pitch': np.zeros(3)})


def test_error_message_is_one_line() -> None:
    assert str(RollIdError('a\nb')) == 'a b'
