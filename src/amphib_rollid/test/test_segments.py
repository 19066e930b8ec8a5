"""Tests of amphib_rollid.segments on a synthetic three-stage decay (paper Fig. 7-8):
rapid decay -> inverse increase of amplitude -> decay to 0, generated here by solve_ivp
with a piecewise-constant linear damping the identifier never sees."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from amphib_rollid.segments import cycle_extrema, identify_segments

K = 9.0
STAGES = ((0.0, 6.0, 0.15), (6.0, 12.0, -0.03), (12.0, 40.0, 0.05))


class _Trial:
    def __init__(self, t: np.ndarray, phi: np.ndarray) -> None:
        self.t_s, self.phi, self.aux = t, phi, {}


def three_stage(seed: int, noise_deg: float = 0.05) -> _Trial:
    t = np.arange(0.0, 30.0, 0.01)

    def n_of(tt: float) -> float:
        for a, b, n in STAGES:
            if a <= tt < b:
                return n
        return STAGES[-1][2]

    def rhs(tt: float, s: np.ndarray) -> list[float]:
        return [s[1], -2.0 * n_of(tt) * s[1] - K * s[0]]
    y = np.empty_like(t)
    x0 = [0.15, 0.0]
    for a, b, _ in STAGES:  # integrate stage by stage (the rhs jumps at the boundaries)
        sel = (t >= a) & (t < b)
        if not sel.any():
            continue
        sol = solve_ivp(rhs, (a, min(b, t[-1] + 0.01)), x0, t_eval=t[sel], rtol=1e-11,
                        atol=1e-13, method='DOP853', dense_output=True)
        y[sel] = sol.y[0]
        x0 = list(sol.sol(min(b, t[-1] + 0.01)))
    y += np.random.default_rng(seed).normal(0.0, math.radians(noise_deg), t.size)
    return _Trial(t, y)


def test_cycle_extrema_are_one_per_half_cycle() -> None:
    tr = three_stage(0)
    te, a = cycle_extrema(tr.t_s, tr.phi)
    half = math.pi / math.sqrt(K - 0.15 ** 2)
    assert np.median(np.diff(te)) == pytest.approx(half, rel=0.03)
    assert a[0] == pytest.approx(0.15, rel=0.02)  # the release itself
    assert a[1] == pytest.approx(0.15 * math.exp(-0.15 * half), rel=0.05)


@pytest.mark.parametrize('seed', [1, 2])
def test_three_stage_boundaries_and_eta(seed: int) -> None:
    tr = three_stage(seed)
    segs = identify_segments(tr)
    assert len(segs) == 3
    period = 2 * math.pi / math.sqrt(K)
    for seg, (a, _b, _n) in zip(segs[1:], STAGES[1:]):
        assert abs(seg.t_start_s - a) < 0.6 * period, (seg.t_start_s, a)
        assert 0.0 < seg.t_start_std_s < period
    # per-stage linear damping recovered; eta ordering as in the paper's Fig. 8
    for seg, (_a, _b, n) in zip(segs, STAGES):
        assert seg.n_over_ix == pytest.approx(n, abs=0.015)
    etas = [s.eta for s in segs]
    assert etas[0] > etas[2] > etas[1]
    assert segs[1].log_decrement < 0 < segs[0].log_decrement


def test_plain_decay_is_one_segment() -> None:
    t = np.arange(0.0, 30.0, 0.01)
    sol = solve_ivp(lambda tt, s: [s[1], -0.1 * s[1] - K * s[0]], (0, t[-1]), [0.15, 0],
                    t_eval=t, rtol=1e-11, atol=1e-13)
    y = sol.y[0] + np.random.default_rng(5).normal(0, math.radians(0.05), t.size)
    segs = identify_segments(_Trial(t, y))
    assert len(segs) == 1
    assert segs[0].eta == pytest.approx(1.0, rel=0.05)


def test_fixed_k_is_respected() -> None:
    tr = three_stage(3)
    assert len(identify_segments(tr, k=2)) == 2
    with pytest.raises(ValueError, match='k must be'):
        identify_segments(tr, k=0)


def test_printed_limits_carry_their_own_uncertainty() -> None:
    """The CLI's segment lines give each limit its own +-: a boundary shows the same value at
    the end of one stage and the start of the next (the start's used to follow the end)."""
    from amphib_rollid.summary import segment_dicts, segment_line

    segs = identify_segments(three_stage(1))
    lines = [segment_line(row) for row in segment_dicts(segs)]
    assert len(lines) == 3
    for ln, s in zip(lines, segs):
        assert f'{s.t_start_s:.2f} (± {s.t_start_std_s:.2f}) .. {s.t_end_s:.2f} ' \
               f'(± {s.t_end_std_s:.2f}) s' in ln, ln
    assert segs[0].t_end_std_s == segs[1].t_start_std_s > 0
