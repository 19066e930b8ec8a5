"""Dimensional, nondimensional and full-scale roll coefficients from identified ones.

rollid identifies coefficients per unit *total* roll inertia ``I = I44 + A44`` (dry inertia
plus added inertia): ``k/Ix`` (1/s^2), ``N/Ix`` (1/s, eq. 9 writes ``2 N phi_dot``, so the
ITTC ``B1/I = 2 N/Ix``), ``d/Ix`` (= ``B2/I``, 1/rad). With the hull's hydrostatics they
become dimensional (ITTC 7.5-02-07-04.5; Himeno 1981):

- restoring ``C44 = rho g Vol GM`` (N m/rad, small heel);
- total inertia ``I44 + A44 = C44 / (k/Ix)`` (kg m^2): the measured one, never the dry
  ``Ixx = rho Vol kxx^2``, which multiplied by ``k/Ix`` understates C44 and B44 by
  ``A44/Ixx`` (KVLCC2: 16 %);
- linear damping ``B44 = (B1/I) (I44 + A44)`` (N m s), quadratic ``B44_2 = (B2/I)
  (I44 + A44)`` (N m s^2);
- ITTC nondimensional ``B44_hat = B44 / (rho Vol B^2) sqrt(B / (2 g))``;
- Froude scaling by ``lambda = L_full / L_model`` (same Froude number, forces by the
  density ratio ``rho_full / rho_model``): periods ``x sqrt(lambda)``, C44 ``x lambda^4``,
  inertia and B44_2 ``x lambda^5``, B44 ``x lambda^4.5``, each times the density ratio;
  ``B44_hat``, ``zeta``, ``k/Ix`` x 1/lambda, ``B2/I`` unchanged in 1/rad. Viscous (eddy,
  skin friction) damping does not scale by Froude: the full-scale B44 is the Froude
  extrapolation of the model's, as the ITTC procedure reports it.

Inputs (SI, valid ranges checked with one-line errors, :class:`RollIdError`):

============  ===========  ==========================  ===============================
name          unit         range                       default (source)
============  ===========  ==========================  ===============================
gm_m          m            0 < GM <= 100               (required)
volume_m3     m^3          0 < Vol <= 1e7              (required)
beam_m        m            0 < B <= 200                (required)
rho_kg_m3     kg/m^3       950 .. 1100                 1000 (fresh tank water; ITTC
                                                       7.5-02-01-03: 998.2 at 20 degC)
g_mps2        m/s^2        9.7 .. 9.9                  9.81 (the KVLCC2 record's g)
kxx_m         m            0 < kxx <= B, optional      None (dry inertia not given)
scale         1            1 <= lambda <= 1000         1 (the record is full scale)
rho_full      kg/m^3       950 .. 1100                 = rho_kg_m3 (sea water: 1025,
                                                       ITTC 7.5-02-01-03: 1025.9 at 15
                                                       degC, 35 g/kg)
============  ===========  ==========================  ===============================
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math
from pathlib import Path
from typing import Any

from amphib_rollid.errors import RollIdError

__all__ = ['Hydrostatics', 'RollDimensional', 'dimensional', 'read_model_test_parameters',
           'RHO_FRESH', 'RHO_SEA', 'G_DEFAULT']

#: Fresh tank water, kg/m^3 (ITTC 7.5-02-01-03: 998.2 at 20 degC, 999.1 at 15 degC).
RHO_FRESH = 1000.0
#: Sea water, kg/m^3 (ITTC 7.5-02-01-03: 1025.9 at 15 degC, salinity 35 g/kg; 1025 usual).
RHO_SEA = 1025.0
#: Gravity, m/s^2 (the KVLCC2 record's value; standard gravity 9.80665 is in range).
G_DEFAULT = 9.81

_RANGES = {    # name: (unit, low, high, low inclusive)
    'gm_m': ('m', 0.0, 100.0, False),
    'volume_m3': ('m^3', 0.0, 1.0e7, False),
    'beam_m': ('m', 0.0, 200.0, False),
    'rho_kg_m3': ('kg/m^3', 950.0, 1100.0, True),
    'g_mps2': ('m/s^2', 9.7, 9.9, True),
    'scale': ('1', 1.0, 1000.0, True),
    'rho_full_kg_m3': ('kg/m^3', 950.0, 1100.0, True),
}


def _check(name: str, value: Any) -> float:
    """``value`` as a float within its documented range, else a one-line RollIdError."""
    unit, lo, hi, lo_in = _RANGES[name]
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise RollIdError(f'hydrostatics: {name} = {value!r} is not a number') from None
    ok = math.isfinite(v) and (v >= lo if lo_in else v > lo) and v <= hi
    if not ok:
        rng = f'{"" if lo_in else "> "}{lo:g} .. {hi:g} {unit}'
        raise RollIdError(f'hydrostatics: {name} = {value!r} outside its valid range {rng}')
    return v


@dataclass(frozen=True)
class Hydrostatics:
    """The hull's hydrostatics at the scale of the record (module docstring: units, ranges).

    Parameters
    ----------
    gm_m : float, m
        Transverse metacentric height (small heel).
    volume_m3 : float, m^3
        Displaced volume.
    beam_m : float, m
        Waterline beam (the ITTC nondimensionalisation's B).
    rho_kg_m3 : float, kg/m^3
        Water density of the test (default 1000, fresh tank water).
    g_mps2 : float, m/s^2
        Gravity (default 9.81).
    kxx_m : float or None, m
        Dry roll radius of gyration, for ``Ixx = rho Vol kxx^2`` and ``A44/Ixx``.
    """

    gm_m: float
    volume_m3: float
    beam_m: float
    rho_kg_m3: float = RHO_FRESH
    g_mps2: float = G_DEFAULT
    kxx_m: float | None = None

    def __post_init__(self) -> None:
        for name in ('gm_m', 'volume_m3', 'beam_m', 'rho_kg_m3', 'g_mps2'):
            object.__setattr__(self, name, _check(name, getattr(self, name)))
        if self.kxx_m is not None:
            try:
                kxx = float(self.kxx_m)
            except (TypeError, ValueError):
                raise RollIdError(f'hydrostatics: kxx_m = {self.kxx_m!r} is not a '
                                  'number') from None
            if not (math.isfinite(kxx) and 0.0 < kxx <= self.beam_m):
                raise RollIdError(f'hydrostatics: kxx_m = {self.kxx_m!r} outside its valid '
                                  f'range > 0 .. beam {self.beam_m:g} m')
            object.__setattr__(self, 'kxx_m', kxx)

    @property
    def c44_nm_per_rad(self) -> float:
        """Small-heel restoring ``C44 = rho g Vol GM``, N m/rad."""
        return self.rho_kg_m3 * self.g_mps2 * self.volume_m3 * self.gm_m

    @property
    def dry_inertia_kgm2(self) -> float | None:
        """``Ixx = rho Vol kxx^2`` (kg m^2), None without ``kxx_m``."""
        if self.kxx_m is None:
            return None
        return self.rho_kg_m3 * self.volume_m3 * self.kxx_m ** 2

    def scaled(self, scale: float, rho_full_kg_m3: float | None = None) -> Hydrostatics:
        """The same hull at ``scale`` times the size (Froude), in water ``rho_full``."""
        lam = _check('scale', scale)
        rho = self.rho_kg_m3 if rho_full_kg_m3 is None else _check('rho_full_kg_m3',
                                                                   rho_full_kg_m3)
        return Hydrostatics(self.gm_m * lam, self.volume_m3 * lam ** 3, self.beam_m * lam,
                            rho, self.g_mps2, None if self.kxx_m is None
                            else self.kxx_m * lam)


@dataclass(frozen=True)
class RollDimensional:
    """Dimensional roll coefficients at one scale (:func:`dimensional`).

    Attributes
    ----------
    scale : float
        1 at the record's scale; lambda for the full-scale values.
    natural_period_s : float, s
        ``2 pi / sqrt(k/Ix)`` (undamped) at this scale.
    c44_nm_per_rad : float, N m/rad
    inertia_total_kgm2 : float, kg m^2
        ``I44 + A44 = C44 / (k/Ix)``.
    inertia_dry_kgm2 : float or None, kg m^2
        ``rho Vol kxx^2`` when ``kxx_m`` is known.
    a44_over_ixx : float or None
        Added over dry inertia ``(I44 + A44) / Ixx - 1``.
    b44_nms : float, N m s
        Linear damping ``(B1/I) (I44 + A44)``.
    b44_hat : float
        ITTC ``B44 / (rho Vol B^2) sqrt(B / (2 g))``.
    b44_2_nms2 : float or None, N m s^2 (per rad^2 of rate)
        Quadratic damping ``(B2/I) (I44 + A44)`` when ``b2_ix`` is given.
    zeta : float
        ``(B1/I) / (2 sqrt(k/Ix))``: unchanged by the scale (a check).
    """

    scale: float
    natural_period_s: float
    c44_nm_per_rad: float
    inertia_total_kgm2: float
    inertia_dry_kgm2: float | None
    a44_over_ixx: float | None
    b44_nms: float
    b44_hat: float
    b44_2_nms2: float | None
    zeta: float

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready)."""
        return dict(asdict(self))


def _at_scale(hs: Hydrostatics, k_ix: float, b1_ix: float, b2_ix: float | None,
              scale: float) -> RollDimensional:
    c44 = hs.c44_nm_per_rad
    inertia = c44 / k_ix
    dry = hs.dry_inertia_kgm2
    b44 = b1_ix * inertia
    b_hat = b44 / (hs.rho_kg_m3 * hs.volume_m3 * hs.beam_m ** 2) * math.sqrt(
        hs.beam_m / (2.0 * hs.g_mps2))
    return RollDimensional(
        scale=scale, natural_period_s=2.0 * math.pi / math.sqrt(k_ix), c44_nm_per_rad=c44,
        inertia_total_kgm2=inertia, inertia_dry_kgm2=dry,
        a44_over_ixx=None if dry is None else inertia / dry - 1.0, b44_nms=b44,
        b44_hat=b_hat, b44_2_nms2=None if b2_ix is None else b2_ix * inertia,
        zeta=b1_ix / (2.0 * math.sqrt(k_ix)))


def dimensional(hs: Hydrostatics, k_ix: float, b1_ix: float, *, b2_ix: float | None = None,
                scale: float = 1.0, rho_full_kg_m3: float | None = None
                ) -> tuple[RollDimensional, RollDimensional | None]:
    """Dimensional coefficients at the record's scale and, for ``scale > 1``, at full scale.

    Parameters
    ----------
    hs : Hydrostatics
        At the record's (model) scale.
    k_ix : float, 1/s^2
        Identified ``k/Ix`` (> 0), e.g. ``model.params_['k/Ix']``, or ``(2 pi / T)^2`` of a
        measured period.
    b1_ix : float, 1/s
        ``B1/I = 2 N/Ix`` (finite; a negative fitted value is passed through), or an
        equivalent linear ``B_eq/I`` at an amplitude
        (:meth:`~amphib_rollid.model.RollDecayModel.equivalent_damping_ci`).
    b2_ix : float, optional, 1/rad
        ``B2/I = d/Ix`` (finite).
    scale : float
        lambda = full / model length, 1 .. 1000 (default 1: no full-scale values).
    rho_full_kg_m3 : float, optional, kg/m^3
        Full-scale water (default: the test's ``hs.rho_kg_m3``; sea water :data:`RHO_SEA`).

    Returns
    -------
    (model, full) : RollDimensional, RollDimensional or None (scale 1)
    """
    if not (isinstance(k_ix, float | int) and math.isfinite(k_ix) and k_ix > 0.0):
        raise RollIdError(f'hydrostatics: k/Ix = {k_ix!r} must be finite and > 0 1/s^2')
    for name, v in (('B1/I', b1_ix), ('B2/I', b2_ix)):
        if v is not None and not (isinstance(v, float | int) and math.isfinite(v)):
            raise RollIdError(f'hydrostatics: {name} = {v!r} must be a finite number')
    lam = _check('scale', scale)
    model = _at_scale(hs, float(k_ix), float(b1_ix), b2_ix, 1.0)
    if lam == 1.0:
        return model, None
    full_hs = hs.scaled(lam, rho_full_kg_m3)
    # Froude: times / sqrt(lambda), so rates per unit inertia / sqrt(lambda), k/Ix / lambda
    full = _at_scale(full_hs, float(k_ix) / lam, float(b1_ix) / math.sqrt(lam), b2_ix, lam)
    return model, full


#: Columns of ``model_test_parameters.csv`` (the KVLCC2 record's; full-scale values, units
#: not in ``model_test_units.csv``: m, m^3, kg/m^3, m/s^2 assumed, checked by the ranges).
PARAMETER_COLUMNS = {'gm': 'gm_m', 'Volume': 'volume_m3', 'beam': 'beam_m', 'KXX': 'kxx_m',
                     'scale_factor': 'scale', 'rho': 'rho_kg_m3', 'g': 'g_mps2'}


def read_model_test_parameters(path: str | Path, record_id: str | None = None
                               ) -> tuple[Hydrostatics, float]:
    """Model-scale hydrostatics and scale from a ``model_test_parameters.csv``.

    The file (Alexandersson's model-test database, e.g. the KVLCC2 record) holds the
    full-scale loading condition (``gm``, ``Volume``, ``beam``, ``KXX``; ``lpp`` 320 m is
    the ship) and the ``scale_factor``; lengths are divided by lambda, the volume by
    lambda^3. ``rho`` and ``g`` are taken as the tank's (KVLCC2: 1000, 9.81); missing or
    empty, the defaults.

    Parameters
    ----------
    path : str or Path
    record_id : str, optional
        The row whose ``id`` matches (e.g. ``'21337'``); default the only row.

    Returns
    -------
    (Hydrostatics at model scale, lambda)
    """
    import csv  # noqa: PLC0415  (only this reader needs it)

    p = Path(path)
    try:
        with p.open(newline='', encoding='utf-8') as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise RollIdError(f'{p}: cannot read the model-test parameters: {exc}') from None
    if record_id is not None:
        rows = [r for r in rows if (r.get('id') or '').strip() == str(record_id)]
    if len(rows) != 1:
        which = f'id {record_id}' if record_id is not None else 'no id given'
        raise RollIdError(f'{p}: {len(rows)} parameter rows match ({which}); exactly one '
                          'needed (give the record id)')
    row = rows[0]
    vals: dict[str, float] = {}
    for col, name in PARAMETER_COLUMNS.items():
        cell = (row.get(col) or '').strip()
        if not cell:
            if name in ('rho_kg_m3', 'g_mps2', 'kxx_m'):
                continue
            raise RollIdError(f'{p}: column {col!r} missing or empty (needed for {name})')
        try:
            vals[name] = float(cell)
        except ValueError:
            raise RollIdError(f'{p}: column {col!r} = {cell!r} is not a number') from None
    lam = _check('scale', vals.pop('scale'))
    kxx = vals.pop('kxx_m', None)
    for name in ('gm_m', 'beam_m'):
        vals[name] /= lam
    vals['volume_m3'] /= lam ** 3
    hs = Hydrostatics(**vals, kxx_m=None if kxx is None else kxx / lam)
    return hs, lam
