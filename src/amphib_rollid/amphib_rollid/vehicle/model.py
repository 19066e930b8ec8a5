"""Which model (parameter set, start state) a recorded run is compared with.

In order: the ``--scenario`` file the user names; the test-plan scenario stored in the
run's ``amphib_field_trial`` metadata (what the trial was planned with: nominal parameters,
start state; never any truth); the scenario the console's recorder stored with a
simulator run (``amphib_scenario``); else the simulator's shipped default scenario, started
from the first odometry sample.
"""

from __future__ import annotations

from dataclasses import dataclass
import os

from amphib_dynamics.params import ParamError, SimParams
from amphib_dynamics.scenario import (
    ScenarioError,
    default_scenario,
    load_scenario_file,
    parse_scenario,
)
from amphib_dynamics.vehicle import InitialConditions
from amphib_rollid.errors import RollIdError
from amphib_rollid.vehicle.run import RecordedRun

__all__ = ['ModelUnderTest', 'model_for_run']

META_NAME = 'amphib_field_trial'
#: Metadata record of the console's recorder: the run's scenario YAML (docs/recorder.md).
RECORDED_SCENARIO = 'amphib_scenario'


@dataclass(frozen=True)
class ModelUnderTest:
    """A parameter set and start state, and where they came from."""

    params: SimParams
    initial: InitialConditions | None
    source: str


def model_for_run(run: RecordedRun,
                  scenario: str | os.PathLike[str] | None = None) -> ModelUnderTest:
    """The model under test for ``run`` (see the module docstring).

    ``scenario`` is always a file (:func:`amphib_dynamics.scenario.load_scenario_file`, the
    one reader of scenario files: ``scenario X: no such file``, ``... is a directory``),
    never taken for YAML text (a mistyped name was parsed as the YAML ``x``: "expected a
    mapping").

    Raises
    ------
    RollIdError
        The scenario file or the stored scenario is invalid (the ScenarioError's line).
    """
    try:
        if scenario is not None:
            s = load_scenario_file(os.fspath(scenario))
            return _checked_start(run, s.params, s.initial, f'scenario file {scenario}')
        text = run.meta.get(META_NAME, {}).get('scenario_yaml')
        if text:
            s = parse_scenario(text, f'test plan stored in the run ({META_NAME})')
            return _checked_start(run, s.params, s.initial,
                                  f'test plan stored in the run ({s.name})')
        text = run.meta.get(RECORDED_SCENARIO, {}).get('yaml')
        if text:    # the console's `record`: the scenario the sim ran (it used to be ignored)
            s = parse_scenario(text, f'scenario recorded with the run ({RECORDED_SCENARIO})')
            return _checked_start(run, s.params, s.initial,
                                  f'scenario recorded with the run ({s.name})')
        s = default_scenario()
        return ModelUnderTest(s.params, None, f'default scenario {s.name} (start state from '
                              'the first odometry sample)')
    except (ScenarioError, ParamError) as err:
        raise RollIdError(str(err)) from err


#: How far the first odometry sample may lie from the scenario's start state and still be
#: that start (m, m/s): beyond, the recording began after the start.
START_TOLERANCE = (1.0, 0.3)


def _checked_start(run: RecordedRun, params: SimParams, initial: InitialConditions,
                   source: str) -> ModelUnderTest:
    """The scenario's start state, unless the run does not start there (the recording began
    later): then the first odometry sample, and the source says so. (Replaying from the
    planned start a run recorded from 10 s on gave "2424x the noise, outside the library".)
    """
    x0 = float(run.channels['x_m'][0])
    v0 = float(run.channels['speed_mps'][0])
    dx, dv = abs(x0 - initial.x_m), abs(v0 - initial.speed_mps)
    if dx <= START_TOLERANCE[0] and dv <= START_TOLERANCE[1]:
        return ModelUnderTest(params, initial, source)
    return ModelUnderTest(params, None, (
        f'{source}, started from the first odometry sample: the run starts at x = {x0:.2f} m, '
        f'{v0:.2f} m/s, not at the scenario\'s x = {initial.x_m:.2f} m, '
        f'{initial.speed_mps:.2f} m/s (recorded from later on?)'))
