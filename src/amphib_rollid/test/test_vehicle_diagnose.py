"""Vehicle diagnosis (issue 6, vehicle half): compare, localise, rank, ladder, CLI.

Trials come from the truth-side generator amphib_dynamics.hidden_vehicle_effects; the code
under test sees only the MCAP it writes (the generator's settings are never passed on).
Fast tests use a 25 s land run (the field-trial scenario cut before the ramp); the
``slow`` ones use the full 60 s ramp entry.
"""

from __future__ import annotations

from collections.abc import Callable
import json
import math
from pathlib import Path
import subprocess
import sys
from typing import cast

import numpy as np
import pytest

from amphib_dynamics import hidden_vehicle_effects as hve
from amphib_dynamics.params import SimParams
from amphib_rollid.cli.vehicle_diagnose import VehicleDiagnoseVerb
from amphib_rollid.cli.vehicle_diagnose import main as diagnose_main
from amphib_rollid.cli.vehicle_ladder import main as ladder_main
from amphib_rollid.errors import RollIdError
from amphib_rollid.vehicle.compare import estimate_noise, noise_unit, residuals
from amphib_rollid.vehicle.diagnose import diagnose, ladder
from amphib_rollid.vehicle.effects import EFFECTS
from amphib_rollid.vehicle.model import model_for_run
from amphib_rollid.vehicle.run import CHANNELS, RecordedRun, load_run

LAND_S = 25.0


@pytest.fixture(scope='module')
def land_trials(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Land runs: no hidden effect, air drag at 3 % of the RMS force, bulldozing."""
    d = tmp_path_factory.mktemp('vehicle_trials')
    scn = hve.field_trial_scenario(duration_s=LAND_S)
    out = {}
    out['none'] = hve.make_vehicle_trial(None, seed=11, out_path=d / 'none.mcap', scenario=scn)
    s_air = hve.calibrate('air_drag', 0.03, scn)
    out['air_drag'] = hve.make_vehicle_trial('air_drag', strength=s_air, seed=12,
                                             out_path=d / 'air.mcap', scenario=scn)
    out['track_slip'] = hve.make_vehicle_trial('track_slip', strength=0.5, seed=13,
                                               out_path=d / 'slip.mcap', scenario=scn)
    out['bulldozing'] = hve.make_vehicle_trial('bulldozing_resistance', strength=1.5, seed=14,
                                               out_path=d / 'bug.mcap', scenario=scn)
    return out


def test_pure_modules_do_not_import_rclpy() -> None:
    code = ('import sys, amphib_rollid.vehicle.diagnose, amphib_rollid.vehicle.report, '
            'amphib_rollid.cli.vehicle_diagnose, amphib_rollid.cli.vehicle_ladder, '
            'amphib_dynamics.hidden_vehicle_effects; '
            'sys.exit(1 if "rclpy" in sys.modules else 0)')
    assert subprocess.run([sys.executable, '-c', code], check=False).returncode == 0


def test_effect_at_zero_is_the_model_and_each_changes_its_parameter() -> None:
    p = SimParams()
    for name, eff in EFFECTS.items():
        zero = [0.0] * len(eff.coefficients)
        if name == 'wave_force':
            zero = [0.0, p.water.wave_period_s]
        assert eff.apply(p, zero) == p, name
        c = [0.2] + ([5.0] if name == 'wave_force' else [])
        assert eff.apply(p, c) != p, name
    # the candidate library and the truth generator change the same physics the same way
    for name in ('air_drag', 'bulldozing_resistance', 'compaction_resistance',
                 'water_resistance', 'added_mass', 'track_slip'):
        assert EFFECTS[name].apply(p, [0.3]) == hve.truth_params(p, name, 0.3), name


def test_air_drag_scales_cwa_beyond_the_area_limit() -> None:
    p = SimParams()
    q = EFFECTS['air_drag'].apply(p, [4.0])
    assert math.isclose(q.vehicle.drag_coeff * q.vehicle.frontal_area_m2,
                        5.0 * p.vehicle.drag_coeff * p.vehicle.frontal_area_m2, rel_tol=1e-12)


def test_noise_estimate_from_second_differences() -> None:
    rng = np.random.default_rng(1)
    t = np.arange(6000) * 0.01
    smooth = 0.5 * t ** 2 + 3 * np.sin(0.3 * t)
    est = estimate_noise(smooth + rng.normal(0, 0.02, t.size))
    assert abs(est - 0.02) < 0.001


def test_trial_metadata_holds_the_test_plan_not_the_truth(land_trials: dict[str, Path]) -> None:
    run = load_run(land_trials['air_drag'])
    meta = run.meta['amphib_field_trial']
    assert 'air_drag' not in json.dumps(meta)
    model = model_for_run(run)
    # the stored plan is the nominal vehicle, not the truth's enlarged drag area
    assert model.params.vehicle.frontal_area_m2 == SimParams().vehicle.frontal_area_m2
    assert 'test plan' in model.source
    assert set(run.channels) == {'speed_mps', 'x_m', 'z_m', 'pitch_rad', 'ax_mps2'}
    assert abs(run.rate_hz - 100.0) < 0.5


def test_no_hidden_effect_no_false_alarm(land_trials: dict[str, Path]) -> None:
    run = load_run(land_trials['none'])
    m = model_for_run(run)
    d = diagnose(run, m.params, m.initial)
    assert d.verdict['missing_effect'] is None
    assert d.verdict['unexplained'] is False
    assert float(d.baseline['metrics']['error']) < 1.2  # type: ignore[index]
    assert not any(c.significant for c in d.candidates)


def test_hidden_air_drag_found_and_error_falls_to_noise(land_trials: dict[str, Path]) -> None:
    run = load_run(land_trials['air_drag'])
    m = model_for_run(run)
    d = diagnose(run, m.params, m.initial)
    assert d.candidates[0].effect == 'air_drag'
    assert d.verdict['missing_effect'] == 'air_drag'
    base = float(d.baseline['metrics']['error'])  # type: ignore[index]
    final = float(d.verdict['final_error'])  # type: ignore[arg-type]
    assert final <= 1.2
    assert (base - final) / base >= 0.5
    assert 'air drag' in str(d.verdict['summary'])
    assert d.failures['departure_phase'] == 'land'


def test_hidden_track_slip_is_ranked_first(land_trials: dict[str, Path]) -> None:
    run = load_run(land_trials['track_slip'])
    m = model_for_run(run)
    d = diagnose(run, m.params, m.initial)
    assert d.verdict['missing_effect'] == 'track_slip'
    assert abs(d.candidates[0].coefs[0] - 0.5) < 0.05


def test_the_worst_phase_clause_gives_that_phases_error(land_trials: dict[str, Path]
                                                       ) -> None:
    """The verdict's "is worst <phase> (error Nx the noise there ...)" is the phase's own
    error from the per-phase metrics (it printed the whole run's error as the phase's)."""
    run = load_run(land_trials['air_drag'])
    m = model_for_run(run)
    d = diagnose(run, m.params, m.initial, effects=['air_drag'])
    f = d.to_dict()['failures']
    wp = f['worst_phase']
    want = f"error {f['per_phase'][wp]['error']:.1f}x the noise there"
    assert want in d.verdict['summary'], d.verdict['summary']


def test_an_effect_smaller_than_modelled_is_called_smaller(tmp_path: Path) -> None:
    """A bulldozing resistance 40 % below the model's: named, and the verdict says it is
    smaller than modelled (the words were 'larger' whatever the fitted sign)."""
    scn = hve.field_trial_scenario(duration_s=LAND_S)
    path = hve.make_vehicle_trial('bulldozing_resistance', strength=-0.4, seed=15,
                                  out_path=tmp_path / 'low.mcap', scenario=scn)
    run = load_run(path)
    m = model_for_run(run)
    d = diagnose(run, m.params, m.initial, effects=['bulldozing_resistance', 'air_drag'])
    assert d.verdict['missing_effect'] == 'bulldozing_resistance'
    assert d.candidates[0].coefs[0] < 0
    assert 'is smaller than modelled' in d.verdict['summary']
    assert 'larger' not in d.verdict['summary']
    assert d.to_dict()['candidates'][0]['meaning'].endswith('smaller than modelled')


def test_soil_resistances_on_one_soil_are_reported_ambiguous(
        land_trials: dict[str, Path]) -> None:
    # on the land run (one soil) bulldozing and compaction have the same signature
    # (R_c / F_BUG is constant per soil): the verdict must say it cannot tell them apart
    run = load_run(land_trials['bulldozing'])
    m = model_for_run(run)
    d = diagnose(run, m.params, m.initial)
    pair = {d.verdict['missing_effect'], d.verdict['ambiguous_with']}
    assert pair == {'bulldozing_resistance', 'compaction_resistance'}
    assert 'cannot tell' in str(d.verdict['summary'])
    assert float(d.verdict['final_error']) <= 1.2  # type: ignore[arg-type]


def test_wrong_model_is_unexplained(land_trials: dict[str, Path]) -> None:
    # a model whose engine torque is 20 % low is outside the library (no effect has the
    # driveline's shape): the misfit must be called unexplained, not pinned on a term
    run = load_run(land_trials['none'])
    m = model_for_run(run)
    from amphib_dynamics.params import updated
    wrong = updated(m.params, {'driveline.efficiency': m.params.driveline.efficiency * 0.8})
    d = diagnose(run, wrong, m.initial)
    assert d.verdict['unexplained'] is True
    assert d.verdict['missing_effect'] is None


def test_out_of_library_effects_change_their_parameter_and_calibrate() -> None:
    # the truth-side effects outside the library: not candidates, each changes its own
    # parameter, and calibrate() hits the requested share of the RMS longitudinal force
    assert not set(hve.OUTSIDE_EFFECTS) & set(EFFECTS)
    p = SimParams()
    q = hve.truth_params(p, 'driveline_efficiency', 0.1)
    assert math.isclose(q.driveline.efficiency, 0.9 * p.driveline.efficiency)
    q = hve.truth_params(p, 'internal_resistance_speed', 0.5)
    assert math.isclose(q.vehicle.internal_resistance_speed_n_per_t_kmh,
                        1.5 * p.vehicle.internal_resistance_speed_n_per_t_kmh)
    scn = hve.field_trial_scenario(duration_s=LAND_S)
    s = hve.calibrate('driveline_efficiency', 0.03, scn)
    assert 0.03 <= hve.strength_fraction('driveline_efficiency', s, scn) <= 0.0316
    # the extra force is the engine torque's lost share: zero while coasting (throttle 0)
    tr = hve.run_truth(scn, hve.truth_params(scn.params, 'driveline_efficiency', s))
    extra = hve._extra_force('driveline_efficiency', s, scn.params, tr)
    coast = (tr.t_s > 16.5) & (tr.t_s < 20.5)
    assert np.all(extra[coast] == 0.0) and np.max(extra) > 0.0


def test_out_of_library_driveline_loss_is_unexplained(tmp_path: Path) -> None:
    # truth: the driveline loses 2.6 % more than the plan says (efficiency 0.85 -> 0.83, 3 %
    # of the RMS longitudinal force). No library effect has that shape (it acts only under
    # throttle). A soil resistance takes most of the error (> 50 %: the old rule named it)
    # but leaves structure: the verdict must say unexplained and name nothing.
    scn = hve.field_trial_scenario(duration_s=LAND_S)
    path = hve.make_vehicle_trial('driveline_efficiency', strength_frac=0.03, seed=15,
                                  out_path=tmp_path / 'eta.mcap', scenario=scn)
    run = load_run(path)
    m = model_for_run(run)
    d = diagnose(run, m.params, m.initial)
    best = d.candidates[0]
    assert best.significant and best.error_fall >= 0.5 and best.error > 1.5
    assert d.verdict['missing_effect'] is None
    assert d.verdict['unexplained'] is True
    assert d.verdict['closest_effect'] == best.effect
    assert 'outside the library' in str(d.verdict['summary'])


def test_bow_buoyancy_deficit_floats_deeper_and_trims_bow_down_as_hydrostatics_say() -> None:
    # truth side: the main hull box loses s L at the bow (stern, side bodies, mass, CG
    # unchanged); 3 % of the displacement. Afloat at the end of the run (steady, full
    # throttle; surge exerts no pitch moment in the model) the trim and sinkage relative to
    # the nominal run must be the box hydrostatics computed here by hand.
    scn = hve.field_trial_scenario()
    p = scn.params
    v, h, sb = p.vehicle, p.hull, p.side_bodies
    rho = p.water.density_kg_m3
    vol = v.mass_kg / rho
    a_m, a_sb = h.length_m * h.beam_m, 4 * sb.length_m * sb.beam_m
    t = (vol + a_sb * sb.bottom_above_keel_m) / (a_m + a_sb)  # level draft, side bodies wet
    assert t > sb.bottom_above_keel_m
    s = hve.calibrate('bow_buoyancy_deficit', 0.03, scn)
    assert math.isclose(s * a_m * t / vol, 0.03, rel_tol=1e-9)  # 3 % of the displacement
    q = hve.truth_params(p, 'bow_buoyancy_deficit', s)
    assert math.isclose(q.hull.forward_m + q.hull.length_m / 2, h.forward_m + h.length_m / 2
                        - s * h.length_m)                          # the bow end moved aft
    assert math.isclose(q.hull.forward_m - q.hull.length_m / 2, h.forward_m - h.length_m / 2)
    assert math.isclose(q.hull.forward_m + q.side_bodies.front_x_m, h.forward_m + sb.front_x_m)
    assert math.isclose(q.hull.forward_m + q.side_bodies.rear_x_m, h.forward_m + sb.rear_x_m)
    assert q.vehicle == v
    # hand hydrostatics: the lost slab's buoyancy (ahead of the CG) trims the vehicle bow
    # down about the new waterplane centre; the lost volume sinks it by dV / A_wp
    dv = s * a_m * t
    x_slab = h.length_m / 2 - s * h.length_m / 2
    a_m2 = a_m * (1.0 - s)
    a_wp = a_m2 + a_sb
    x_f = -s * h.length_m / 2 * a_m2 / a_wp  # side bodies are symmetric fore and aft
    t2 = t + dv / a_wp
    keel = h.keel_clearance_m - v.cg_height_m
    v_main, v_sb = a_m2 * t2, a_sb * (t2 - sb.bottom_above_keel_m)
    z_b = (v_main * (keel + t2 / 2) + v_sb * (keel + sb.bottom_above_keel_m
                                              + (t2 - sb.bottom_above_keel_m) / 2)) / vol
    i_l = (h.beam_m * (h.length_m * (1.0 - s)) ** 3 / 12 + a_m2 * (-s * h.length_m / 2 - x_f)
           ** 2 + sum(sb.beam_m * sb.length_m ** 3 / 12 + sb.length_m * sb.beam_m * (x - x_f)
                      ** 2 for x in (sb.front_x_m, sb.rear_x_m) for _ in range(2)))
    trim = dv * (x_slab - x_f) / (i_l + vol * z_b)   # rho g cancels (BG term included)
    sink = -dv / a_wp + x_f * trim                    # the CG lies ahead of x_f
    tr0 = hve.run_truth(scn)
    tr = hve.run_truth(scn, q)
    end = tr.t_s > 57.0
    assert np.all(tr.phase[end] == 3) and np.all(tr0.phase[end] == 3)
    d_pitch = float(np.mean(tr.rpy_rad[end, 1] - tr0.rpy_rad[end, 1]))
    d_z = float(np.mean(tr.position_m[end, 2] - tr0.position_m[end, 2]))
    assert trim > 0.02 and math.isclose(d_pitch, trim, rel_tol=0.03)   # bow down
    assert sink < -0.02 and math.isclose(d_z, sink, rel_tol=0.05)      # deeper
    # on land nothing changes
    land = tr.t_s < 40.0
    assert np.array_equal(tr.position_m[land], tr0.position_m[land])
    with pytest.raises(ValueError, match='valid range 0 .. 0.3'):
        hve.truth_params(p, 'bow_buoyancy_deficit', 0.5)


@pytest.mark.slow
def test_out_of_library_bow_buoyancy_deficit_is_unexplained(tmp_path: Path) -> None:
    # truth: 3 % of the displacement missing at the bow (full 60 s run, noise level 2.5,
    # the harder of the benchmark's two). Every library effect is a longitudinal force;
    # none moves the floating height or trim: unexplained, nothing named.
    path = hve.make_vehicle_trial('bow_buoyancy_deficit', strength_frac=0.03, seed=31,
                                  noise_level=2.5, out_path=tmp_path / 'bow.mcap')
    run = load_run(path)
    m = model_for_run(run)
    d = diagnose(run, m.params, m.initial)
    assert float(d.baseline['metrics']['error']) > 1.8  # type: ignore[index]
    assert d.failures['worst_phase'] in ('stage2', 'afloat')
    assert d.failures['worst_channel'] in ('pitch_rad', 'z_m')
    assert d.candidates[0].error > 1.5
    assert d.verdict['missing_effect'] is None
    assert d.verdict['unexplained'] is True
    assert 'outside the library' in str(d.verdict['summary'])


def test_cli_json_and_report(land_trials: dict[str, Path], tmp_path: Path,
                             capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'd.json'
    rep = tmp_path / 'rep'
    rc = diagnose_main([str(land_trials['air_drag']), '--json', str(out), '--report',
                        str(rep), '--effects', 'air_drag,bulldozing_resistance'])
    assert rc == 0
    d = json.loads(out.read_text())
    assert set(d) >= {'baseline', 'failures', 'candidates', 'verdict'}
    assert d['verdict']['missing_effect'] == 'air_drag'
    assert [c['effect'] for c in d['candidates']][0] == 'air_drag'
    assert len(d['candidates']) == 2
    for key in ('effect', 'delta_bic', 'nrmse', 'error_fall', 'significant', 'params'):
        assert key in d['candidates'][0]
    assert (rep / 'index.html').exists() and (rep / 'x_m.png').stat().st_size > 1000
    assert 'verdict:' in capsys.readouterr().out


def test_cli_ladder_adds_the_hidden_effect_then_stops(land_trials: dict[str, Path],
                                                      tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    rc = ladder_main([str(land_trials['air_drag']), '--json', '-', '--report',
                      str(tmp_path / 'lrep')])
    assert rc == 0
    cap = capsys.readouterr()
    d = json.loads(cap.out)          # --json -: stdout is the JSON alone, the table on stderr
    assert 'stopped:' in cap.err
    added = [s['added'] for s in d['steps']]
    assert added[:2] == [None, 'air_drag']
    assert d['steps'][1]['error'] < 0.5 * d['steps'][0]['error']
    assert len(added) <= 3
    assert (tmp_path / 'lrep' / 'ladder.png').exists()


@pytest.mark.parametrize('argv, fragment', [
    (['/no/such/run.mcap'], 'no such file'),
    (['__NOT_MCAP__'], 'not an MCAP file'),
    (['__EMPTY_BAG__'], 'no vehicle/odom topic'),
    (['__RUN__', '--effects', 'warp_drive'], "unknown effect 'warp_drive'"),
    (['__RUN__', '--effects', 'air_drag,air_drag'], 'effect air_drag given twice'),
    (['__RUN__', '--fit-dt', '0.5'], '--fit-dt 0.5'),
    (['__RUN__', '--scenario', '__BAD_SCN__'], 'mass_kg'),
    (['__RUN__', '--scenario', '/no/such/plan'], 'scenario /no/such/plan: no such file'),
])
def test_cli_bad_input_is_one_line(argv: list[str], fragment: str, tmp_path: Path,
                                   land_trials: dict[str, Path],
                                   capsys: pytest.CaptureFixture[str]) -> None:
    not_mcap = tmp_path / 'x.mcap'
    not_mcap.write_text('hello')
    empty = tmp_path / 'empty.mcap'
    from amphib_dynamics.mcap_bag import BagWriter
    with BagWriter(empty) as w:
        w.add_topic('imu/data', 'sensor_msgs/msg/Imu')
    bad_scn = tmp_path / 'bad.yaml'
    bad_scn.write_text('params: {vehicle: {mass_kg: -5}}\n')
    subst = {'__NOT_MCAP__': str(not_mcap), '__EMPTY_BAG__': str(empty),
             '__RUN__': str(land_trials['none']), '__BAD_SCN__': str(bad_scn)}
    rc = diagnose_main([subst.get(a, a) for a in argv])
    err = capsys.readouterr().err.strip()
    assert rc == 1
    assert len(err.splitlines()) == 1, err
    assert err.startswith('rollid vehicle-diagnose: ')
    assert fragment in err


@pytest.mark.parametrize('name, says', [('no_such_plan', 'no such file'),
                                        ('a_folder', 'is a directory'),
                                        ('binary.yaml', 'not UTF-8 text')])
def test_scenario_is_read_as_a_file(name: str, says: str, tmp_path: Path) -> None:
    """``--scenario`` is a file, read by amphib_dynamics.scenario.load_scenario_file (the one
    reader of scenario files), whose ScenarioError is caught: a mistyped name was parsed as
    the YAML text ``no_such_plan`` ('expected a mapping')."""
    (tmp_path / 'a_folder').mkdir()
    (tmp_path / 'binary.yaml').write_bytes(b'\xff\xfe\x00')
    run = cast(RecordedRun, None)       # the file is read before the run is looked at
    with pytest.raises(RollIdError) as exc:
        model_for_run(run, tmp_path / name)
    assert f'{tmp_path / name}' in str(exc.value) and says in str(exc.value), exc.value


def test_cli_standalone_process_bad_input_exit_status(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, '-m', 'amphib_rollid.cli', 'vehicle-ladder',
                        str(tmp_path / 'missing.mcap')], capture_output=True, text=True,
                       check=False, timeout=60)
    assert r.returncode == 1
    assert r.stderr.strip().count('\n') == 0 and 'no such file' in r.stderr
    assert 'Traceback' not in r.stderr


def test_verb_class_follows_the_verb_interface() -> None:
    import argparse
    verb = VehicleDiagnoseVerb()
    parser = argparse.ArgumentParser()
    verb.add_arguments(parser)
    args = parser.parse_args(['run.mcap', '--json', '-'])
    assert args.run == 'run.mcap' and args.json == '-'
    assert verb.NAME == 'vehicle-diagnose'
    assert (VehicleDiagnoseVerb.__doc__ or '').strip().splitlines()[0]


def test_load_run_rejects_too_short(tmp_path: Path) -> None:
    from amphib_dynamics.mcap_bag import BagWriter
    p = tmp_path / 'short.mcap'
    with BagWriter(p) as w:
        for t, ty in (('vehicle/odom', 'nav_msgs/msg/Odometry'),
                      ('imu/data', 'sensor_msgs/msg/Imu'),
                      ('driver/input', 'amphib_msgs/msg/DriverInput')):
            w.add_topic(t, ty)
            w.write_msg(t, {}, 1000)
    with pytest.raises(RollIdError, match='only 1 vehicle/odom'):
        load_run(p)


# -- slow: the full ramp entry ----------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize('effect', ['water_resistance', 'wave_force'])
def test_ramp_entry_water_effects_found(effect: str, tmp_path: Path) -> None:
    path = hve.make_vehicle_trial(effect, strength_frac=0.03, seed=21, noise_level=1.0,
                                  out_path=tmp_path / f'{effect}.mcap')
    run = load_run(path)
    m = model_for_run(run)
    d = diagnose(run, m.params, m.initial)
    assert d.verdict['missing_effect'] == effect
    assert float(d.verdict['final_error']) <= 1.2  # type: ignore[arg-type]
    assert d.failures['departure_phase'] in ('stage1', 'stage2', 'afloat')


@pytest.mark.slow
def test_ladder_with_two_missing_effects(tmp_path: Path) -> None:
    # truth: more air drag AND slippery ground (lower adhesion) than the plan, on the land
    # run; the ladder must add both (in either order) and end at the noise floor
    scn = hve.field_trial_scenario(duration_s=LAND_S)
    truth = hve.truth_params(hve.truth_params(scn.params, 'air_drag', 4.0), 'track_slip', 0.5)
    tr = hve.run_truth(scn, truth)
    path = hve.write_trial(tr, tmp_path / 'two.mcap', noise=hve.NoiseModel(), seed=3,
                           scenario=scn)
    run = load_run(path)
    m = model_for_run(run)
    lad = ladder(run, m.params, m.initial, max_steps=3)
    added = [s.added for s in lad.steps[1:]]
    assert set(added[:2]) == {'air_drag', 'track_slip'}
    assert lad.steps[2].error <= 1.2
    assert lad.steps[1].error > lad.steps[2].error


@pytest.mark.slow
def test_a_wave_period_far_from_the_spectral_guess_is_found(tmp_path: Path) -> None:
    """A following sea met for 16 s afloat: the encounter period's spectral peak is
    uncertain by a third, and near the Doppler turning point a wave period 12 % off the
    guess has almost the same encounter period. Seed 1 of the bench (the truth's period is
    drawn by the generator, unseen here) was named track slip while only +-6 % around the
    guess was scanned; the scan over the peak's uncertainty must name the wave force and
    end at the noise."""
    path = hve.make_vehicle_trial('wave_force', strength_frac=0.03, noise_level=1.0, seed=1,
                                  out_path=tmp_path / 'wave.mcap')
    run = load_run(path)
    model = model_for_run(run)
    d = diagnose(run, model.params, model.initial)
    assert d.verdict['missing_effect'] == 'wave_force', d.verdict
    assert not d.verdict['unexplained']
    assert float(d.verdict['final_error']) < 1.1       # noise units (was 1.38)


def test_load_run_puts_a_console_recording_on_the_sim_time_base(tmp_path: Path) -> None:
    """A run recorded by the console: odometry and IMU stamped in sim time, which stands at
    0 while the sim is IDLE, and driver/input stamped with the wall clock. A stamp of 0 is
    the sim's first instant (it was read as 'no stamp', the log time put that sample
    1.8e9 s away and the diagnosis simulated 1.8e9 s); the inputs go onto the sim time
    through the log times (they all fell before the first odometry sample). The scenario
    the recorder stored is the model under test (it was ignored)."""
    from amphib_dynamics.mcap_bag import BagWriter

    wall0 = 1_797_000_000.0
    p = tmp_path / 'console.mcap'
    scn_yaml = hve.FIELD_TRIAL_YAML
    with BagWriter(p, metadata={'amphib_scenario': {'path': 'x.yaml', 'yaml': scn_yaml}}) as w:
        for t, ty in (('/vehicle/odom', 'nav_msgs/msg/Odometry'),
                      ('/imu/data', 'sensor_msgs/msg/Imu'),
                      ('/driver/input', 'amphib_msgs/msg/DriverInput')):
            w.add_topic(t, ty)

        def stamp(s: float) -> dict[str, int]:
            ns = int(round(s * 1e9))
            return {'sec': ns // 10**9, 'nanosec': ns % 10**9}
        idle = 1.0                                   # s of wall time before START
        for k in range(700):                         # 100 Hz for 7 s of wall time
            wall = k * 0.01
            sim_t = max(0.0, wall - idle)
            log = int(round((wall0 + wall) * 1e9))
            w.write_msg('/vehicle/odom', {'header': {'stamp': stamp(sim_t)},
                                          'pose': {'pose': {'position': {'x': sim_t},
                                                            'orientation': {'w': 1.0}}},
                                          'twist': {'twist': {'linear': {
                                              'x': 1.0 if sim_t > 0 else 0.0}}}}, log)
            w.write_msg('/imu/data', {'header': {'stamp': stamp(sim_t)}}, log)
            if k % 2 == 0:                           # 50 Hz, wall-clock stamps
                w.write_msg('/driver/input', {'header': {'stamp': stamp(wall0 + wall)},
                                              'throttle': min(1.0, sim_t / 6.0)}, log)
    run = load_run(p)
    assert run.duration_s == pytest.approx(6.0, abs=0.02)
    assert 'driver/input' in run.meta['amphib_time_base']['note']
    drv = run.driver
    running = drv.t_s > 0.0
    assert drv.throttle[running] == pytest.approx(drv.t_s[running] / 6.0, abs=0.01)
    assert model_for_run(run).source == 'scenario recorded with the run (field_trial_ramp_entry)'


def test_a_batch_sim_run_is_diagnosed_and_matches_its_own_model(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`sim --batch` records the driver inputs it ran with and its scenario, so its run can
    be diagnosed (it could not: no driver/input topic), and against its own scenario nothing
    is missing (an 11 s breakpoint the sim applied one 1 ms step late made the replay depart
    at 10.6 s, 87x the noise floor of the noise-free odometry)."""
    root = Path(__file__).resolve().parents[3]
    sim = root / 'install' / 'amphib_dynamics' / 'lib' / 'amphib_dynamics' / 'sim'
    bag = tmp_path / 'batch.mcap'
    r = subprocess.run([str(sim), '--batch', str(root / 'src' / 'amphib_dynamics' / 'config'
                                                 / 'ramp_entry.yaml'),
                        '--duration', '25', '--record', str(bag)],
                       capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 0, r.stderr
    out = tmp_path / 'd.json'
    assert diagnose_main([str(bag), '--json', str(out)]) == 0
    d = json.loads(out.read_text())
    assert d['model_source'] == 'scenario recorded with the run (ramp_entry)'
    assert d['verdict']['missing_effect'] is None and not d['verdict']['unexplained']
    assert d['baseline']['metrics']['error'] <= 1.2, d['baseline']['metrics']
    # its odometry is exact: said so, and one noise unit (the floor) for metrics and JSON
    assert 'warning: no measurable noise on speed_mps, x_m' in capsys.readouterr().out
    x = d['baseline']['metrics']['per_channel']['x_m']
    assert x['sigma'] < 1e-4 and x['noise_unit'] == 1e-4
    assert x['e'] == pytest.approx(x['rms'] / x['noise_unit'])


def test_a_run_recorded_from_later_on_starts_from_its_first_sample(
        land_trials: dict[str, Path]) -> None:
    """The same air-drag trial recorded only from 10 s on: the test plan's start state (at
    rest at x = 0) is not where the record starts, so the replay starts from the first
    odometry sample and says so; the air drag is still found (from the planned start the
    verdict was "2424x the noise, outside the library")."""
    import dataclasses

    from amphib_rollid.vehicle.run import DriverTrack

    run = load_run(land_trials['air_drag'])
    k = int(np.searchsorted(run.t_s, 10.0))
    drv = run.driver
    j = max(int(np.searchsorted(drv.t_s, run.t_s[k], 'right')) - 1, 0)
    late = dataclasses.replace(
        run, t_s=run.t_s[k:] - run.t_s[k],
        channels={c: v[k:] for c, v in run.channels.items()}, y_m=run.y_m[k:],
        yaw_rad=run.yaw_rad[k:],
        driver=DriverTrack(t_s=np.maximum(drv.t_s[j:] - run.t_s[k], 0.0),
                           throttle=drv.throttle[j:], brake=drv.brake[j:],
                           steering=drv.steering[j:], mode=drv.mode[j:], gear=drv.gear[j:]))
    m = model_for_run(late)
    assert m.initial is None and 'started from the first odometry sample' in m.source
    assert model_for_run(run).initial is not None          # the full run starts as planned
    d = diagnose(late, m.params, m.initial, effects=['air_drag', 'bulldozing_resistance'])
    assert d.verdict['missing_effect'] == 'air_drag', d.verdict['summary']


def test_a_gap_in_the_driver_input_is_reported() -> None:
    from amphib_rollid.vehicle.run import input_gaps

    t = np.arange(0.0, 30.0, 0.02)
    assert input_gaps(t) == ''
    gap = t[(t < 20.0) | (t > 22.0)]
    words = input_gaps(gap)
    assert words.startswith('1 gap(s) in driver/input, the longest 2.04 s after t = 19.98 s')


# -- one sample set for the scores side by side ------------------------------------------
FIT_EVERY = 5    # Comparison's fit_every: the fitting stamps are every 5th odometry sample


def _json_keys(obj: object) -> list[str]:
    """Every key of a JSON tree."""
    if isinstance(obj, dict):
        return [k for k, v in obj.items() for k in (k, *_json_keys(v))]
    if isinstance(obj, list):
        return [k for v in obj for k in _json_keys(v)]
    return []


def test_the_ladders_error_chi2_and_bic_come_from_the_same_residuals(
        land_trials: dict[str, Path]) -> None:
    """Each step's error and per-phase errors are those of the residuals its chi^2 and BIC
    are counted on: the 1 ms run on the fitting stamps, where the coefficients are fitted
    and ΔBIC is counted (the error was the one on every sample)."""
    run = load_run(land_trials['air_drag'])
    m = model_for_run(run)
    lad = ladder(run, m.params, m.initial, manual=['air_drag'])
    meas = {c: run.channels[c][::FIT_EVERY] for c in CHANNELS}
    for step, tr in zip(lad.steps, lad.traces):
        res = residuals(meas, {c: tr.channels[c][::FIT_EVERY] for c in CHANNELS})
        z = {c: res[c] / noise_unit(c, lad.sigma[c]) for c in CHANNELS}
        chi2 = sum(float(np.sum(v * v)) for v in z.values())
        error = math.sqrt(float(np.mean([np.mean(v * v) for v in z.values()])))
        n = len(meas['x_m']) * len(CHANNELS)
        assert step.chi2 == pytest.approx(chi2, rel=1e-9)
        assert step.error == pytest.approx(error, rel=1e-9)
        assert step.chi2 == pytest.approx(n * step.error ** 2, rel=1e-9)
        k = sum(len(v) for v in step.coefs.values())
        assert step.bic == pytest.approx(chi2 + k * math.log(n), rel=1e-9)
    assert lad.steps[1].error < 0.5 * lad.steps[0].error


def test_the_baseline_json_holds_one_chi2_the_candidates_are_ranked_against(
        land_trials: dict[str, Path]) -> None:
    """The baseline of vehicle-diagnose's JSON has one chi^2 (it had two: the metrics' on
    every sample beside the ranking's on the fitting stamps): the one every candidate's
    Δchi^2 and ΔBIC start from, with the error and BIC of the same samples."""
    run = load_run(land_trials['air_drag'])
    m = model_for_run(run)
    d = diagnose(run, m.params, m.initial, effects=['air_drag', 'bulldozing_resistance'])
    base = json.loads(json.dumps(d.to_dict()))['baseline']
    assert _json_keys(base).count('chi2') == 1
    assert base['n'] == len(run.t_s[::FIT_EVERY]) * len(CHANNELS)
    assert base['chi2'] == pytest.approx(base['n'] * base['error'] ** 2, rel=1e-9)
    assert base['bic'] == base['chi2']           # the model as given: no coefficient
    for c in d.candidates:
        assert c.chi2 + c.delta_chi2 == pytest.approx(base['chi2'], rel=1e-12)
        assert c.error_fall == pytest.approx((base['error'] - c.error) / base['error'])
        assert c.chi2 == pytest.approx(base['n'] * c.error ** 2, rel=1e-9)


# -- namespaced recordings ---------------------------------------------------------------
def _recorded_in(src: Path, dst: Path, namespaces: list[str]) -> Path:
    """The recording ``src`` again with its topics in each of ``namespaces`` (a graph run
    with ``-r __ns:=/ns``): the same messages byte for byte, the same metadata."""
    from mcap.reader import make_reader

    from amphib_dynamics.mcap_bag import BagWriter, bag_metadata

    with open(src, 'rb') as f, BagWriter(dst, metadata=bag_metadata(src)) as w:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            assert schema is not None
            for ns in namespaces:
                topic = f'{ns}/{channel.topic.lstrip("/")}'
                w.add_topic(topic, schema.name)
                w.write(topic, message.data, message.log_time)
    return dst


def test_a_namespaced_recording_is_diagnosed_as_the_plain_one(
        land_trials: dict[str, Path], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """/rover1/vehicle/odom, /rover1/imu/data, /rover1/driver/input: the only namespace
    holding odometry is read, said in one line on stderr, and the diagnosis is the
    un-namespaced run's (the loader found only the un-namespaced names)."""
    plain = land_trials['air_drag']
    spaced = _recorded_in(plain, tmp_path / 'ns' / plain.name, ['/rover1'])
    given = load_run(spaced, 'rover1/')              # ns, /ns, /ns/: one namespace
    assert given.namespace == '/rover1'
    assert np.array_equal(given.channels['x_m'], load_run(plain).channels['x_m'])
    outs = []
    for path in (plain, spaced):
        out = tmp_path / f'{len(outs)}.json'
        assert diagnose_main([str(path), '--effects', 'air_drag', '--json', str(out)]) == 0
        outs.append(json.loads(out.read_text()))
        err = capsys.readouterr().err.strip()
        if path == spaced:
            assert err == ('rollid vehicle-diagnose: reading namespace /rover1 (the only one '
                           'holding vehicle/odom)')
        else:
            assert err == ''
    assert [d.pop('namespace') for d in outs] == ['/', '/rover1']
    assert outs[0] == outs[1]
    assert outs[1]['verdict']['missing_effect'] == 'air_drag'


@pytest.mark.parametrize('main', [diagnose_main, ladder_main])
@pytest.mark.parametrize('extra, fragments', [
    ([], ['vehicle/odom is recorded in 2 namespaces (/a, /b): choose one with --namespace']),
    (['--namespace', '/c'], ['no vehicle/odom topic in namespace /c',
                             'vehicle/odom is recorded in /a, /b: choose with --namespace']),
])
def test_an_ambiguous_or_wrong_namespace_is_refused_in_one_line(
        main: Callable[[list[str]], int], extra: list[str], fragments: list[str],
        land_trials: dict[str, Path], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    two = _recorded_in(land_trials['none'], tmp_path / 'two.mcap', ['/a', '/b'])
    rc = main([str(two), *extra])
    err = capsys.readouterr().err.strip()
    assert rc == 1
    assert len(err.splitlines()) == 1 and 'Traceback' not in err, err
    for f in fragments:
        assert f in err, err
    assert load_run(two, '/b').namespace == '/b'     # a namespace chosen: read


def test_a_namespace_given_for_an_un_namespaced_recording_is_refused(
        land_trials: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    assert ladder_main([str(land_trials['none']), '--namespace', 'rover1']) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert 'no vehicle/odom topic in namespace /rover1 (vehicle/odom is recorded in /:' in err
