"""One roll free-decay trial, the input of every identification (contract F).

A :class:`Trial` is what the loaders produce and what the estimators, segmenters and
diagnosers consume: the roll angle after the release, on a strictly increasing time grid
starting at 0, in radians (REP-103: roll positive = right side down), with the heel at
rest removed, plus optional auxiliary channels from the same IMU on the same grid.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from amphib_rollid.errors import RollIdError

Array = NDArray[np.float64]

#: A sample interval longer than this many median intervals is a gap (lost messages).
GAP_FACTOR = 1.5


def fill_gaps(t_s: Array) -> tuple[Array, NDArray[np.intp] | None]:
    """The integration grid of a record with gaps, and where its samples lie on it.

    A recording loses messages (a full buffer, a best-effort topic, a USB hiccup); the
    physics does not stop meanwhile, so a free run goes through a gap. Each interval longer
    than :data:`GAP_FACTOR` median intervals is split into ``ceil(h / median)`` equal
    steps, so that the integrator's step (and :func:`auto_substeps`) is set by the sampling
    rate, not by the longest gap (one 1 s gap in a 100 Hz record asked for 45 substeps on
    every interval, and a filter over the samples read across the gap as if it were one
    interval). Used by :class:`amphib_rollid.simulate.Problem` and the smoothing filters.

    Returns
    -------
    (grid, take) : ndarray, ndarray of int or None
        ``grid[take] == t_s``; ``take`` is None (and ``grid`` is ``t_s``) without a gap.
    """
    t = np.asarray(t_s, dtype=float)
    if t.size < 3:
        return t, None
    h = np.diff(t)
    med = float(np.median(h))
    parts = np.ones(h.size, dtype=int)
    long_ = h > GAP_FACTOR * med
    if not (med > 0.0 and np.any(long_)):
        return t, None
    parts[long_] = np.maximum(np.rint(h[long_] / med),
                              np.ceil(h[long_] / (GAP_FACTOR * med))).astype(int)
    take = np.concatenate([[0], np.cumsum(parts)]).astype(np.intp)
    grid = np.empty(int(take[-1]) + 1)
    grid[take] = t
    for j in np.flatnonzero(long_):
        k = int(parts[j])
        grid[take[j]:take[j + 1] + 1] = np.linspace(t[j], t[j + 1], k + 1)
    return grid, take


def describe_gaps(t_s: Array, origin: str | None = None) -> str:
    """Words for a record's gaps (:func:`fill_gaps`), '' when it has none.

    ``origin``: what ``t_s`` counts from (e.g. 'the release'), said with the time of the
    longest gap ("from 5.070 s after the release"); None: "after t = 5.070 s".
    """
    t = np.asarray(t_s, dtype=np.float64)
    grid, take = fill_gaps(t)
    if take is None:
        return ''
    h = np.diff(t)
    parts = np.diff(take)
    where = np.flatnonzero(parts > 1)
    j = int(where[np.argmax(h[where])])
    at = f'after t = {t[j]:.3f} s' if origin is None else f'from {t[j]:.3f} s after {origin}'
    return (f'{where.size} (samples missing: {int(np.sum(parts[where] - 1))}; longest '
            f'{h[j]:.3f} s {at}); the model runs through them')


#: Optional auxiliary channels a loader may fill (name -> unit).
AUX_CHANNELS: Mapping[str, str] = MappingProxyType({
    'phi_dot': 'rad/s',     # gyro x (body roll rate)
    'pitch': 'rad',         # REP-103 pitch, positive bow down
    'yaw_rate': 'rad/s',    # gyro z
    'heave_acc': 'm/s^2',   # specific force z minus g (body z up)
})


@dataclass(frozen=True, eq=False)
class Trial:
    """A roll free-decay record, cut at the release, offset removed.

    Parameters
    ----------
    name : str
        Trial name (file stem or scheme name), used in reports.
    t_s : ndarray, s
        Time since the release, ``t_s[0] == 0`` for a loaded trial (a window keeps the
        parent's time base), strictly increasing, at least 3 samples.
    phi : ndarray, rad
        Roll angle, REP-103 (positive = right side down), heel at rest removed.
    aux : mapping of str to ndarray
        Auxiliary channels on the same grid, keys from :data:`AUX_CHANNELS` (units there)
        or others a user term reads.
    t_release_s : float, s
        Release instant in the source's own time base (what ``t_s == 0`` corresponds to).
    offset_rad : float, rad
        Heel at rest that was subtracted from the measured roll.
    meta : mapping of str to str
        Provenance: 'source', 'format', 'topic', 'frame', 'offset_method', ...
    """

    name: str
    t_s: NDArray[np.float64]
    phi: NDArray[np.float64]
    aux: Mapping[str, NDArray[np.float64]] = field(default_factory=dict)
    t_release_s: float = 0.0
    offset_rad: float = 0.0
    meta: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = np.array(self.t_s, dtype=np.float64).reshape(-1)
        phi = np.array(self.phi, dtype=np.float64).reshape(-1)
        if t.size != phi.size:
            raise RollIdError(f'trial {self.name}: t_s has {t.size} samples, phi {phi.size}')
        if t.size < 3:
            raise RollIdError(f'trial {self.name}: {t.size} samples, at least 3 needed')
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(phi))):
            raise RollIdError(f'trial {self.name}: t_s and phi must be finite (NaN/inf found)')
        if np.any(np.diff(t) <= 0.0):
            raise RollIdError(f'trial {self.name}: t_s must be strictly increasing')
        aux: dict[str, NDArray[np.float64]] = {}
        for key, values in dict(self.aux).items():
            a = np.array(values, dtype=np.float64).reshape(-1)
            if a.size != t.size:
                raise RollIdError(
                    f'trial {self.name}: aux {key!r} has {a.size} samples, t_s {t.size}')
            a.setflags(write=False)
            aux[key] = a
        t.setflags(write=False)
        phi.setflags(write=False)
        object.__setattr__(self, 't_s', t)
        object.__setattr__(self, 'phi', phi)
        object.__setattr__(self, 'aux', MappingProxyType(aux))
        object.__setattr__(self, 'meta', MappingProxyType({str(k): str(v)
                                                           for k, v in dict(self.meta).items()}))
        object.__setattr__(self, 't_release_s', float(self.t_release_s))
        object.__setattr__(self, 'offset_rad', float(self.offset_rad))

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t_s.size)

    @property
    def duration_s(self) -> float:
        """Length of the record, s."""
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def dt_s(self) -> float:
        """Median sample interval, s."""
        return float(np.median(np.diff(self.t_s)))

    def window(self, t0_s: float, t1_s: float) -> Trial:
        """The part of the trial with ``t0_s <= t_s <= t1_s`` (same time base).

        Parameters
        ----------
        t0_s, t1_s : float, s
            Window bounds in this trial's time (0 = release).

        Returns
        -------
        Trial
            A new trial sharing name, release instant, offset and meta ('window' added).

        Raises
        ------
        RollIdError
            When the window is empty, reversed or holds fewer than 3 samples.
        """
        if not t1_s > t0_s:
            raise RollIdError(f'trial {self.name}: window end {t1_s} s must be after '
                              f'start {t0_s} s')
        sel = (self.t_s >= t0_s) & (self.t_s <= t1_s)
        if int(np.count_nonzero(sel)) < 3:
            raise RollIdError(f'trial {self.name}: window {t0_s:g}..{t1_s:g} s holds fewer '
                              f'than 3 samples (record is {self.t_s[0]:g}..{self.t_s[-1]:g} s)')
        meta = dict(self.meta)
        meta['window'] = f'{t0_s:g}..{t1_s:g} s'
        return Trial(name=self.name, t_s=self.t_s[sel], phi=self.phi[sel],
                     aux={k: v[sel] for k, v in self.aux.items()},
                     t_release_s=self.t_release_s, offset_rad=self.offset_rad, meta=meta)

    def with_phi(self, phi: NDArray[np.float64]) -> Trial:
        """A copy with another roll signal on the same grid (e.g. a synthetic replacement)."""
        return Trial(name=self.name, t_s=self.t_s, phi=phi, aux=self.aux,
                     t_release_s=self.t_release_s, offset_rad=self.offset_rad, meta=self.meta)
