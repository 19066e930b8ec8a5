"""``sim --batch``: the MCAP decodes with mcap_ros2's own decoder, right topics/counts/stamps."""

from __future__ import annotations

from collections import defaultdict
import math
from pathlib import Path
import subprocess

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest

from amphib_dynamics.nodes.sim import batch_main
from amphib_dynamics.scenario import default_scenario_path, load_scenario
from amphib_dynamics.vehicle import AmphibVehicle

ROOT = Path(__file__).resolve().parents[3]
CONFIG = ROOT / 'src' / 'amphib_dynamics' / 'config' / 'ramp_entry.yaml'
FAST = ['/clock', '/vehicle/odom', '/imu/data', '/vehicle/state', '/visual/pose']
FEEDS = ['/sound/cue', '/cockpit/instruments']


def _scenario_without_record(tmp_path: Path) -> Path:
    text = CONFIG.read_text().split('record:')[0]
    path = tmp_path / 'scen.yaml'
    path.write_text(text)
    return path


def _decode(path: Path) -> dict[str, list[tuple[int, object]]]:
    out: dict[str, list[tuple[int, object]]] = defaultdict(list)
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            assert channel.message_encoding == 'cdr'
            out[channel.topic].append((message.log_time, decoded))
    return out


def test_batch_mcap_has_all_topics_counts_and_sim_time_stamps(tmp_path: Path, capsys) -> None:
    out = tmp_path / 'run.mcap'
    duration = 3.0
    rc = batch_main(['--batch', str(_scenario_without_record(tmp_path)),
                     '--duration', str(duration), '--record', str(out)])
    assert rc == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith('sim --batch: ramp_entry:') and '\n' not in line
    msgs = _decode(out)
    assert sorted(msgs) == sorted([*FAST, *FEEDS, '/driver/input'])
    # the inputs it ran with: one message at 0 and one per later breakpoint, stamped then
    scen = load_scenario(_scenario_without_record(tmp_path))
    want = [(0.0, scen.driver.at(0.0))] + [(t, c) for t, c in scen.driver.breakpoints
                                           if 0.0 < t <= duration]
    got = msgs['/driver/input']
    assert [log for log, _ in got] == [int(round(t * 1e9)) for t, _ in want]
    assert [(m.throttle, m.brake) for _, m in got] == [
        pytest.approx((c.throttle, c.brake)) for _, c in want]
    n_fast = int(round(duration * 100)) + 1          # t = 0, 0.01, ..., 3.00
    for topic in FAST:
        assert len(msgs[topic]) == n_fast, topic
    for topic in FEEDS:
        assert len(msgs[topic]) == math.ceil(n_fast / 5), topic
    # sim-time stamps: log time == header stamp == k * 10 ms, and /clock agrees
    for topic in FAST[1:] + FEEDS:
        for k, (log_ns, m) in enumerate(msgs[topic]):
            st = m.header.stamp
            stamp_ns = st.sec * 1_000_000_000 + st.nanosec
            assert stamp_ns == log_ns
            step = 10_000_000 if topic in FAST else 50_000_000
            assert log_ns == k * step, topic
    clock = [m.clock.sec * 10**9 + m.clock.nanosec for _, m in msgs['/clock']]
    assert clock == [k * 10_000_000 for k in range(n_fast)]
    states = [m for _, m in msgs['/vehicle/state']]
    assert all(s.run_state == 1 and s.phase_name == 'LAND' for s in states)
    assert states[-1].sim_time == pytest.approx(duration)
    assert {m.header.frame_id for _, m in msgs['/imu/data']} == {'imu_link'}
    assert {m.child_frame_id for _, m in msgs['/vehicle/odom']} == {'base_link'}


def test_batch_runs_the_same_dynamics_as_the_vehicle(tmp_path: Path) -> None:
    """The batch output equals an independent AmphibVehicle run of the scenario's driver."""
    out = tmp_path / 'run.mcap'
    duration = 4.0
    scen = load_scenario(CONFIG)
    assert batch_main(['--batch', str(CONFIG), '--duration', str(duration),
                       '--record', str(out)]) == 0
    msgs = _decode(out)
    assert sorted(msgs) == sorted(['/driver/input', *('/' + t for t in scen.record_topics)])
    veh = AmphibVehicle(scen.params, scen.initial)
    dt = scen.params.solver.dt_s
    for _ in range(int(round(duration / dt))):
        veh.step(dt, scen.driver.at(veh.t_s))
    snap = veh.snapshot()
    odom = msgs['/vehicle/odom'][-1][1]
    assert odom.pose.pose.position.x == pytest.approx(snap.position_m[0], abs=1e-9)
    assert odom.pose.pose.position.x > scen.initial.x_m + 0.5      # it did drive
    imu = msgs['/imu/data'][-1][1]      # the MTi's white noise: 5.9 mm/s^2 (1 sigma)
    assert imu.linear_acceleration.x == pytest.approx(snap.specific_force_body_mps2[0],
                                                      abs=5 * 60e-6 * 9.80665 * 10.0)
    state = msgs['/vehicle/state'][-1][1]
    assert state.traction == pytest.approx(snap.forces.traction)


def test_bad_scenario_gives_one_line_and_exit_1(tmp_path: Path) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: x\nduration_s: 2\nbogus_key: 1\n')
    exe = ROOT / 'install' / 'amphib_dynamics' / 'lib' / 'amphib_dynamics' / 'sim'
    if not exe.exists():
        pytest.fail(f'{exe} not found: run scripts/setup.sh')
    res = subprocess.run([str(exe), '--batch', str(bad), '--record', str(tmp_path / 'o.mcap')],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and 'bogus_key' in lines[0], res.stderr
    assert 'Traceback' not in res.stderr


@pytest.mark.parametrize('name', ['sim', 'motion_cue'])
def test_help_into_a_pipe_closed_early_ends_quietly(name: str) -> None:
    """``sim --help | head -0``: the reader is gone before the help is written; exit 0 and
    no BrokenPipeError traceback (there was one)."""
    exe = ROOT / 'install' / 'amphib_dynamics' / 'lib' / 'amphib_dynamics' / name
    proc = subprocess.Popen([str(exe), '--help'], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    proc.stdout.close()                 # before the node has imported anything
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0 and 'Traceback' not in err, err


def test_bad_imu_seed_gives_one_line_and_exit_1(tmp_path: Path) -> None:
    exe = ROOT / 'install' / 'amphib_dynamics' / 'lib' / 'amphib_dynamics' / 'sim'
    res = subprocess.run([str(exe), '--batch', str(default_scenario_path()), '--duration', '1',
                          '--record', str(tmp_path / 'o.mcap'), '--imu-seed', '-3'],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and '--imu-seed -3' in lines[0], res.stderr


def test_sim_core_surfaces_engine_overspeed_in_cockpit_and_diagnostics() -> None:
    """The default run's overspeed (21.4-23.6 s, engine braking in 1st gear) reaches the
    cockpit warnings and the diagnostics status 'sim: vehicle'; the approach does not."""
    import threading  # noqa: PLC0415
    from types import SimpleNamespace  # noqa: PLC0415

    from diagnostic_msgs.msg import DiagnosticStatus  # noqa: PLC0415

    from amphib_dynamics.nodes.convert import diagnostic_name  # noqa: PLC0415
    from amphib_dynamics.nodes.sim import RUN_RUNNING, SimCore, SimNode  # noqa: PLC0415
    from amphib_dynamics.scenario import default_scenario  # noqa: PLC0415
    scen = default_scenario()
    core = SimCore(scen.params, scen.initial)
    node = SimpleNamespace(_lock=threading.RLock(), _core=core, _out_rate=100.0,
                           _diag_names={'vehicle': diagnostic_name('/sim', 'vehicle')})

    def until(t_s: float) -> tuple[list[str], DiagnosticStatus]:
        warnings: list[str] = []
        k = 0
        while core.vehicle.t_s < t_s - 1e-9:
            core.advance(10, scen.driver.at)
            k += 1
            for topic, msg in core.messages(RUN_RUNNING, k % 5 == 0):
                if topic == 'cockpit/instruments':
                    warnings += [w for w in msg.warnings if 'overspeed' in w]
        return warnings, SimNode._vehicle_status(node)  # type: ignore[arg-type]

    warnings, status = until(20.0)
    assert warnings == [] and status.level == DiagnosticStatus.OK
    assert status.name == 'sim: vehicle'
    warnings, status = until(23.0)
    assert warnings and status.level == DiagnosticStatus.WARN
    assert 'engine overspeed' in status.message
    values = {kv.key: kv.value for kv in status.values}
    assert float(values['engine_speed_peak_ratio']) > 1.3
    assert float(values['overspeed_s']) == pytest.approx(23.0 - 21.4, abs=0.1)


def test_batch_options_and_paths_are_refused_naming_what_is_wrong(tmp_path: Path,
                                                                 capsys) -> None:
    """``--rate 3`` said ``--rate must be 1..1000 Hz and --feeds-rate 0.1..rate`` (the
    default --feeds-rate 20 was wrong); a folder given for --record said ``exists``, a
    folder given for the scenario ``scenario: expected a mapping``. Nothing is written."""
    out = tmp_path / 'o.mcap'
    folder = tmp_path / 'adir'
    folder.mkdir()
    cases = [
        (['--batch', str(CONFIG), '--rate', '3'],
         '--feeds-rate 20 (its default): must be in 0.1 .. 3 Hz'),
        (['--batch', str(CONFIG), '--rate', '50', '--feeds-rate', '60'],
         '--feeds-rate 60: must be in 0.1 .. 50 Hz'),
        (['--batch', str(CONFIG), '--rate', '0.5'], '--rate 0.5: must be in 1 .. 1000 Hz'),
        (['--batch', str(folder)], f'scenario {folder}: is a directory'),
        (['--batch', str(tmp_path / 'missing.yaml')],
         f'scenario {tmp_path / "missing.yaml"}: no such file'),
    ]
    for args, says in cases:
        assert batch_main([*args, '--record', str(out)]) == 1, args
        err = capsys.readouterr().err.strip()
        assert err == f'sim --batch: {says}' or err.startswith(f'sim --batch: {says}'), err
        assert not out.exists()
    assert batch_main(['--batch', str(CONFIG), '--duration', '0.1', '--record',
                       str(folder)]) == 1
    assert capsys.readouterr().err.strip() == f'sim --batch: --record {folder}: is a directory'
    assert batch_main(['--batch', str(CONFIG), '--duration', '0.1', '--record',
                       str(tmp_path / 'nodir' / 'o.mcap')]) == 1
    assert 'folder' in capsys.readouterr().err and not (tmp_path / 'nodir').exists()


def test_batch_bag_is_chunked_by_simulation_time(tmp_path: Path) -> None:
    """A 3 s run is written in well under a second: 1-3 chunks when only wall time bounded
    them (any cut lost the whole run); now one per second of simulation time."""
    out = tmp_path / 'run.mcap'
    assert batch_main(['--batch', str(_scenario_without_record(tmp_path)), '--duration', '3',
                       '--record', str(out)]) == 0
    with open(out, 'rb') as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and len(summary.chunk_indexes) >= 3
    assert all(c.message_end_time - c.message_start_time < 1_000_000_000
               for c in summary.chunk_indexes)
