"""The whole graph as real processes over loopback DDS: sim + motion_cue + console (+ record).

- console commands (CLI processes) change the sim's state; refusals are one line, exit 1,
  and the sim keeps running;
- parameters set through the ROS parameter services take effect or are rejected with a
  reason;
- START / PAUSE take effect in < 100 ms (first vehicle/state showing the new run state);
- the console survives the sim restarting (same client node re-discovers the service);
- ``console run`` records the run; the MCAP decodes with the ``mcap`` reader and the
  ``mcap_ros2`` decoder, and holds every message the sim published while recording:
  per diagnostics window, the recorded count equals the sim's own ``outputs`` counter, the
  five 100 Hz topics hold the same output instants, and ``driver/input`` holds exactly what
  the console published;
- a ``console run`` stopped by Ctrl-C or SIGTERM leaves the sim paused and the recording
  finished, even when the signal comes twice.
"""

from __future__ import annotations

from collections.abc import Callable
import json
from pathlib import Path
import signal
import statistics
import subprocess
import threading
import time

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from amphib_console.nodes.console import ConsoleNode
from amphib_msgs.msg import VehicleState

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / 'src' / 'amphib_dynamics' / 'config' / 'ramp_entry.yaml'
FAST = ('/clock', '/vehicle/odom', '/imu/data', '/vehicle/state', '/visual/pose')
ALL_TOPICS = ('/clock', 'vehicle/odom', 'imu/data', 'vehicle/state', 'visual/pose',
              'sound/cue', 'cockpit/instruments', '/diagnostics', 'driver/input', 'motion/cue')


class Probe:
    """The console's own client node, in process, spun in a background thread."""

    def __init__(self, domain_id: int):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = ConsoleNode(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.events: list[tuple[float, int, float]] = []   # (wall, run_state, sim_time)
        self.node.state_listeners.append(
            lambda m: self.events.append((time.monotonic(), m.run_state, m.sim_time)))
        self._spinning = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        # spin_once in a loop that close() ends before the context's shutdown: a shutdown
        # under a spin() in progress could meet it building its wait set (RCLError "the
        # given context is not valid" in this thread, a CI run's warning), not only as the
        # ExternalShutdownException spin() raises between waits
        try:
            while self._spinning and self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:   # the context shut down at teardown
            pass

    def close(self) -> None:
        self._spinning = False
        self._thread.join(5)
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def wait(self, pred: Callable[[], bool], timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not pred():
            if time.monotonic() > deadline:
                pytest.fail(f'timed out after {timeout_s} s waiting for {what}')
            time.sleep(0.01)

    def run_state(self) -> int | None:
        s = self.node.state
        return None if s is None else int(s.run_state)

    def effect_latency(self, cmd: str, want: int) -> float:
        """Wall time from sending ``cmd`` to the first vehicle/state in run state ``want``."""
        n0 = len(self.events)
        t0 = time.monotonic()
        ok, reason, state, _ = self.node.command(cmd)
        assert ok and state == want, reason
        self.wait(lambda: any(e[1] == want for e in self.events[n0:]), 5.0, f'{cmd} seen')
        return next(e[0] for e in self.events[n0:] if e[1] == want) - t0


@pytest.fixture
def probe(ros_env):
    p = Probe(int(ros_env['ROS_DOMAIN_ID']))
    yield p
    p.close()


def _wait_exit(proc, timeout_s: float) -> int:
    proc.popen.wait(timeout_s)
    return proc.popen.returncode


def _one_line_refusal(proc) -> str:
    assert _wait_exit(proc, 60) == 1, proc.stderr
    err = proc.stderr.strip()
    assert 'Traceback' not in err and len(err.splitlines()) == 1, err
    return err


def test_console_commands_parameters_latency_and_sim_restart(launch, probe, ros_env) -> None:
    probe_env = ros_env
    sim = launch('amphib_dynamics', 'sim')
    launch('amphib_dynamics', 'motion_cue')
    probe.wait(lambda: probe.node.state is not None, 30, 'vehicle/state from the sim')
    assert probe.run_state() == VehicleState.RUN_IDLE

    # one-shot status: the timing (1 Hz diagnostics) and the platform usage are in the line
    # (it printed on the first vehicle/state, before them)
    status = launch('amphib_console', 'console', 'status')
    assert _wait_exit(status, 60) == 0, status.stderr
    assert 'IDLE' in status.stdout and 'rtf=' in status.stdout and 'platform' in status.stdout

    # CLI commands change the sim's state
    start = launch('amphib_console', 'console', 'start')
    assert _wait_exit(start, 60) == 0, start.stderr
    probe.wait(lambda: probe.run_state() == VehicleState.RUN_RUNNING, 5, 'RUNNING')
    line = _one_line_refusal(launch('amphib_console', 'console', 'resume'))
    assert 'refused' in line and 'not PAUSED' in line
    assert sim.popen.poll() is None, 'a refusal must not stop the sim'
    t_before = probe.node.state.sim_time
    probe.wait(lambda: probe.node.state.sim_time > t_before + 0.05, 5, 'sim still running')

    # parameters through the parameter services: rejected with a reason / taken
    line = _one_line_refusal(launch('amphib_console', 'console', 'set', 'vehicle.mass_kg=-5'))
    assert 'vehicle.mass_kg' in line and 'rejected' in line
    reset = launch('amphib_console', 'console', 'reset')
    assert _wait_exit(reset, 60) == 0, reset.stderr
    probe.wait(lambda: probe.run_state() == VehicleState.RUN_IDLE, 5, 'IDLE after reset')
    old = probe.node.get_sim_parameters(['vehicle.mass_kg'])['vehicle.mass_kg'].double_value
    new = old * 1.1
    ok, reason = probe.node.set_sim_parameters({'vehicle.mass_kg': str(new)})
    assert ok, reason
    got = probe.node.get_sim_parameters(['vehicle.mass_kg'])['vehicle.mass_kg'].double_value
    assert got == pytest.approx(new)

    # start / stop take effect in < 100 ms (a connected console: one warm-up round trip)
    probe.node.command('reset')
    starts, stops = [], []
    for _ in range(3):
        starts.append(probe.effect_latency('start', VehicleState.RUN_RUNNING))
        stops.append(probe.effect_latency('pause', VehicleState.RUN_PAUSED))
        probe.node.command('reset')
    print(f'start latency ms: {[round(x * 1e3, 1) for x in starts]}, '
          f'pause latency ms: {[round(x * 1e3, 1) for x in stops]}')
    assert statistics.median(starts) < 0.100 and statistics.median(stops) < 0.100
    assert max(starts + stops) < 0.250

    # the interactive console: typed commands on stdin, answers on stdout
    console_exe = ROOT / 'install' / 'amphib_console' / 'lib' / 'amphib_console' / 'console'
    inter = subprocess.run([str(console_exe)], input='start\nresume\npause\nstatus\nquit\n',
                           capture_output=True, text=True, timeout=60, env=probe_env,
                           check=False)
    assert inter.returncode == 0, inter.stderr
    said = inter.stdout
    assert 'start: started: RUNNING' in said and 'resume: refused' in said, said
    assert 'pause: paused at' in said and 'PAUSED' in said.splitlines()[-1], said
    assert probe.run_state() == VehicleState.RUN_PAUSED
    probe.node.command('reset')

    # the sim restarts; the same console client finds it again
    assert sim.stop() == 0
    sim2 = launch('amphib_dynamics', 'sim')
    n0 = len(probe.events)
    probe.wait(lambda: len(probe.events) > n0 + 5, 30, 'state from the restarted sim')
    ok, reason, state, _ = probe.node.command('start', timeout_s=30)
    assert ok and state == VehicleState.RUN_RUNNING, reason
    ex = launch('amphib_console', 'console', 'exit')
    assert _wait_exit(ex, 60) == 0, ex.stderr
    assert _wait_exit(sim2, 30) == 0


_FAKE_SIM = """
import sys
import time
import rclpy
from rclpy.node import Node
from amphib_msgs.srv import SimCommand
rclpy.init()
node = Node('sim')
def on_command(req, res):
    if req.command == SimCommand.Request.EXIT and sys.argv[1] == 'dies':
        raise SystemExit(0)          # leaves the graph cleanly, the reply never sent
    if req.command == SimCommand.Request.EXIT:
        time.sleep(60)               # stays up and does not answer
    res.success, res.reason = True, 'ok'
    return res
node.create_service(SimCommand, 'sim/command', on_command)
try:
    rclpy.spin(node)
except SystemExit:
    pass
finally:
    node.destroy_node()
    rclpy.try_shutdown()
"""


def test_console_exit_is_done_when_the_sim_leaves_without_its_reply(ros_env, tmp_path) -> None:
    """A sim that shuts down as it answers EXIT can take the reply with it (the demo's
    `console exit` once waited its 10 s for it, the sim long gone): the console takes the
    sim leaving the graph as done. A sim that stays and never answers is still an error."""
    import sys
    for mode, want in (('dies', 0), ('silent', 1)):
        fake = subprocess.Popen([sys.executable, '-c', _FAKE_SIM, mode], env=ros_env,
                                stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            console = str(ROOT / 'install' / 'amphib_console' / 'lib' / 'amphib_console' /
                          'console')
            t0 = time.monotonic()
            ex = subprocess.run([console, '--timeout', '5', 'exit'], env=ros_env,
                                capture_output=True, text=True, timeout=60)
            dt = time.monotonic() - t0
            assert ex.returncode == want, (mode, ex.stdout, ex.stderr)
            if want == 0:
                assert 'left the graph' in ex.stdout and dt < 4.5, (ex.stdout, dt)
                assert fake.wait(10) == 0
            else:
                lines = [ln for ln in ex.stderr.splitlines() if ln.strip()]
                assert len(lines) == 1 and 'no answer within 5 s' in lines[0], ex.stderr
                assert fake.poll() is None
        finally:
            if fake.poll() is None:
                fake.kill()
                fake.wait(5)


def _short_scenario(tmp_path: Path) -> Path:
    """ramp_entry starting 3 m before the crest at 2 m/s: on the ramp within a few s."""
    text = SCENARIO.read_text().replace(
        'initial: {x_m: 0.0, y_m: 0.0, yaw_rad: 0.0, speed_mps: 0.0}',
        'initial: {x_m: 27.0, y_m: 0.0, yaw_rad: 0.0, speed_mps: 2.0}')
    assert 'x_m: 27.0' in text
    path = tmp_path / 'short.yaml'
    path.write_text(text.replace('duration_s: 60.0', 'duration_s: 5.0'))
    return path


def test_console_run_records_every_published_message(launch, probe, tmp_path) -> None:
    launch('amphib_dynamics', 'sim')
    launch('amphib_dynamics', 'motion_cue')
    probe.wait(lambda: probe.node.state is not None and probe.node.cue is not None, 30,
               'vehicle/state and motion/cue')
    bag = tmp_path / 'run.mcap'
    summary_path = tmp_path / 'summary.json'
    run = launch('amphib_console', 'console', '--timeout', '20', 'run',
                 str(_short_scenario(tmp_path)), '--record', str(bag), '--topics', *ALL_TOPICS,
                 '--summary-json', str(summary_path))
    assert _wait_exit(run, 120) == 0, run.stderr
    out = run.stdout
    assert 'phases reached:' in out and str(bag) in out
    summary = json.loads(summary_path.read_text())
    assert summary['last_sim_time_s'] >= 5.0
    assert 'RAMP_STAGE1' in summary['phases'], summary['phases']

    with open(bag, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        s = reader.get_summary()
        assert {c.topic for c in s.channels.values()} >= {t if t.startswith('/') else '/' + t
                                                          for t in ALL_TOPICS}
        assert all(sc.encoding == 'ros2msg' for sc in s.schemas.values())
        assert all(c.message_encoding == 'cdr' and 'offered_qos_profiles' in c.metadata
                   for c in s.channels.values())
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        msgs: dict[str, list] = {}
        for _, ch, m, dec in reader.iter_decoded_messages(log_time_order=True):
            msgs.setdefault(ch.topic, []).append((m.log_time, m.publish_time, dec))
    assert meta['amphib_run']['scenario'] == 'ramp_entry'
    assert meta['amphib_run']['seed'] == '0' and meta['amphib_run']['software_version']
    assert 'driver' in meta['amphib_scenario']['yaml']

    # 1. driver/input: exactly what the console published, stamped in simulation time like
    #    every sim topic (it carried the wall clock, 1.8e9 s away from the odometry)
    assert len(msgs['/driver/input']) == summary['console_counts']['driver/input'] > 0
    drv_t = [d.header.stamp.sec + 1e-9 * d.header.stamp.nanosec
             for _, _, d in msgs['/driver/input']]
    assert 0.0 <= min(drv_t) and max(drv_t) <= summary['last_sim_time_s'] + 0.1, drv_t[-3:]

    # 2. per diagnostics window, recorded outputs == the sim's own counter (+-1 at the
    #    window edges: the two topics reach the recorder through separate readers)
    diags = [(t, {kv.key: kv.value for kv in d.status[0].values})
             for t, _, d in msgs['/diagnostics']]
    assert len(diags) >= 4
    for topic in FAST:
        times = [t for t, _, _ in msgs[topic]]
        total_rec = total_sim = 0
        for (t_a, _), (t_b, d_b) in zip(diags, diags[1:]):
            rec = sum(1 for t in times if t_a < t <= t_b)
            sim_n = int(d_b['outputs'])
            assert abs(rec - sim_n) <= 1, (topic, rec, sim_n)
            total_rec += rec
            total_sim += sim_n
        assert abs(total_rec - total_sim) <= 1, (topic, total_rec, total_sim)

    # 3. the running outputs: the same instants on all five 100 Hz topics, no duplicates
    running = [(round(st.sim_time, 6), pt) for _, pt, st in msgs['/vehicle/state']
               if st.run_state == VehicleState.RUN_RUNNING]
    # (the first output after START may repeat t = 0: no step was due yet)
    moving = [t for t, _ in running if t > 0]
    assert len(moving) >= 400 and len(set(moving)) == len(moving)
    first, last = running[0][1], running[-1][1]
    for topic in FAST:
        stamps = sorted({pt for _, pt, _ in msgs[topic] if first <= pt <= last})
        assert stamps == sorted({pt for _, pt in running}), topic
    assert msgs['/motion/cue'] and msgs['/sound/cue'] and msgs['/cockpit/instruments']


def _long_run_under_way(launch, probe, tmp_path: Path, timeout_s: float):
    """sim up, then `console --timeout T run` of a 600 s scenario recording to run.mcap,
    waited for until it drives (sim time > 1 s); (sim, console, bag)."""
    sim = launch('amphib_dynamics', 'sim')
    probe.wait(lambda: probe.node.state is not None, 30, 'vehicle/state')
    scen = tmp_path / 'long.yaml'
    scen.write_text(_short_scenario(tmp_path).read_text().replace(
        'duration_s: 5.0', 'duration_s: 600.0'))
    bag = tmp_path / 'run.mcap'
    run = launch('amphib_console', 'console', '--timeout', f'{timeout_s:g}', 'run', str(scen),
                 '--record', str(bag))
    probe.wait(lambda: probe.run_state() == VehicleState.RUN_RUNNING
               and probe.node.state.sim_time > 1.0, 90, 'the run under way')
    return sim, run, bag


@pytest.mark.parametrize('sig, whole_group', [(signal.SIGINT, True), (signal.SIGTERM, False)])
def test_console_run_stopped_by_a_signal_pauses_the_sim_and_finishes_the_recording(
        launch, probe, tmp_path, sig: int, whole_group: bool) -> None:
    """Ctrl-C (SIGINT to the terminal's process group: the recorder child hears it too) or
    ``kill`` (SIGTERM to the console alone) in the middle of a run: the sim is left PAUSED,
    not running unattended (it used to stay RUNNING); the same signal again, during that
    clean-up, does not cut it short; the recording is a complete, indexed file; exit
    128 + signal, no traceback."""
    _, run, bag = _long_run_under_way(launch, probe, tmp_path, timeout_s=20)

    def send() -> None:
        if whole_group:
            run.signal(sig)
        elif run.popen.poll() is None:
            run.popen.send_signal(sig)

    send()
    probe.wait(lambda: 'interrupted' in run.stdout or run.popen.poll() is not None, 30,
               'the console pausing the sim')
    send()   # again, while the recorder finishes its file
    assert _wait_exit(run, 60) == 128 + sig, (run.stdout, run.stderr)
    err = run.stderr.strip()
    assert 'Traceback' not in err, err
    assert err == ('console: stopped by SIGTERM' if sig == signal.SIGTERM else ''), err
    assert 'console run: interrupted; the sim is paused at t = ' in run.stdout, run.stdout
    probe.wait(lambda: probe.run_state() == VehicleState.RUN_PAUSED, 5, 'the sim PAUSED')
    t_paused = probe.node.state.sim_time
    time.sleep(0.5)
    assert probe.run_state() == VehicleState.RUN_PAUSED
    assert probe.node.state.sim_time == t_paused
    assert f'console run: recording finished: {bag}' in run.stdout, run.stdout

    with open(bag, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes   # finished and indexed
        states = [dec.run_state for _, _, _, dec in
                  reader.iter_decoded_messages(topics=['/vehicle/state'])]
    assert VehicleState.RUN_RUNNING in states
    if not whole_group:   # the recorder was stopped after the pause: the bag shows it
        assert states[-1] == VehicleState.RUN_PAUSED, states[-20:]


def test_console_run_ends_when_the_sim_dies_mid_run(launch, probe, tmp_path) -> None:
    """The sim killed in the middle of a run: the console says so in one line within
    --timeout (it used to drive on for 3x the scenario's duration), and the recording up to
    then is a finished file."""
    # --timeout 8, not less: a console started on a loaded machine may need seconds to
    # discover the sim's service (3 s failed so, beside a CI run)
    sim, run, bag = _long_run_under_way(launch, probe, tmp_path, timeout_s=8)
    sim.signal(signal.SIGKILL)
    err = _one_line_refusal(run)
    assert err.startswith('console run: no vehicle/state for 8 s at t = '), err
    assert 'the sim has stopped' in err, err
    assert 'could not be paused' in run.stdout, run.stdout
    assert f'console run: recording finished: {bag}' in run.stdout, run.stdout
    with open(bag, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_summary() is not None
        n = sum(1 for _ in reader.iter_messages(topics=['/vehicle/state']))
    assert n > 100


def test_console_run_in_a_namespace_records_the_run_there(launch, tmp_path) -> None:
    """sim and motion_cue in /veh1. ``console run ... --ros-args -r __ns:=/veh1 -p
    use_sim_time:=true`` records the /veh1 topics, log times in sim time (the recorder
    child got none of the console's ROS arguments: it sat in / and the run exited 0 with 0
    messages recorded); a run whose recording holds nothing of the run fails in one line
    and keeps the file; ``console --sim-node /veh1/sim status`` reaches the sim (it waited
    for /vehicle/state)."""
    ns = ('--ros-args', '-r', '__ns:=/veh1')
    launch('amphib_dynamics', 'sim', *ns)
    launch('amphib_dynamics', 'motion_cue', *ns)
    scen = _short_scenario(tmp_path)
    bag = tmp_path / 'ns.mcap'
    run = launch('amphib_console', 'console', '--timeout', '20', 'run', str(scen),
                 '--duration', '2', '--record', str(bag), *ns, '-p', 'use_sim_time:=true')
    assert _wait_exit(run, 120) == 0, (run.stdout, run.stderr)
    with open(bag, 'rb') as f:
        reader = make_reader(f)
        counts: dict[str, int] = {}
        last_log = 0
        for _, ch, m in reader.iter_messages():
            counts[ch.topic] = counts.get(ch.topic, 0) + 1
            last_log = max(last_log, m.log_time)
    # the scenario's record.topics plus driver/input, all in /veh1, each with messages
    assert set(counts) == {'/veh1/vehicle/state', '/veh1/vehicle/odom', '/veh1/imu/data',
                           '/veh1/driver/input'}, counts
    assert min(counts.values()) > 50, counts
    assert 2e9 <= last_log < 4e9, last_log          # sim time (2 s run), not 1.8e18 ns

    empty = tmp_path / 'nothing.mcap'
    run = launch('amphib_console', 'console', '--timeout', '20', '--sim-node', '/veh1/sim',
                 'run', str(scen), '--duration', '1', '--record', str(empty), '--topics',
                 'not/published')
    line = _one_line_refusal(run)
    assert line.startswith(f'console run: {empty} holds no message of the run'), line
    assert '/veh1/not/published' in line and line.endswith('the file is kept'), line
    assert empty.exists()

    status = launch('amphib_console', 'console', '--timeout', '30', '--sim-node', '/veh1/sim',
                    'status')
    assert _wait_exit(status, 60) == 0, status.stderr
    assert status.stdout.startswith('PAUSED') and 'platform' in status.stdout, status.stdout
