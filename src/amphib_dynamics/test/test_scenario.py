"""Scenarios (contract D): default file, round trip, one-line refusals."""

import math
from pathlib import Path

import numpy as np
import pytest

from amphib_dynamics.scenario import (
    DriverProfile,
    ScenarioError,
    default_scenario,
    default_scenario_path,
    load_scenario,
    load_scenario_file,
    scenario_to_yaml,
)
from amphib_dynamics.vehicle import AmphibVehicle, DriverCommand, InitialConditions, Phase


def test_default_scenario_is_shipped_and_loads() -> None:
    path = default_scenario_path()
    assert path.name == 'ramp_entry.yaml' and path.exists()
    s = default_scenario()
    assert s.name == 'ramp_entry' and s.duration_s == 60.0
    assert s.params.soil.name == 'sandy_loam'
    assert s.record_topics is not None and 'vehicle/state' in s.record_topics


def test_shipped_afloat_roll_decay_scenario_starts_heeled_afloat_and_regrows_as_fig7() -> None:
    """config/roll_decay_afloat.yaml (the roll-decay rehearsal the README points to) loads,
    starts afloat at its heel and, stepped with its own driver, shows Fig. 7's course in
    scheme a: the amplitude decays, grows again (the side bodies' radiation memory), and
    decays. The amplitudes are the |roll| peaks of the run itself (no stored numbers)."""
    s = load_scenario_file(default_scenario_path().with_name('roll_decay_afloat.yaml'))
    assert s.initial.afloat and s.initial.roll_rad == pytest.approx(math.radians(5.0), rel=0.01)
    veh = AmphibVehicle(s.params, s.initial)
    assert veh.phase == Phase.AFLOAT
    dt = s.params.solver.dt_s
    roll = []
    for k in range(round(8.0 / dt)):
        veh.step(dt, s.driver.at(k * dt))
        roll.append(veh.snapshot().rpy_rad[0])
    a = np.abs(np.array(roll))
    peaks = [i for i in range(1, len(a) - 1) if a[i] > a[i - 1] and a[i] >= a[i + 1]]
    amp = a[peaks]
    low = int(np.argmin(amp[:len(amp) // 2 + 1]))
    assert amp[low] < 0.5 * s.initial.roll_rad             # a rapid decay first
    assert np.max(amp[low:]) > 1.3 * amp[low]               # then the inverse increase
    assert veh.phase == Phase.AFLOAT


def test_yaml_round_trip() -> None:
    s = default_scenario()
    again = load_scenario(scenario_to_yaml(s))
    assert again.params == s.params and again.initial == s.initial
    assert again.driver.breakpoints == s.driver.breakpoints
    assert (again.duration_s, again.seed, again.record_topics) == (
        s.duration_s, s.seed, s.record_topics)


def test_afloat_start_round_trip() -> None:
    """``initial: {afloat, roll_rad}`` (a roll decay: heeled and released afloat) loads into
    InitialConditions and survives scenario_to_yaml."""
    s = load_scenario('name: decay\ninitial: {x_m: 100.0, afloat: true, roll_rad: -0.087}\n')
    assert s.initial == InitialConditions(x_m=100.0, afloat=True, roll_rad=-0.087)
    assert load_scenario(scenario_to_yaml(s)).initial == s.initial


def test_driver_profile_holds_breakpoints_and_inherits_fields() -> None:
    prof = DriverProfile.from_list([{'t_s': 0.0, 'throttle': 0.5, 'gear': 2},
                                    {'t_s': 10.0, 'brake': 0.3}])
    assert prof.at(-1.0) == prof.at(0.0) == DriverCommand(throttle=0.5, gear=2)
    assert prof.at(9.999) == DriverCommand(throttle=0.5, gear=2)
    assert prof.at(10.0) == DriverCommand(throttle=0.5, brake=0.3, gear=2)


@pytest.mark.parametrize(('text', 'needle'), [
    ('name: x\nduration: 5\n', 'duration: unknown key'),
    ('params: {vehicle: {mass: 25000}}\n', 'vehicle.mass_kg'),
    ('params: {vehicle: {mass_kg: -3}}\n', 'vehicle.mass_kg = -3'),
    ('params: {hull: {beam: 3}}\n', 'hull.beam_m'),
    ('params: {ramp: {length_m: 10, waterline_distance_m: 12}}\n',
     'ramp.waterline_distance_m'),
    ('soil: mud\n', "soil = 'mud'"),
    ('initial: {x: 3}\n', 'initial.x_m'),
    ('initial: {heel: 0.1}\n', 'initial.heel: unknown key; did you mean initial.roll_rad?'),
    ('initial: {roll: 0.1}\n', 'initial.roll: unknown key; did you mean initial.roll_rad?'),
    ('initial: {roll_rad: 0.1}\n', 'initial: roll_rad = 0.1: a start on land has no free heel'),
    ('initial: {afloat: true, x_m: 100, roll_rad: 0.7}\n',
     'initial: roll_rad = 0.7: valid range -0.5 .. 0.5'),
    ('initial: {afloat: 1, x_m: 100}\n', 'initial: afloat = 1: must be true or false'),
    ('initial: {afloat: true}\n',
     'initial: x_m = 0 m: afloat the hull or tracks would touch the bank there; valid range >='),
    # checked against the scenario's own ramp: 100 m is on the bank when the crest is at 90
    ('initial: {afloat: true, x_m: 100}\nparams: {ramp: {crest_x_m: 90}}\n',
     'initial: x_m = 100 m: afloat the hull or tracks would touch the bank'),
    ('driver: [{t_s: 0, throttle: 2}]\n', 'throttle'),
    ('driver: [{time: 0, throttle: 0.2}]\n', 't_s'),
    ('driver: [{t_s: 5, throttle: 0.2}, {t_s: 1, throttle: 0.4}]\n',
     'driver[1].t_s = 1 s is not after driver[0]'),
    ('duration_s: -1\n', 'duration_s'),
])
def test_bad_scenarios_are_refused_in_one_line(text: str, needle: str) -> None:
    with pytest.raises(ScenarioError) as err:
        load_scenario(text)
    msg = str(err.value)
    assert '\n' not in msg and needle in msg


def test_scenario_file_path(tmp_path: Path) -> None:
    f = tmp_path / 'x.yaml'
    f.write_text('name: flat\nduration_s: 5\nsoil: clay\n')
    s = load_scenario(f)
    assert s.params.soil.name == 'clay' and s.duration_s == 5.0
    with pytest.raises(ScenarioError, match='no such file'):
        load_scenario(tmp_path / 'missing.yaml')


def test_side_body_scheme_from_table_1() -> None:
    s = load_scenario('name: x\nscheme: e\n')
    assert (s.params.side_bodies.front_gap_m, s.params.side_bodies.rear_gap_m) == (0.4, 0.9)
    s = load_scenario('scheme: b\nparams: {side_bodies: {rear_gap_m: 1.0}}\n')
    assert (s.params.side_bodies.front_gap_m, s.params.side_bodies.rear_gap_m) == (0.9, 1.0)
    with pytest.raises(ScenarioError, match="scheme = 'z'"):
        load_scenario('scheme: z\n')


def test_parse_scenario_never_opens_a_path() -> None:
    from amphib_dynamics.scenario import parse_scenario

    assert parse_scenario('name: x.yaml').name == 'x.yaml'


def test_exponent_numbers_without_a_dot_are_numbers() -> None:
    """PyYAML (YAML 1.1) reads ``1e3`` as the string '1e3': ``duration_s = '1e3': must be a
    number``; the user wrote a number (YAML 1.2 reads it so)."""
    s = load_scenario('name: x\nduration_s: 1e3\nparams: {vehicle: {mass_kg: 2.5e4}}\n'
                      'driver: [{t_s: 0, throttle: 0.5}, {t_s: 5E1, throttle: 0.1}]\n')
    assert s.duration_s == 1000.0 and s.params.vehicle.mass_kg == 25000.0
    assert [t for t, _ in s.driver.breakpoints] == [0.0, 50.0]
    with pytest.raises(ScenarioError, match=r'duration_s = 1e\+300: must be a number in'):
        load_scenario('duration_s: 1e300\n')
    # a quoted one stays a string; names, hex, underscores keep their meaning
    with pytest.raises(ScenarioError, match="duration_s = '1e3': must be a number"):
        load_scenario("duration_s: '1e3'\n")
    assert load_scenario('name: 1e3x\n').name == '1e3x'
    import yaml
    assert yaml.safe_load('a: 1e3') == {'a': '1e3'}       # PyYAML itself left unchanged


def test_scenario_files_that_cannot_be_read_are_one_line(tmp_path: Path) -> None:
    """A folder given as a scenario said ``scenario: expected a mapping`` (its name parsed
    as YAML text); a missing file a raw ``[Errno 2] No such file or directory: '...'``."""
    from amphib_dynamics.scenario import read_scenario_text

    folder = tmp_path / 'adir'
    folder.mkdir()
    for load in (load_scenario, read_scenario_text):
        with pytest.raises(ScenarioError) as err:
            load(str(folder))
        assert str(err.value) == f'scenario {folder}: is a directory', load
        with pytest.raises(ScenarioError) as err:
            load(str(tmp_path / 'missing.yaml'))
        assert str(err.value) == f'scenario {tmp_path / "missing.yaml"}: no such file', load
    from amphib_dynamics.scenario import load_scenario_file
    with pytest.raises(ScenarioError, match=r'adir: is a directory$'):
        load_scenario_file(folder)
    plain = tmp_path / 'scenario.txt'                  # any name, when the caller has a path
    plain.write_text('name: t\nduration_s: 2\n')
    assert load_scenario_file(plain).name == 't' and load_scenario(str(plain)).name == 't'
