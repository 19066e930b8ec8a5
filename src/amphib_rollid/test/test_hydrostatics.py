"""Dimensional, ITTC nondimensional and Froude full-scale roll coefficients
(amphib_rollid.hydrostatics), checked on the KVLCC2 record against the ITTC audit's
numbers, each recomputed here from the parameter file's own values."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from amphib_rollid.errors import RollIdError
from amphib_rollid.hydrostatics import (
    RHO_SEA,
    Hydrostatics,
    dimensional,
    read_model_test_parameters,
)
from amphib_rollid.loaders import load_trial
from amphib_rollid.model import RollDecayModel

DATA = Path(__file__).resolve().parents[4] / 'shared' / 'data' / 'kvlcc2-roll-decay'
PARAMS = DATA / 'model_test_parameters.csv'


def _csv_row() -> dict[str, float]:
    with PARAMS.open(newline='') as fh:
        row = next(csv.DictReader(fh))
    return {k: float(row[k]) for k in ('gm', 'Volume', 'beam', 'KXX', 'scale_factor', 'rho',
                                       'g')}


def test_kvlcc2_dimensional_values_match_the_audit() -> None:
    """Audit (C6): C44 822 N m/rad, I44 + A44 134.3 kg m^2, dry 115.7, B44 4.48 N m s (eq. 9),
    B44_hat 0.0013, full scale (1:68) T 20.9 s, B44 7.9e8 N m s."""
    row = _csv_row()
    lam = row['scale_factor']
    hs, scale = read_model_test_parameters(PARAMS)
    assert scale == lam == 68.0
    # the file is full scale: the reader gives the model's
    vol, gm, beam, kxx = (row['Volume'] / lam ** 3, row['gm'] / lam, row['beam'] / lam,
                          row['KXX'] / lam)
    assert (hs.volume_m3, hs.gm_m, hs.beam_m, hs.kxx_m) == pytest.approx((vol, gm, beam, kxx),
                                                                         rel=1e-12)
    assert (hs.rho_kg_m3, hs.g_mps2) == (row['rho'], row['g'])
    trial = load_trial(DATA / 'model_test_21337.csv').window(0.0, 30.0)
    lin = RollDecayModel('linear', optimizer='fast').fit(trial)
    k_ix, n_ix = lin.params_['k/Ix'], lin.params_['N/Ix']
    mod, full = dimensional(hs, k_ix, 2.0 * n_ix, scale=lam)
    assert full is not None
    # independent arithmetic from the file's values
    rho, g = row['rho'], row['g']
    c44 = rho * g * vol * gm
    i_tot = c44 / k_ix
    i_dry = rho * vol * kxx ** 2
    b44 = 2.0 * n_ix * i_tot
    b_hat = b44 / (rho * vol * beam ** 2) * math.sqrt(beam / (2.0 * g))
    assert mod.c44_nm_per_rad == pytest.approx(c44, rel=1e-12)
    assert mod.inertia_total_kgm2 == pytest.approx(i_tot, rel=1e-12)
    assert mod.inertia_dry_kgm2 == pytest.approx(i_dry, rel=1e-12)
    assert mod.a44_over_ixx == pytest.approx(i_tot / i_dry - 1.0, rel=1e-12)
    assert mod.b44_nms == pytest.approx(b44, rel=1e-12)
    assert mod.b44_hat == pytest.approx(b_hat, rel=1e-12)
    assert full.natural_period_s == pytest.approx(2 * math.pi / math.sqrt(k_ix) * math.sqrt(lam),
                                                  rel=1e-12)
    assert full.b44_nms == pytest.approx(b44 * lam ** 4.5, rel=1e-12)
    assert full.c44_nm_per_rad == pytest.approx(c44 * lam ** 4, rel=1e-12)
    assert full.inertia_total_kgm2 == pytest.approx(i_tot * lam ** 5, rel=1e-12)
    assert full.inertia_dry_kgm2 == pytest.approx(i_dry * lam ** 5, rel=1e-12)
    assert full.b44_hat == pytest.approx(mod.b44_hat, rel=1e-12)
    assert full.zeta == pytest.approx(mod.zeta, rel=1e-12)
    # the audit's rounded numbers
    assert mod.c44_nm_per_rad == pytest.approx(822.0, abs=0.5)
    assert mod.inertia_total_kgm2 == pytest.approx(134.3, abs=0.05)
    assert mod.inertia_dry_kgm2 == pytest.approx(115.7, abs=0.05)
    assert mod.a44_over_ixx == pytest.approx(0.16, abs=0.005)
    assert mod.b44_nms == pytest.approx(4.48, abs=0.005)
    assert mod.b44_hat == pytest.approx(0.0013, abs=5e-5)
    assert full.natural_period_s == pytest.approx(20.9, abs=0.05)
    assert full.b44_nms == pytest.approx(7.9e8, rel=0.01)
    # the dry inertia would understate B44 (and C44) by 14 %
    assert 1.0 - i_dry / mod.inertia_total_kgm2 == pytest.approx(0.14, abs=0.005)
    # sea water at full scale: forces and inertias by the density ratio, rest unchanged
    _, sea = dimensional(hs, k_ix, 2.0 * n_ix, scale=lam, rho_full_kg_m3=RHO_SEA)
    assert sea is not None
    assert sea.b44_nms == pytest.approx(full.b44_nms * RHO_SEA / rho, rel=1e-12)
    assert sea.c44_nm_per_rad == pytest.approx(full.c44_nm_per_rad * RHO_SEA / rho, rel=1e-12)
    assert sea.natural_period_s == pytest.approx(full.natural_period_s, rel=1e-12)
    assert sea.b44_hat == pytest.approx(full.b44_hat, rel=1e-12)


def test_quadratic_damping_and_model_scale_only() -> None:
    hs = Hydrostatics(gm_m=0.1, volume_m3=0.5, beam_m=0.6)
    mod, full = dimensional(hs, 6.0, 0.03, b2_ix=0.12)
    assert full is None and mod.scale == 1.0
    assert (hs.rho_kg_m3, hs.g_mps2, hs.kxx_m) == (1000.0, 9.81, None)
    i_tot = 1000.0 * 9.81 * 0.5 * 0.1 / 6.0
    assert mod.b44_2_nms2 == pytest.approx(0.12 * i_tot, rel=1e-12)
    assert mod.inertia_dry_kgm2 is None and mod.a44_over_ixx is None
    _, f = dimensional(hs, 6.0, 0.03, b2_ix=0.12, scale=10.0)
    assert f is not None and f.b44_2_nms2 == pytest.approx(mod.b44_2_nms2 * 10.0 ** 5, rel=1e-12)
    d = mod.to_dict()
    assert d['b44_nms'] == mod.b44_nms and d['scale'] == 1.0


@pytest.mark.parametrize('kw, msg', [
    (dict(gm_m=0.0), 'gm_m = 0.0 outside its valid range > 0 .. 100 m'),
    (dict(gm_m=-0.1), 'gm_m'),
    (dict(gm_m=float('nan')), 'gm_m'),
    (dict(gm_m='tall'), "gm_m = 'tall' is not a number"),
    (dict(volume_m3=0.0), 'volume_m3'),
    (dict(beam_m=300.0), 'beam_m = 300.0 outside'),
    (dict(rho_kg_m3=800.0), 'rho_kg_m3 = 800.0 outside its valid range 950 .. 1100 kg/m'),
    (dict(g_mps2=10.5), 'g_mps2'),
    (dict(kxx_m=0.0), 'kxx_m = 0.0 outside'),
    (dict(kxx_m=2.0), 'beam 0.6 m'),
])
def test_bad_hydrostatics_give_one_line_errors(kw: dict, msg: str) -> None:
    args = dict(gm_m=0.1, volume_m3=0.5, beam_m=0.6)
    args.update(kw)
    with pytest.raises(RollIdError, match=msg.replace('.', r'\.').replace('(', r'\(')) as err:
        Hydrostatics(**args)
    assert '\n' not in str(err.value)


def test_bad_coefficients_and_scale() -> None:
    hs = Hydrostatics(gm_m=0.1, volume_m3=0.5, beam_m=0.6)
    for bad in (0.0, -1.0, float('inf')):
        with pytest.raises(RollIdError, match='k/Ix'):
            dimensional(hs, bad, 0.03)
    with pytest.raises(RollIdError, match='B1/I'):
        dimensional(hs, 6.0, float('nan'))
    with pytest.raises(RollIdError, match='B2/I'):
        dimensional(hs, 6.0, 0.03, b2_ix=float('inf'))
    with pytest.raises(RollIdError, match='scale = 0.5 outside'):
        dimensional(hs, 6.0, 0.03, scale=0.5)
    with pytest.raises(RollIdError, match='rho_full_kg_m3'):
        dimensional(hs, 6.0, 0.03, scale=10.0, rho_full_kg_m3=1200.0)


def test_parameter_file_errors(tmp_path: Path) -> None:
    with pytest.raises(RollIdError, match='cannot read'):
        read_model_test_parameters(tmp_path / 'none.csv')
    two = tmp_path / 'two.csv'
    text = PARAMS.read_text()
    head, row = text.splitlines()[:2]
    two.write_text(f'{head}\n{row}\n{row.replace("21337", "21338", 1)}\n')
    with pytest.raises(RollIdError, match='2 parameter rows match'):
        read_model_test_parameters(two)
    hs, lam = read_model_test_parameters(two, record_id='21338')
    assert lam == 68.0 and hs.gm_m == pytest.approx(5.73 / 68.0)
    with pytest.raises(RollIdError, match='0 parameter rows match'):
        read_model_test_parameters(two, record_id='1')
    cols = head.split(',')
    cells = next(csv.reader([row]))
    cells[cols.index('gm')] = ''
    no_gm = tmp_path / 'no_gm.csv'
    with no_gm.open('w', newline='') as fh:
        csv.writer(fh).writerows([cols, cells])
    with pytest.raises(RollIdError, match="column 'gm' missing or empty"):
        read_model_test_parameters(no_gm)
