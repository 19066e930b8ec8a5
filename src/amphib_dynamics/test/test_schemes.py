"""Schemes a-f of Table 1: natural periods and damping ordered as the geometry says."""

from __future__ import annotations

import math

import pytest

from amphib_dynamics.roll import RollModel, RollParams
from amphib_dynamics.schemes import SCHEMES, apply_scheme, get_scheme


def test_table1_distances() -> None:
    table = {'a': (1.5, 1.5), 'b': (0.9, 1.5), 'c': (0.4, 1.5), 'd': (0.9, 0.9),
             'e': (0.4, 0.9), 'f': (0.4, 0.4)}
    assert {k: (v.front_gap_m, v.rear_gap_m) for k, v in SCHEMES.items()} == table
    with pytest.raises(ValueError, match='valid schemes'):
        get_scheme('g')


def _lever_sq_sum(p: RollParams) -> float:
    """Independent: sum of the squared side-body levers (their water-plane moment)."""
    return sum((p.hull_beam_m / 2 + g + p.side_beam_m / 2) ** 2
               for g in (p.front_gap_m, p.rear_gap_m))


def test_periods_and_damping_ordered_by_geometry() -> None:
    rows = []
    for name in SCHEMES:
        p = apply_scheme(RollParams(), name)
        m = RollModel(p)
        rows.append((_lever_sq_sum(p), m.natural_period_s(), m.damping_ratio(),
                     m.hydrostatics.gm_m, m.inertia, m.mem_delay, name))
    rows.sort()                                    # by the independent lever measure
    # larger levers: larger restoring lever (GM) AND inertia, restoring wins -> shorter period
    for lo, hi in zip(rows, rows[1:]):
        assert hi[3] > lo[3] and hi[4] > lo[4]          # GM and I + A grow
        assert hi[1] < lo[1]                            # period falls
        assert hi[2] > lo[2]                            # damping ratio grows
        assert hi[5] > lo[5]                            # longer reflection delay
    # the order of the paper's schemes: a widest (shortest period) ... f narrowest
    assert [r[6] for r in rows] == ['f', 'e', 'd', 'c', 'b', 'a']
    periods = {r[6]: r[1] for r in rows}
    assert periods['b'] < periods['c']                  # sec. 4.3: b shorter period than c
    assert 1.0 < periods['a'] < periods['f'] < 4.0
    assert math.isfinite(periods['a'])
