"""Parameter set (contract B): ranges, one-line errors, unknown/unit-less keys, YAML."""

from pathlib import Path

import pytest

from amphib_dynamics.params import (
    SOILS,
    ParamError,
    SimParams,
    flatten,
    from_mapping,
    load_params,
    param_specs,
    to_mapping,
    updated,
)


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
