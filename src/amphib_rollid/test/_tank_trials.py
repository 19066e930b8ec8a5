"""Trials from dyn-roll's virtual tank (``amphib_dynamics.tank``, the truth side) for the
rollid tests, through MCAP and the loader: rollid sees the record only. Imported as
``from _tank_trials import calm_tank`` (conftest.py puts this folder on sys.path)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from amphib_rollid.trial import Trial

#: The ladder's first rung on :func:`calm_tank` (delayed memory, 92 % of the error), as a
#: start model, so that a test ranks only the round after it.
AFTER_MEMORY = 'linear,roll_offset,delayed_memory'


def calm_tank(tmp_path: Path, name: str = 'calm', **effects: Any) -> Trial:
    """The thirteenth session's user-audit decay: scheme b, 6 deg to the left, seed 0,
    MTi 0.02 deg (``tank_test --scheme b --heel-deg 6 --side left``), calm water (the
    truth's wave moment is zero, checked); with ``effects`` (:class:`RollEffects` fields)
    the same tank with some of its terms changed."""
    from amphib_dynamics.roll import RollEffects  # noqa: PLC0415
    from amphib_dynamics.tank import TankTestConfig, run_tank_test, write_mcap  # noqa: PLC0415
    from amphib_rollid.loaders import load_trial  # noqa: PLC0415
    rec = run_tank_test(TankTestConfig(scheme='b', heel0_deg=6.0, side='left', seed=0,
                                       effects=RollEffects(**effects)))
    if rec.truth['moments_nm']['wave_excitation'].any():
        raise AssertionError('calm_tank: the truth has a wave moment')
    path = tmp_path / f'{name}.mcap'
    write_mcap(rec, path)
    return load_trial(path)
