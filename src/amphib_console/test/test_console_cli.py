"""``console`` bad inputs: one line on stderr, exit 1, never a traceback; signals; the summary."""

from __future__ import annotations

import math
import os
from pathlib import Path
import select
import signal
import subprocess
import time
from types import SimpleNamespace

import pytest

from amphib_console.nodes.rosutil import Terminated, signals_deferred, stop_on_signals
from amphib_console.summary import RunSummary

ROOT = Path(__file__).resolve().parents[3]
CONSOLE = ROOT / 'install' / 'amphib_console' / 'lib' / 'amphib_console' / 'console'
SCENARIO = ROOT / 'src' / 'amphib_dynamics' / 'config' / 'ramp_entry.yaml'


def _console(env: dict[str, str], *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(CONSOLE), *args], capture_output=True, text=True, timeout=60,
                          env=env, check=False)


def _one_line_failure(r: subprocess.CompletedProcess[str]) -> str:
    assert r.returncode == 1, (r.returncode, r.stderr)
    assert 'Traceback' not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    return lines[0]


@pytest.fixture
def bad_scenarios(tmp_path: Path) -> dict[str, Path]:
    good = SCENARIO.read_text()
    unknown = tmp_path / 'unknown_key.yaml'
    unknown.write_text(good + 'turbo: true\n')
    unitless = tmp_path / 'unitless.yaml'
    unitless.write_text(good.replace('duration_s: 60.0', 'duration: 60.0'))
    broken = tmp_path / 'broken.yaml'
    broken.write_text('name: [unclosed\n')
    binary = tmp_path / 'binary.bin'
    binary.write_bytes(bytes(range(256)) * 16)     # 0x80 at offset 128: not UTF-8
    return {'unknown key': unknown, 'unit-less key': unitless, 'YAML syntax': broken,
            'not UTF-8': binary}


@pytest.mark.parametrize('verb', ['load', 'run'])
def test_bad_scenario_files_refused_before_reaching_the_sim(ros_env, bad_scenarios, verb,
                                                           tmp_path) -> None:
    for what, path in bad_scenarios.items():
        line = _one_line_failure(_console(ros_env, verb, str(path)))
        assert line.startswith(f'console {verb}: {path}'), (what, line)
    line = _one_line_failure(_console(ros_env, verb, str(bad_scenarios['not UTF-8'])))
    assert line.endswith('not UTF-8 text (byte 0x80 at offset 128)'), line
    line = _one_line_failure(_console(ros_env, verb, str(tmp_path / 'missing.yaml')))
    assert line == f'console {verb}: scenario {tmp_path / "missing.yaml"}: no such file', line


def test_run_outputs_refused_before_reaching_the_sim(ros_env, tmp_path) -> None:
    """An existing recording, or a --record / --summary-json path that cannot be written, is
    refused before anything is sent to the sim (no sim runs here: the old order waited for
    it, then would RESET and LOAD it, and checked the summary path after the whole run)."""
    existing = tmp_path / 'run.mcap'
    existing.write_bytes(b'keep me')
    blocker = tmp_path / 'file'
    blocker.write_text('')
    for extra, want in ((['--record', str(existing)], 'exists; refusing to overwrite'),
                        (['--record', str(blocker / 'x.mcap')], f'{blocker} is not a folder'),
                        (['--no-record', '--summary-json', str(blocker / 's.json')],
                         '--summary-json')):
        t0 = time.monotonic()
        line = _one_line_failure(_console(ros_env, '--timeout', '20', 'run', str(SCENARIO),
                                          *extra))
        assert want in line, line
        assert time.monotonic() - t0 < 15.0      # not after waiting for a sim
    assert existing.read_bytes() == b'keep me'


def test_no_sim_running_is_one_line_naming_the_service(ros_env) -> None:
    for verb in ('start', 'pause', 'status'):
        line = _one_line_failure(_console(ros_env, '--timeout', '1', verb))
        assert 'sim' in line
    line = _one_line_failure(_console(ros_env, '--timeout', '1', 'set', 'vehicle.mass_kg=1'))
    assert 'no sim answering' in line


def test_malformed_arguments(ros_env) -> None:
    _one_line_failure(_console(ros_env, '--timeout', '1', 'set', 'no_equals_sign'))
    _one_line_failure(_console(ros_env, '--timeout', '0', 'start'))
    _one_line_failure(_console(ros_env, '--timeout', '1', 'run', str(SCENARIO),
                               '--duration', '-1'))


@pytest.mark.parametrize('bad', ['inf', 'nan', '-1', '3601'])
def test_timeout_outside_its_range_is_refused(ros_env, bad: str) -> None:
    """``--timeout inf`` once waited for ever (deaf to SIGTERM); nan is no duration."""
    line = _one_line_failure(_console(ros_env, '--timeout', bad, 'status'))
    assert line == f'console: --timeout {bad}: must be in (0, 3600] s', line


def test_bad_node_and_topic_names_are_refused_before_ros(ros_env, tmp_path) -> None:
    """A bad --sim-node was a traceback (InvalidServiceNameException); a bad topic to record
    reached the sim (RESET, LOAD) before the recorder child died of it."""
    for bad in ('bad name!', '', '//sim', '2sim'):
        line = _one_line_failure(_console(ros_env, '--timeout', '1', '--sim-node', bad,
                                          'status'))
        assert line.startswith(f'console: --sim-node {bad!r}: not a valid node name'), line
    line = _one_line_failure(_console(ros_env, '--timeout', '1', 'run', str(SCENARIO),
                                      '--topics', 'vehicle/state', 'bad topic!'))
    assert line.startswith("console run: --topics 'bad topic!': not a valid topic name"), line
    scen = tmp_path / 'bad_record_topics.yaml'
    text = SCENARIO.read_text()
    assert 'topics: [vehicle/state, ' in text
    scen.write_text(text.replace('topics: [vehicle/state, ', "topics: ['imu//data', "))
    line = _one_line_failure(_console(ros_env, '--timeout', '1', 'run', str(scen)))
    assert line.startswith(f"console run: {scen}: record.topics 'imu//data': not a valid"), line


def _wait_for_node(domain_id: int, name: str, timeout_s: float) -> None:
    """Until a node called ``name`` is on the graph of ``domain_id`` (a process is up)."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node('sigterm_probe', context=ctx)
    try:
        deadline = time.monotonic() + timeout_s
        while name not in node.get_node_names():
            if time.monotonic() > deadline:
                pytest.fail(f'timed out after {timeout_s} s waiting for node {name}')
            time.sleep(0.05)
    finally:
        node.destroy_node()
        ctx.try_shutdown()


@pytest.mark.parametrize('verb', ['status', 'start'])
def test_sigterm_ends_a_wait_for_the_sim_at_once_in_one_line(ros_env, verb) -> None:
    """SIGTERM while waiting (for vehicle/state, for the sim/command service) ends the
    console within seconds, not at the end of --timeout, with one line and no traceback."""
    proc = subprocess.Popen([str(CONSOLE), '--timeout', '60', verb], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        _wait_for_node(int(ros_env['ROS_DOMAIN_ID']), 'console', 30.0)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=10)
        dt = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    assert proc.returncode == 128 + signal.SIGTERM, (proc.returncode, err)
    assert err.strip() == 'console: stopped by SIGTERM', err
    assert dt < 5.0, dt


def _state(t: float, phase: str, run: int = 1, **forces: float) -> SimpleNamespace:
    base = dict.fromkeys(('traction', 'traction_demand', 'adhesion_limit',
                          'bulldozing_resistance', 'compaction_resistance', 'air_drag',
                          'grade_force', 'buoyancy', 'ground_support', 'wave_force',
                          'water_resistance', 'thrust'), 0.0)
    base.update(roll=0.0, pitch=0.0)
    base.update(forces)
    return SimpleNamespace(run_state=run, sim_time=t, phase_name=phase, speed=t / 10, **base)


def test_summary_phases_peaks_and_platform_usage() -> None:
    s = RunSummary()
    s.add_state(_state(0.0, 'LAND', run=0, traction=9e9))      # idle: ignored
    s.add_state(_state(0.5, 'LAND', traction=1000.0, grade_force=-300.0))
    s.add_state(_state(1.0, 'RAMP_STAGE1', traction=800.0, grade_force=-500.0))
    s.add_state(_state(2.0, 'AFLOAT', buoyancy=2e5))
    s.add_state(_state(3.0, 'LAND'))
    for usage, lim in ((0.1, False), (0.7, True), (0.3, False)):
        s.add_cue(SimpleNamespace(workspace_usage=usage, limited=lim, stale=False))
    assert s.phases == {'LAND': 0.5, 'RAMP_STAGE1': 1.0, 'AFLOAT': 2.0}
    assert s.peak_forces_n['traction'] == 1000.0
    assert s.peak_forces_n['grade_force'] == 500.0
    assert s.peak_forces_n['buoyancy'] == 2e5
    assert s.max_speed_mps == pytest.approx(0.3)
    assert (s.cue_max_usage, s.cue_limited, s.cue_count) == (0.7, 1, 3)
    text = '\n'.join(s.lines())
    assert 'LAND at 0.50 s, RAMP_STAGE1 at 1.00 s, AFLOAT at 2.00 s' in text
    assert 'max workspace usage 70.0 %' in text


def test_summary_gives_peak_roll_and_pitch_in_deg_with_their_times() -> None:
    """Truth: roll -A sin(pi t / T) (peak |roll| A at T/2, on the left side down), pitch
    B t / T (peak B at T), sampled at 100 Hz while RUNNING; a larger heel while IDLE and a
    larger pitch while PAUSED do not count. The text and the JSON give them in deg."""
    a_rad, b_rad, period = 0.1, math.radians(2.0), 4.0
    s = RunSummary()
    s.add_state(_state(0.0, 'AFLOAT', run=0, roll=0.4))
    for i in range(401):
        t = i / 100
        s.add_state(_state(t, 'AFLOAT', roll=-a_rad * math.sin(math.pi * t / period),
                           pitch=b_rad * t / period))
    s.add_state(_state(4.0, 'AFLOAT', run=2, pitch=0.3))
    assert s.peak_angles_deg == pytest.approx({'roll': math.degrees(a_rad), 'pitch': 2.0})
    assert s.peak_angle_times_s == {'roll': period / 2, 'pitch': period}
    d = s.to_dict()
    assert d['peak_angles_deg'] == s.peak_angles_deg
    assert d['peak_angle_times_s'] == s.peak_angle_times_s
    assert f'peak angles (deg): |roll| {math.degrees(a_rad):.2f} at 2.00 s, |pitch| 2.00 at ' \
        '4.00 s' in s.lines(), s.lines()


def test_status_line_shows_roll_beside_pitch_in_deg_with_rep103_signs(ros) -> None:
    """A vehicle heeled left side down (roll < 0) and bow up (pitch < 0, REP-103): both in
    deg, signed, side by side (the line showed pitch only, in rad)."""
    from amphib_console.nodes.console import ConsoleNode  # noqa: PLC0415
    from amphib_msgs.msg import VehicleState  # noqa: PLC0415

    node = ros.add(ConsoleNode(context=ros.context))
    roll, pitch = -0.0873, -0.05
    with node.lock:
        node.state = VehicleState(phase_name='AFLOAT', roll=roll, pitch=pitch)
        node.state_wall = time.monotonic()
    line = node.status_line()
    assert f'roll={math.degrees(roll):+6.2f} deg pitch={math.degrees(pitch):+6.2f} deg' in line
    assert 'roll= -5.00 deg pitch= -2.86 deg' in line, line


def test_no_sim_message_names_the_ros_domain(ros_env, monkeypatch) -> None:
    """Two terminals in different domains cannot find each other: the message says which
    domain this console is in (it said only "this ROS domain"); unset is domain 0."""
    domain = ros_env['ROS_DOMAIN_ID']
    want = f'ROS_DOMAIN_ID={domain} here: start sim with the same ROS_DOMAIN_ID'
    line = _one_line_failure(_console(ros_env, '--timeout', '1', 'status'))
    assert line == ('console status: no vehicle/state from a sim within 1 s (is `sim` '
                    f'running in this ROS domain? {want})'), line
    line = _one_line_failure(_console(ros_env, '--timeout', '1', 'start'))
    assert line.startswith('console start: sim/command: no sim answering within 1 s') \
        and line.endswith(f'{want})'), line
    from amphib_console.nodes.console import not_in_domain  # noqa: PLC0415
    monkeypatch.delenv('ROS_DOMAIN_ID')
    assert 'ROS_DOMAIN_ID=0 (unset) here' in not_in_domain()


@pytest.mark.parametrize('sig, exc', [(signal.SIGINT, KeyboardInterrupt),
                                      (signal.SIGTERM, Terminated)])
def test_signals_deferred_holds_a_signal_until_the_clean_up_is_done(sig, exc) -> None:
    """Inside the block a signal changes nothing; on leaving, the handlers in force before
    are back and a held signal raises what its handler raises; an exception leaving the
    block, or raise_held=False, drops it (the process is already stopping)."""
    before = signal.getsignal(signal.SIGTERM)
    stop_on_signals()
    try:
        done = []
        with pytest.raises(exc):
            with signals_deferred():
                os.kill(os.getpid(), sig)
                time.sleep(0.05)          # the handler has run (main thread, bytecode edge)
                done.append(1)
        assert done == [1]
        with pytest.raises(ValueError):
            with signals_deferred():
                os.kill(os.getpid(), sig)
                time.sleep(0.05)
                raise ValueError('clean-up failed')
        with signals_deferred(raise_held=False):
            os.kill(os.getpid(), sig)
            time.sleep(0.05)
        with pytest.raises(exc):          # the old handlers are back
            os.kill(os.getpid(), sig)
            time.sleep(0.05)
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, before)


def test_piped_commands_each_run_as_they_arrive(ros_env) -> None:
    """Two commands in one write to the interactive console's stdin both run at once, with
    the pipe still open (a buffered readline after select held the second back until the
    next write: a piped 'pause' ran 6 s late); end of input ends the console, exit 0."""
    proc = subprocess.Popen([str(CONSOLE)], env=ros_env, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    assert proc.stdin is not None and proc.stdout is not None
    try:
        proc.stdin.write(b'help\nhelp\n')
        proc.stdin.flush()
        out = b''
        deadline = time.monotonic() + 20.0
        while out.count(b'\ncommands:') < 2 and time.monotonic() < deadline:
            ready, _, _ = select.select([proc.stdout], [], [], 0.2)
            if ready:
                out += os.read(proc.stdout.fileno(), 65536)
        assert out.count(b'\ncommands:') == 2, out
        proc.stdin.close()
        assert proc.wait(20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)


def test_a_one_line_scenario_that_looks_like_a_path_is_read_as_yaml(ros_env, tmp_path
                                                                    ) -> None:
    """A scenario file holding only ``name: x.yaml`` (no newline) is YAML text, not a path
    to open (it was: FileNotFoundError traceback in load, run and record --scenario)."""
    f = tmp_path / 'one_line.yaml'
    f.write_text('name: x.yaml')
    line = _one_line_failure(_console(ros_env, '--timeout', '1', 'run', str(f), '--no-record'))
    assert 'no sim answering' in line, line     # valid: it got as far as the sim


def test_run_outputs_are_tried_not_guessed(tmp_path: Path) -> None:
    """``--summary-json /proc/x.json`` passed the up-front check (``os.access`` says yes to
    root) and failed after the whole run; a folder given for --record said ``exists``; a
    missing folder was created silently (``/nonexistent/`` as root). In process: no sim."""
    from amphib_console.errors import ConsoleError  # noqa: PLC0415
    from amphib_console.nodes.console import run_outputs  # noqa: PLC0415

    scen = SimpleNamespace(name='s')
    folder = tmp_path / 'adir'
    folder.mkdir()

    def refused(**kw: object) -> str:
        args = SimpleNamespace(**{'summary_json': None, 'no_record': False, 'record': None,
                                  **kw})
        with pytest.raises(ConsoleError) as err:
            run_outputs(args, scen)  # type: ignore[arg-type]
        return str(err.value)

    assert refused(summary_json='/proc/amphib_x.json', no_record=True).startswith(
        'console run: --summary-json /proc/amphib_x.json: cannot create')
    assert refused(record=str(folder)) == f'console run: --record {folder}: is a directory'
    assert refused(record=str(tmp_path / 'nodir' / 'r.mcap')) == (
        f'console run: --record {tmp_path / "nodir" / "r.mcap"}: folder '
        f'{tmp_path / "nodir"} does not exist')
    assert not (tmp_path / 'nodir').exists()
    summary = tmp_path / 's.json'
    summary.write_text('{}')                   # a report: replaced, not refused
    args = SimpleNamespace(summary_json=str(summary), no_record=False,
                           record=str(tmp_path / 'r.mcap'))
    assert run_outputs(args, scen) == tmp_path / 'r.mcap'  # type: ignore[arg-type]
    assert summary.read_text() == '{}' and not (tmp_path / 'r.mcap').exists()


def test_summary_write_error_names_the_file() -> None:
    """A write that fails (``/dev/full``) carries no file name: ``No space left on device``."""
    from amphib_console.errors import ConsoleError  # noqa: PLC0415
    from amphib_console.nodes.console import write_summary  # noqa: PLC0415

    with pytest.raises(ConsoleError) as err:
        write_summary('/dev/full', {'a': 1}, Path('run.mcap'))
    assert str(err.value) == ('console run: --summary-json /dev/full: write failed (No space '
                              'left on device) (the recording run.mcap is complete)')


def test_the_recorder_child_gets_the_consoles_namespace_remaps_and_sim_time() -> None:
    """``console run ... --ros-args -r __ns:=/veh1`` started ``record`` without the
    console's ROS arguments: it sat in ``/`` and recorded 0 messages of a run in /veh1."""
    from amphib_console.nodes.rosutil import child_ros_args, remap_rules  # noqa: PLC0415

    argv = ['console', 'run', 'S.yaml', '--record', 'x.mcap', '--ros-args', '-r',
            '__ns:=/veh1', '--remap', 'imu/data:=/my/imu', '-p', 'use_sim_time:=true',
            '--params-file', 'p.yaml', '-r', 'console:__node:=desk', '-r', 'console:a:=b',
            '-r', 'record:c:=d', '--', '--summary-json', 's.json']
    rules = remap_rules(argv)
    assert rules == ['__ns:=/veh1', 'imu/data:=/my/imu', 'console:__node:=desk',
                     'console:a:=b', 'record:c:=d']
    # the namespace as resolved (the sim's), the plain rules, the console's own rules as
    # plain ones, another node's as they are; never the console's name (two nodes of one
    # name) nor its __ns rule (the namespace given stands for it)
    assert child_ros_args(rules, 'console', '/veh1', True) == [
        '--ros-args', '-r', '__ns:=/veh1', '-r', 'imu/data:=/my/imu', '-r', 'a:=b',
        '-r', 'record:c:=d', '-p', 'use_sim_time:=true']
    assert child_ros_args([], 'console', '/', False) == ['--ros-args', '-r', '__ns:=/']


def test_console_resolves_the_sims_names_in_the_sims_namespace(ros) -> None:
    """``--sim-node /veh1/sim``: the command service, vehicle/state, motion/cue and
    driver/input are the sim's, in /veh1 (they were resolved in the console's own
    namespace: ``status`` and ``start`` failed while ``set`` worked)."""
    from amphib_console.nodes.console import ConsoleNode  # noqa: PLC0415

    node = ros.add(ConsoleNode('/veh1/sim', context=ros.context))
    assert node._cmd.srv_name == '/veh1/sim/command'
    assert node.driver_pub.topic_name == '/veh1/driver/input'
    assert {'/veh1/vehicle/state', '/veh1/motion/cue'} <= {
        s.topic_name for s in node.subscriptions}
    # the default sim is the console's neighbour, in the console's namespace
    cab = ros.add(ConsoleNode(context=ros.context, namespace='/cab'))
    assert cab.sim_namespace == '/cab' and cab._cmd.srv_name == '/cab/sim/command'
    assert '/cab/vehicle/state' in {s.topic_name for s in cab.subscriptions}


def test_console_takes_the_timing_of_its_own_sim_from_the_shared_diagnostics(ros) -> None:
    """/diagnostics is absolute, shared by every sim: the console's status takes the status
    named after its sim's full name (it took any status with 'timing' in its name)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: PLC0415

    from amphib_console.nodes.console import ConsoleNode  # noqa: PLC0415

    def status(name: str, rtf: str) -> DiagnosticStatus:
        return DiagnosticStatus(name=name, values=[KeyValue(key='rtf', value=rtf)])

    node = ros.add(ConsoleNode('/veh1/sim', context=ros.context))
    assert '/diagnostics' in {s.topic_name for s in node.subscriptions}
    node._on_diag(DiagnosticArray(status=[status('/veh1/sim: timing', '1.00'),
                                          status('/veh2/sim: timing', '0.50'),
                                          status('sim: timing', '0.25')]))
    assert node.diag == {'rtf': '1.00'}
    root = ros.add(ConsoleNode(context=ros.context))
    root._on_diag(DiagnosticArray(status=[status('/veh1/sim: timing', '1.00'),
                                          status('sim: timing', '0.25')]))
    assert root.diag == {'rtf': '0.25'}


def _console_spun(ros, *args: str) -> subprocess.CompletedProcess[str]:
    """``console ARGS`` in the in-process domain, ``ros`` spun meanwhile (its nodes answer)."""
    proc = subprocess.Popen([str(CONSOLE), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        ros.spin_until(lambda: proc.poll() is not None, 60.0, f'console {" ".join(args)}')
    finally:
        if proc.poll() is None:
            proc.kill()
    out, err = proc.communicate()
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def test_console_finds_a_sim_in_another_namespace(ros) -> None:
    """A sim (here its command service and vehicle/state) in /veh1: ``--sim-node
    /veh1/sim`` reaches it for ``start`` and ``status`` (they waited for /sim/command and
    /vehicle/state), and without it the refusal says where the sim is and what to type."""
    from rclpy.node import Node  # noqa: PLC0415

    from amphib_msgs.msg import VehicleState  # noqa: PLC0415
    from amphib_msgs.srv import SimCommand  # noqa: PLC0415

    sim = ros.add(Node('sim', namespace='/veh1', context=ros.context))

    def answer(_req: SimCommand.Request, res: SimCommand.Response) -> SimCommand.Response:
        res.success, res.reason, res.run_state = True, 'started', VehicleState.RUN_RUNNING
        return res
    sim.create_service(SimCommand, 'sim/command', answer)
    state = sim.create_publisher(VehicleState, 'vehicle/state', 10)
    sim.create_timer(0.05, lambda: state.publish(VehicleState(phase_name='LAND')))

    hint = 'one runs as /veh1/sim: use --sim-node /veh1/sim or --ros-args -r __ns:=/veh1'
    line = _one_line_failure(_console_spun(ros, '--timeout', '5', 'start'))
    assert line == f'console start: sim/command: no sim in / answering within 5 s; {hint}', line
    line = _one_line_failure(_console_spun(ros, '--timeout', '5', 'status'))
    assert line == f'console status: no vehicle/state from a sim in / within 5 s; {hint}', line
    r = _console_spun(ros, '--timeout', '20', '--sim-node', '/veh1/sim', 'start')
    assert r.returncode == 0 and 'console start: started [RUNNING' in r.stdout, r
    r = _console_spun(ros, '--timeout', '20', '--sim-node', '/veh1/sim', 'status')
    assert r.returncode == 0 and r.stdout.startswith('IDLE') and 'LAND' in r.stdout, r
    r = _console_spun(ros, '--timeout', '20', 'start', '--ros-args', '-r', '__ns:=/veh1')
    assert r.returncode == 0, r
