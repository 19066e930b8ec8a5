"""sim and motion_cue as real processes over loopback DDS (contract G).

START through ``sim/command`` makes the odometry move; the motion cue stays inside the
platform workspace; killing the sim makes motion_cue go stale and return to neutral; EXIT
ends the sim with status 0. Every wait is a timeout on a condition, never a fixed sleep.
"""

from __future__ import annotations

from collections.abc import Callable
import math
from pathlib import Path
import random
import signal
import time

from nav_msgs.msg import Odometry
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from amphib_dynamics.cueing import CueingParams
from amphib_msgs.msg import MotionCue, VehicleState
from amphib_msgs.srv import SimCommand

ROOT = Path(__file__).resolve().parents[1]
#: Signals per executable in the shutdown stress test (half SIGINT, half SIGTERM).
STRESS_ROUNDS = 6
SCENARIO = ROOT / 'src' / 'amphib_dynamics' / 'config' / 'ramp_entry.yaml'


class Probe:
    """A client node in its own context, in the test's ROS domain."""

    def __init__(self, domain_id: int):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node('graph_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.odom: list[Odometry] = []
        self.cues: list[tuple[float, MotionCue]] = []
        self.node.create_subscription(Odometry, 'vehicle/odom', self.odom.append, 10)
        self.node.create_subscription(
            MotionCue, 'motion/cue', lambda m: self.cues.append((time.monotonic(), m)), 100)
        self.cli = self.node.create_client(SimCommand, 'sim/command')
        self.clock: list[tuple[float, int]] = []
        self.imu: list[Imu] = []
        self.state: list[VehicleState] = []
        self.node.create_subscription(Clock, '/clock', lambda m: self.clock.append(
            (time.monotonic(), m.clock.sec * 10**9 + m.clock.nanosec)), 100)
        self.node.create_subscription(Imu, 'imu/data', self.imu.append, 100)
        self.node.create_subscription(VehicleState, 'vehicle/state', self.state.append, 100)

    def spin_until(self, pred: Callable[[], bool], timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
            if pred():
                return
        pytest.fail(f'timed out after {timeout_s} s waiting for {what}')

    def command(self, cmd: int) -> SimCommand.Response:
        fut = self.cli.call_async(SimCommand.Request(command=cmd))
        self.spin_until(fut.done, 10.0, f'reply to command {cmd}')
        res = fut.result()
        assert res is not None
        return res

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _rpy(q) -> tuple[float, float, float]:
    roll = math.atan2(2 * (q.w * q.x + q.y * q.z), 1 - 2 * (q.x * q.x + q.y * q.y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (q.w * q.y - q.z * q.x))))
    yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
    return roll, pitch, yaw


def _within_limits(m: MotionCue, p: CueingParams) -> list[str]:
    tol = 1e-6
    bad = []
    checks = [
        ('position', (m.pose.position.x, m.pose.position.y, m.pose.position.z),
         p.position_limit_m),
        ('angle', _rpy(m.pose.orientation), p.angle_limit_rad),
        ('velocity', (m.velocity.linear.x, m.velocity.linear.y, m.velocity.linear.z),
         p.velocity_limit_mps),
        ('rate', (m.velocity.angular.x, m.velocity.angular.y, m.velocity.angular.z),
         p.angular_rate_limit_rps),
        ('acceleration', (m.acceleration.x, m.acceleration.y, m.acceleration.z),
         p.acceleration_limit_mps2),
    ]
    for name, vals, lims in checks:
        for v, lim in zip(vals, lims):
            if not abs(v) <= lim * (1 + tol):
                bad.append(f'{name} {v} > {lim}')
    return bad


@pytest.fixture
def probe(ros_env: dict[str, str]):
    p = Probe(int(ros_env['ROS_DOMAIN_ID']))
    yield p
    p.close()


def test_sim_and_motion_cue_graph(launch, probe: Probe) -> None:
    sim = launch('amphib_dynamics', 'sim', '--ros-args', '-p', f'scenario:={SCENARIO}',
                 '-p', 'use_scenario_driver:=true')
    launch('amphib_dynamics', 'motion_cue')
    assert probe.cli.wait_for_service(timeout_sec=20.0), 'sim/command never appeared'
    probe.spin_until(lambda: len(probe.odom) > 5 and len(probe.cues) > 5, 20.0,
                     'odometry and motion cues')
    # IDLE: time does not advance, the vehicle stays put
    x0 = probe.odom[-1].pose.pose.position.x
    res = probe.command(SimCommand.Request.RESUME)
    assert not res.success and 'not PAUSED' in res.reason
    t_start = time.monotonic()
    res = probe.command(SimCommand.Request.START)
    assert res.success, res.reason
    # START takes effect quickly (< 100 ms of sim time after the reply, plus transport)
    probe.spin_until(lambda: probe.odom[-1].header.stamp.nanosec > 0 or
                     probe.odom[-1].header.stamp.sec > 0, 5.0, 'time to advance')
    assert time.monotonic() - t_start < 2.0
    probe.spin_until(lambda: probe.odom[-1].pose.pose.position.x > x0 + 0.5, 20.0,
                     'odometry to move after START')
    # motion cue: fresh and inside the workspace while the vehicle drives
    n0 = len(probe.cues)
    probe.spin_until(lambda: len(probe.cues) > n0 + 150, 20.0, '1.5 s of motion cues')
    params = CueingParams()
    driving = [m for _, m in probe.cues[n0:]]
    # fresh while the sim runs (a >0.1 s scheduling stall of this shared machine may flag a
    # few cues stale; that is the staleness logic working, so only most must be fresh)
    assert sum(not m.stale for m in driving) >= 0.9 * len(driving)
    assert max(m.workspace_usage for m in driving) > 0.0
    problems = [p for m in probe.cues for p in _within_limits(m[1], params)]
    assert not problems, problems[:5]
    # kill the sim: motion_cue goes stale, then smoothly back to neutral
    sim.signal(signal.SIGKILL)
    t_kill = time.monotonic()
    probe.spin_until(lambda: probe.cues[-1][1].stale, 10.0, 'motion cue to go stale')
    bound = params.neutral_time_bound_s()

    def neutral() -> bool:
        m = probe.cues[-1][1]
        pos = (m.pose.position.x, m.pose.position.y, m.pose.position.z)
        return m.stale and all(abs(v) <= 1e-3 * lim for v, lim in
                               zip(pos + _rpy(m.pose.orientation),
                                   params.position_limit_m + params.angle_limit_rad))
    probe.spin_until(neutral, bound + 10.0, 'platform back at neutral')
    after = [m for t, m in probe.cues if t > t_kill]
    problems = [p for m in after for p in _within_limits(m, params)]
    assert not problems, problems[:5]
    # one time base on the topic: hold and stale cues carry the last sample's (simulation)
    # time on, at the steady clock's pace (they were stamped with the wall clock, 1.8e9 s)
    def stamp_s(m: MotionCue) -> float:
        return m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
    fresh = [(t, stamp_s(m)) for t, m in probe.cues if t <= t_kill and not m.stale]
    t_last, s_last = fresh[-1]
    later = [(t, stamp_s(m)) for t, m in probe.cues if t > t_last]
    assert all(b >= a for (_, a), (_, b) in zip(later, later[1:]))
    assert all(abs(s_c - (s_last + t - t_last)) < 0.5 for t, s_c in later), later[:3]


@pytest.mark.parametrize('sim_time', ['false', 'true'])
def test_exit_command_ends_the_sim_with_status_0(launch, probe: Probe, sim_time: str) -> None:
    """Also under ``use_sim_time:=true``: the exit delay was a timer on the sim's clock, its
    own /clock, standing still while IDLE (it replied ``exiting`` and lived on)."""
    sim = launch('amphib_dynamics', 'sim', '--ros-args', '-p', f'use_sim_time:={sim_time}')
    assert probe.cli.wait_for_service(timeout_sec=20.0)
    res = probe.command(SimCommand.Request.EXIT)
    assert res.success
    deadline = time.monotonic() + 10.0
    while sim.popen.poll() is None and time.monotonic() < deadline:
        probe.executor.spin_once(timeout_sec=0.05)
    assert sim.popen.poll() == 0, sim.stderr
    # a clean exit logs no error (a SystemExit raised in the timer logged a FATAL traceback)
    assert 'FATAL' not in sim.stderr and 'Traceback' not in sim.stderr, sim.stderr


def test_sim_topics_contents_rates_and_pause(launch, probe: Probe) -> None:
    """/clock, imu/data, vehicle/state: contents at rest, 100 Hz on the 10 ms grid, PAUSE."""
    launch('amphib_dynamics', 'sim', '--ros-args', '-p', f'scenario:={SCENARIO}',
           '-p', 'use_scenario_driver:=true')
    assert probe.cli.wait_for_service(timeout_sec=20.0)
    probe.spin_until(lambda: len(probe.imu) > 200 and len(probe.state) > 20, 20.0, 'topics')
    # IDLE at rest on flat land: specific force (0, 0, +g), level, time frozen at 0 -- as an
    # MTi reads it: white noise of 60 ug/sqrt(Hz) at 100 Hz = 5.9 mm/s^2 per axis (data sheet)
    acc = np.array([[m.linear_acceleration.x, m.linear_acceleration.y,
                     m.linear_acceleration.z] for m in probe.imu[-200:]])
    sigma = 60e-6 * 9.80665 * 10.0
    assert acc.mean(axis=0) == pytest.approx([0.0, 0.0, 9.80665], abs=5 * sigma / 200 ** 0.5)
    assert acc.std(axis=0) == pytest.approx([sigma] * 3, rel=0.2)       # noisy, not the truth
    assert np.corrcoef(acc[1:, 0], acc[:-1, 0])[0, 1] == pytest.approx(0.0, abs=0.25)  # white
    assert probe.imu[-1].header.frame_id == 'imu_link'
    assert probe.state[-1].run_state == VehicleState.RUN_IDLE
    assert probe.state[-1].phase_name == 'LAND' and probe.clock[-1][1] == 0
    assert probe.command(SimCommand.Request.START).success
    probe.spin_until(lambda: probe.clock[-1][1] > 2 * 10**9, 20.0, '2 s of sim time')
    run = [(t, c) for t, c in probe.clock if c > 0]
    stamps = [c for _, c in run]
    assert all(c % 10_000_000 == 0 for c in stamps)          # on the 10 ms output grid
    assert all(b > a for a, b in zip(stamps, stamps[1:]))     # strictly increasing
    assert len(set(stamps)) >= 0.9 * (stamps[-1] - stamps[0]) / 1e7   # ~no gaps
    rate = (len(run) - 1) / (run[-1][0] - run[0][0])
    assert 80.0 < rate < 120.0, rate                         # 100 Hz output
    sim_s = (stamps[-1] - stamps[0]) * 1e-9
    wall_s = run[-1][0] - run[0][0]
    assert sim_s / wall_s == pytest.approx(1.0, abs=0.1)     # paced to the wall clock
    assert probe.state[-1].run_state == VehicleState.RUN_RUNNING
    assert probe.state[-1].speed > 0.0 and probe.state[-1].traction > 0.0
    # PAUSE: time stops advancing (checked on the next 20 messages after the reply)
    assert probe.command(SimCommand.Request.PAUSE).success
    n = len(probe.clock)
    probe.spin_until(lambda: len(probe.clock) > n + 20, 10.0, 'clock while paused')
    frozen = {c for _, c in probe.clock[n + 2:]}
    assert len(frozen) == 1
    assert probe.state[-1].run_state == VehicleState.RUN_PAUSED


def _fifo_allowed() -> bool:
    """Whether this host lets a process take SCHED_FIFO (tried in a throw-away child)."""
    import subprocess  # noqa: PLC0415
    import sys  # noqa: PLC0415
    code = 'import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))'
    return subprocess.run([sys.executable, '-c', code], capture_output=True).returncode == 0


def _policies(pid: int) -> list[int]:
    """Scheduling policy of every thread of a process (field 41 of /proc/.../stat)."""
    out = []
    for tid in Path(f'/proc/{pid}/task').iterdir():
        try:
            fields = (tid / 'stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        out.append(int(fields[38]))     # field 41 counted from 1, after pid and comm
    return out


@pytest.mark.parametrize('exe', ['sim', 'motion_cue'])
def test_nodes_run_all_threads_real_time_by_default_or_say_why(launch, probe: Probe,
                                                               exe: str) -> None:
    """Default rt_priority 20: every thread (executor, pacer, DDS) SCHED_FIFO, else a warning."""
    import os  # noqa: PLC0415
    proc = launch('amphib_dynamics', exe)
    topic_seen = probe.odom if exe == 'sim' else probe.cues
    probe.spin_until(lambda: len(topic_seen) > 5, 20.0, f'{exe} publishing')
    policies = _policies(proc.popen.pid)
    if _fifo_allowed():
        assert len(policies) > 3 and all(p == os.SCHED_FIFO for p in policies), policies
    else:
        assert all(p == os.SCHED_OTHER for p in policies), policies
        deadline = time.monotonic() + 5.0
        while 'SCHED_FIFO priority 20 refused' not in proc.stderr and time.monotonic() < deadline:
            probe.executor.spin_once(timeout_sec=0.05)
        assert 'SCHED_FIFO priority 20 refused' in proc.stderr


@pytest.mark.parametrize('exe', ['sim', 'motion_cue'])
def test_unknown_executor_is_refused_in_one_line(launch, exe: str) -> None:
    proc = launch('amphib_dynamics', exe, '--ros-args', '-p', 'executor:=multi')
    assert proc.popen.wait(30) == 1
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and 'executor must be one of events, single' in lines[0], lines


def test_motion_cue_under_use_sim_time_goes_stale_when_the_sim_dies(launch, probe: Probe) -> None:
    """``motion_cue -p use_sim_time:=true`` went silent when the sim died (its hold/stale
    timer ran on /clock, which died with the sim): no stale flag, no return to neutral."""
    sim = launch('amphib_dynamics', 'sim', '--ros-args', '-p', 'autostart:=true',
                 '-p', 'use_sim_time:=true', '-p', 'rt_priority:=0')
    cue = launch('amphib_dynamics', 'motion_cue', '--ros-args', '-p', 'use_sim_time:=true',
                 '-p', 'rt_priority:=0')
    probe.spin_until(lambda: len(probe.cues) > 50 and not any(
        m.stale for _, m in probe.cues[-20:]) and bool(probe.clock) and probe.clock[-1][1] > 0,
        30.0, 'fresh motion cues while the sim runs')
    sim.signal(signal.SIGKILL)
    t_kill = time.monotonic()
    probe.spin_until(lambda: probe.cues[-1][0] > t_kill + 1.5, 10.0,
                     'motion cues 1.5 s after the sim died')
    late = [m for t, m in probe.cues if t > t_kill + 0.5]
    assert len(late) >= 50, f'{len(late)} cues in the second after the first 0.5 s'
    assert all(m.stale for m in late)
    assert 'imu/data stale (> 0.1 s): platform to neutral' in cue.stderr, cue.stderr


@pytest.mark.parametrize('exe', ['motion_cue', 'sim'])
def test_sigint_and_sigterm_at_random_moments_exit_0_without_a_traceback(
        launch, probe: Probe, exe: str) -> None:
    """rclpy's signal handler shuts the context down from its own thread, maybe while a
    callback publishes: motion_cue exited 1 with ``RCLError: Failed to publish: publisher's
    context is invalid`` (2 of 6 stops in the audit). Each of a handful of SIGINT/SIGTERM
    at a random moment while the node works must end it with status 0 and no traceback.
    motion_cue is fed a 1 kHz IMU (``output_rate_hz:=1000``) at ``rate_hz:=1000``: ten
    times the callbacks of the default, so the old code failed in 6 of 10 stops here."""
    rng = random.Random()
    fast = ['-p', 'rt_priority:=0']
    if exe == 'motion_cue':
        launch('amphib_dynamics', 'sim', '--ros-args', '-p', 'autostart:=true',
               '-p', 'output_rate_hz:=1000.0', *fast)
        probe.spin_until(lambda: len(probe.odom) > 5, 30.0, 'the sim publishing')
        extra, working = ['-p', 'rate_hz:=1000.0'], 'imu/data fresh: washout engaged'
    else:
        extra, working = ['-p', 'autostart:=true'], ' ms, output 100 Hz'
    problems = []
    for i in range(STRESS_ROUNDS):
        sig = (signal.SIGTERM, signal.SIGINT)[i % 2]
        proc = launch('amphib_dynamics', exe, '--ros-args', *fast, *extra)
        probe.spin_until(lambda: working in proc.stderr, 30.0, f'{exe} working')  # noqa: B023
        deadline = time.monotonic() + rng.uniform(0.1, 1.0)
        while time.monotonic() < deadline:
            probe.executor.spin_once(timeout_sec=0.01)
        proc.signal(sig)
        rc = proc.popen.wait(15)
        err = proc.stderr
        bad = [w for w in ('Traceback', 'FATAL', 'RCLError') if w in err]
        if rc != 0 or bad:
            problems.append(f'{exe} {sig.name} stop {i}: rc={rc} {bad}\n{err[-3000:]}')
    assert not problems, '\n'.join(problems)
