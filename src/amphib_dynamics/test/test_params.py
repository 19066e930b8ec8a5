"""Parameter set (contract B): ranges, one-line errors, unknown/unit-less keys, YAML."""

from pathlib import Path
import subprocess

import pytest

from amphib_dynamics.params import (
    SOILS,
    DuplicateKeyError,
    ParamError,
    SimParams,
    flatten,
    from_mapping,
    load_params,
    load_yaml,
    param_specs,
    to_mapping,
    updated,
)
from amphib_dynamics.scenario import ScenarioError, parse_scenario

ROOT = Path(__file__).resolve().parents[3]


def _one_line(err: pytest.ExceptionInfo[ParamError]) -> str:
    text = str(err.value)
    assert '\n' not in text
    return text


def test_every_field_has_unit_range_source_and_default_in_range() -> None:
    specs = param_specs()
    assert len(specs) == len(flatten(SimParams()))
    for s in specs:
        assert s.description and s.source, s.name
        if s.type in (int, float):
            assert s.unit, s.name
            assert s.lo is not None and s.hi is not None, s.name
            assert s.lo <= s.default <= s.hi, s.name  # type: ignore[operator]


def test_out_of_range_names_parameter_unit_and_range() -> None:
    with pytest.raises(ParamError) as err:
        updated(SimParams(), {'vehicle.contact_length_m': 20.0})
    text = _one_line(err)
    assert 'vehicle.contact_length_m' in text and 'm' in text and '1 .. 8 m' in text


def test_negative_mass_rejected() -> None:
    with pytest.raises(ParamError) as err:
        from_mapping({'vehicle': {'mass_kg': -25000}})
    text = _one_line(err)
    assert 'vehicle.mass_kg' in text and 'kg' in text and '5000 .. 60000' in text


def test_unitless_key_suggests_unit_key() -> None:
    with pytest.raises(ParamError) as err:
        from_mapping({'vehicle': {'mass': 25000}})
    text = _one_line(err)
    assert 'vehicle.mass_kg' in text and 'kg' in text


def test_unknown_key_and_group_suggest() -> None:
    with pytest.raises(ParamError) as err:
        from_mapping({'hull': {'lenght_m': 7}})
    assert 'hull.length_m' in _one_line(err)
    with pytest.raises(ParamError) as err:
        from_mapping({'vehicel': {'mass_kg': 7}})
    assert 'vehicle' in _one_line(err)


def test_ramp_that_never_reaches_the_water() -> None:
    with pytest.raises(ParamError) as err:
        from_mapping({'ramp': {'length_m': 10.0, 'waterline_distance_m': 12.0}})
    text = _one_line(err)
    assert 'ramp.waterline_distance_m' in text and 'never reaches the water' in text
    assert 'valid range 0 .. 10 m' in text


def test_wet_soil_errors_name_wet_soil() -> None:
    with pytest.raises(ParamError) as err:
        from_mapping({'wet_soil': {'n': 9.0}})
    assert _one_line(err).startswith('wet_soil.n')


def test_updated_is_atomic_and_soil_names_load_table() -> None:
    p = SimParams()
    with pytest.raises(ParamError):
        updated(p, {'vehicle.mass_kg': 20000.0, 'vehicle.track_width_m': 5.0})
    assert p.vehicle.mass_kg == 25000.0
    q = updated(p, {'soil.name': 'clay'})
    assert q.soil == SOILS['clay']
    assert p.soil.name == 'sandy_loam'


def test_soil_table_has_required_soils_with_sources() -> None:
    for name in ('dry_sand', 'sandy_loam', 'clay', 'wet_bank_soil'):
        s = SOILS[name]
        assert s.k_phi > 0 and 0 < s.n < 2
        assert 0 < SimParams(soil=s).soil.adhesion_coeff < 1.5
    src = {sp.name: sp.source for sp in param_specs()}
    assert 'Wong' in src['soil.k_c']


def test_yaml_round_trip(tmp_path: Path) -> None:
    import yaml
    p = updated(SimParams(), {'vehicle.mass_kg': 22000.0, 'water.density_kg_m3': 1025.0})
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump(to_mapping(p)))
    assert load_params(path) == p


def test_parameter_file_reads_exponent_numbers_as_scenarios_do(tmp_path: Path) -> None:
    """``2.2e4`` and ``1e3`` are numbers in a parameter file too (PyYAML alone left the
    second a string: 'must be a number'), with the scenarios' one YAML reader."""
    path = tmp_path / 'p.yaml'
    path.write_text('vehicle: {mass_kg: 2.2e4}\nwater: {density_kg_m3: 1e3}\n')
    p = load_params(path)
    assert (p.vehicle.mass_kg, p.water.density_kg_m3) == (22000.0, 1000.0)


DUPLICATE = ('params:\n'
             '  vehicle:\n'
             '    mass_kg: 25000\n'
             '    cg_height_m: 1.1\n'
             '    mass_kg: 22500\n')


def test_a_key_given_twice_is_refused_with_both_lines(tmp_path: Path) -> None:
    """PyYAML kept the last of two equal keys without a word (``mass_kg: 25000`` then
    ``mass_kg: 22500``: the vehicle was 22.5 t, in range, so nothing said so). Now one line
    naming the key and both lines, through the callers' ``not valid YAML (...)``, in any
    mapping."""
    path = tmp_path / 'p.yaml'
    path.write_text(DUPLICATE)
    with pytest.raises(ParamError) as err:
        load_params(path)
    assert _one_line(err) == (f"{path}: not valid YAML (line 5: duplicate key 'mass_kg' "
                              f"(first at line 3))")
    with pytest.raises(ScenarioError) as serr:
        parse_scenario('name: a\nduration_s: 5\nname: b\n', 'S.yaml')
    assert str(serr.value) == ("S.yaml: not valid YAML (line 3: duplicate key 'name' (first "
                               "at line 1))")
    for text, says in (('a: {x: 1, x: 2}\n', "line 1: duplicate key 'x' (first at line 1)"),
                       ('- {k: 1}\n- k: 2\n  j: 3\n  k: 4\n',
                        "line 4: duplicate key 'k' (first at line 2)"),
                       ('1: a\n1.0: b\n', 'line 2: duplicate key 1.0 (first at line 1)')):
        with pytest.raises(DuplicateKeyError) as derr:
            load_yaml(text)
        assert str(derr.value) == says
    assert load_yaml('- {k: 1}\n- {k: 2}\n') == [{'k': 1}, {'k': 2}]   # two mappings


def test_merge_keys_still_merge_and_a_key_may_override_a_merged_one() -> None:
    """``<<: *base`` (YAML merge keys) as before: a key next to the merge overrides the
    merged one and is no duplicate, also when the merged mapping itself overrides one
    (merged into another mapping before its own keys are read)."""
    text = ('base: &base {mass_kg: 24000, cg_height_m: 1.0}\n'
            'heavy: &heavy\n'
            '  <<: *base\n'
            '  mass_kg: 30000\n'
            'tall:\n'
            '  <<: *heavy\n'
            '  cg_height_m: 1.4\n'
            'both: {<<: [*base, *heavy]}\n')
    data = load_yaml(text)
    assert data['heavy'] == {'mass_kg': 30000, 'cg_height_m': 1.0}
    assert data['tall']['cg_height_m'] == 1.4
    import yaml
    assert data == yaml.safe_load(text)     # PyYAML's own merge, whatever it makes of both


def test_the_batch_sim_refuses_a_key_given_twice_in_one_line(tmp_path: Path) -> None:
    """``sim --batch`` with a scenario giving vehicle.mass_kg twice ran at the second value
    (exit 0, a recording of the typo); now exit 1, one line naming the file, key and lines,
    nothing recorded."""
    exe = ROOT / 'install' / 'amphib_dynamics' / 'lib' / 'amphib_dynamics' / 'sim'
    if not exe.exists():
        pytest.fail(f'{exe} not found: run scripts/setup.sh')
    scen = tmp_path / 'dup.yaml'
    scen.write_text('name: dup\nduration_s: 1.0\n' + DUPLICATE)
    out = tmp_path / 'o.mcap'
    res = subprocess.run([str(exe), '--batch', str(scen), '--record', str(out)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 1, (res.returncode, res.stderr)
    assert res.stderr.strip() == (f"sim --batch: {scen}: not valid YAML (line 7: duplicate "
                                  f"key 'mass_kg' (first at line 5))"), res.stderr
    assert not out.exists()


def test_bool_and_int_types_checked() -> None:
    with pytest.raises(ParamError) as err:
        updated(SimParams(), {'side_bodies.enabled': 'yes'})
    assert 'side_bodies.enabled' in _one_line(err)
    with pytest.raises(ParamError):
        updated(SimParams(), {'solver.hull_update_steps': 2.5})


def test_an_unknown_soil_name_alone_is_refused() -> None:
    """A soil name that is no SOILS key, given alone, is refused (it relabelled the current
    soil: a typo passed silently); with its values it is a user-defined soil."""
    p = SimParams()
    with pytest.raises(ParamError, match="soil.name 'nonsense': not a known soil"):
        updated(p, {'soil.name': 'nonsense'})
    q = updated(p, {'soil.name': 'my_bank', 'soil.k_c': 1000.0})
    assert q.soil.name == 'my_bank' and q.soil.k_c == 1000.0
    assert updated(q, {'soil.name': 'my_bank'}).soil == q.soil     # its own name: no change
