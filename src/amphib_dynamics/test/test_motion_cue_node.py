"""In-process tests of the ``motion_cue`` node's stepping, stamping and parameter checks.

The node is driven through its callbacks (``_on_imu``, ``_on_timer``) on a fake steady clock,
its publisher replaced by a recorder, so the timing is exact and the tests are fast.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
import math
import types

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu

from amphib_dynamics.cue_clock import CueClock
from amphib_dynamics.cueing import G_MPS2, CueingParams
from amphib_dynamics.nodes import motion_cue
from amphib_dynamics.nodes.motion_cue import MotionCueNode, StartupError

Force = Callable[[float], tuple[float, float, float]]


@dataclass
class Cue:
    t_rx: float            # steady time it was published
    stamp: float           # header.stamp, s
    stale: bool
    pos: np.ndarray        # 6-axis state after the step (x, y, z, roll, pitch, yaw)
    vel: np.ndarray


class Harness:
    """A MotionCueNode on a fake steady clock (``clock.now``); publications recorded."""

    def __init__(self, ctx: Context, clock: types.SimpleNamespace,
                 overrides: list[Parameter] | None = None):
        self.clock = clock
        self.node = MotionCueNode(context=ctx, parameter_overrides=overrides or [])
        self.cues: list[Cue] = []
        self.frames: set[str] = set()
        harness = self

        class Recorder:
            def publish(self, msg: object) -> None:
                st = msg.header.stamp  # type: ignore[attr-defined]
                harness.frames.add(msg.header.frame_id)  # type: ignore[attr-defined]
                p, v, _ = harness.node._mc.state_vectors()
                harness.cues.append(Cue(harness.clock.now, st.sec + 1e-9 * st.nanosec,
                                        bool(msg.stale), p, v))  # type: ignore[attr-defined]

        self.node._pub = Recorder()  # type: ignore[assignment]
        self.dt = 1.0 / float(self.node.get_parameter('rate_hz').value)

    def run(self, samples: list[tuple[float, float, tuple[float, float, float]]],
            t_end: float, tick_phase: float = 0.3) -> None:
        """Deliver ``(receive s, stamp s, specific force)`` samples and the timer's ticks
        (every period, at ``tick_phase`` of it) in time order, up to ``t_end``."""
        t0 = self.clock.now
        events: list[tuple[float, int, object]] = [(t, 1, (st, f)) for t, st, f in samples]
        ticks = (np.arange(math.floor(t0 / self.dt), t_end / self.dt) + tick_phase) * self.dt
        events += [(float(t), 0, None) for t in ticks if t0 < t <= t_end]
        for t, kind, data in sorted(events, key=lambda e: (e[0], e[1])):
            self.clock.now = t
            if kind == 0:
                self.node._on_timer()
            else:
                st, f = data  # type: ignore[misc]
                self.node._on_imu(imu(st, f))
        self.clock.now = t_end


def imu(stamp_s: float, f: tuple[float, float, float]) -> Imu:
    m = Imu()
    ns = int(round(stamp_s * 1e9))
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = f
    return m


def stream(rate_hz: float, t0: float, t1: float, force: Force, base: float = 100.0,
           latency: float = 0.0) -> list[tuple[float, float, tuple[float, float, float]]]:
    """IMU samples at ``rate_hz`` from t0 to t1 (receive time), stamps ``base + t``."""
    ks = range(math.ceil(t0 * rate_hz - 1e-9), math.floor(t1 * rate_hz + 1e-9) + 1)
    return [(k / rate_hz + latency, base + k / rate_hz, force(k / rate_hz)) for k in ks]


def pulse(t: float) -> tuple[float, float, float]:
    return (3.0 if 0.5 <= t < 1.5 else 0.0, 0.0, G_MPS2)


class Rig:
    """A private ROS context; the node module's ``time`` replaced by a fake steady clock."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch):
        self.context = Context()
        rclpy.init(context=self.context)
        self.clock = types.SimpleNamespace(now=0.0)
        monkeypatch.setattr(motion_cue, 'time',
                            types.SimpleNamespace(monotonic=lambda: self.clock.now))
        self.harnesses: list[Harness] = []

    def make(self, overrides: list[Parameter] | None = None) -> Harness:
        """A node starting at steady time 0 (each on its own timeline)."""
        self.clock.now = 0.0
        h = Harness(self.context, self.clock, overrides)
        self.harnesses.append(h)
        return h


@pytest.fixture
def rig(monkeypatch: pytest.MonkeyPatch) -> Iterator[Rig]:
    r = Rig(monkeypatch)
    yield r
    for h in r.harnesses:
        h.node.destroy_node()
    rclpy.try_shutdown(context=r.context)


def trajectory(h: Harness) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    st = np.array([c.stamp for c in h.cues])
    return st, np.array([c.pos for c in h.cues]), np.array([c.vel for c in h.cues])


# ---------------------------------------------------------------- bug 1: IMU rate
@pytest.mark.parametrize('rate_hz, imu_rates', [(100.0, (100.0, 400.0, 200.0)),
                                                (50.0, (50.0, 100.0))])
def test_faster_imu_is_decimated_same_cue_rate_and_trajectory(
        rig: Rig, rate_hz: float, imu_rates: tuple[float, ...]) -> None:
    runs = {}
    for imu_hz in imu_rates:
        h = rig.make([Parameter('rate_hz', value=rate_hz)])
        h.run(stream(imu_hz, 0.0, 3.0, pulse), 3.0)
        runs[imu_hz] = h
        st, p, v = trajectory(h)
        # one command per output period of stamp time
        assert len(h.cues) == pytest.approx(3.0 * rate_hz, abs=2), imu_hz
        assert np.all(np.diff(st) > 0)
        assert np.diff(st).max() <= 1.0 / rate_hz + 1e-6, imu_hz
        # the pose moves as fast as the reported velocity says, in stamp time (semi-implicit
        # Euler: p1 = p0 + v1 dt)
        fd = np.diff(p[:, 0]) / np.diff(st)
        assert np.max(np.abs(fd - v[1:, 0])) <= 0.05 * np.max(np.abs(v[:, 0])), imu_hz
    ref_st, ref_p, _ = trajectory(runs[imu_rates[0]])
    peak = np.max(np.abs(ref_p[:, 0]))
    assert peak > 0.02
    for imu_hz in imu_rates[1:]:
        st, p, _ = trajectory(runs[imu_hz])
        x = np.interp(ref_st, st, p[:, 0])
        assert np.max(np.abs(x - ref_p[:, 0])) <= 0.05 * peak, imu_hz


def test_bunched_samples_are_each_stepped(rig: Rig) -> None:
    """Samples arriving together (sim faster than real time) each render one period."""
    h = rig.make()
    samples = [(0.001 * (k // 5), 100.0 + 0.01 * k, pulse(0.01 * k)) for k in range(100)]
    h.run(samples, 0.02)
    assert len(h.cues) == 100
    st, _, _ = trajectory(h)
    assert np.allclose(np.diff(st), 0.01)


# ---------------------------------------------------------------- bug 2: hold / stale
def busy(t: float) -> tuple[float, float, float]:
    return (4.0 * math.sin(3.0 * t), 3.0 * math.cos(2.0 * t), G_MPS2 + 2.0 * math.sin(5.0 * t))


def test_hold_and_stale_cues_at_the_output_rate_and_neutral_within_the_bound(
        rig: Rig) -> None:
    h = rig.make()
    params = CueingParams()
    bound = params.neutral_time_bound_s()
    t_stop = 3.0
    h.run(stream(100.0, 0.0, t_stop, busy), t_stop)
    n_live = len(h.cues)
    last_stamp = h.cues[-1].stamp
    p0 = h.cues[-1].pos
    plim, vlim, _ = params.limits()
    assert np.max(np.abs(p0) / plim) > 0.1                 # the platform was busy
    h.run([], t_stop + bound + 1.0)
    held = h.cues[n_live:]
    # one command per timer period, stamps one period apart, continuing the sample time
    assert len(held) == pytest.approx((bound + 1.0) * 100.0, abs=2)
    st = np.array([c.stamp for c in held])
    assert np.allclose(np.diff(st), 0.01, atol=1e-6)
    assert 0.0 < st[0] - last_stamp <= 0.02 + 1e-6
    stale = np.array([c.stale for c in held])
    assert stale[-1] and not stale[0]
    # neutral within the documented bound, in stamp time (= the platform's time)
    done = st - last_stamp >= bound
    assert done.sum() > 50
    pos = np.array([c.pos for c in held])
    vel = np.array([c.vel for c in held])
    assert np.all(np.abs(pos[done]) <= 1e-3 * plim)
    assert np.all(np.abs(vel[done]) <= 1e-3 * vlim)


def test_before_the_first_sample_cues_come_at_the_output_rate(rig: Rig) -> None:
    h = rig.make()
    h.run([], 1.0)
    assert len(h.cues) == pytest.approx(100, abs=1)
    assert all(c.stale for c in h.cues)


def test_cues_are_given_in_the_platform_base_frame(rig: Rig) -> None:
    """The header names the fixed frame the pose is given in (as odom for base_link), not
    the moving top itself; before the first sample and while fed alike."""
    h = rig.make()
    h.run([], 0.2)
    h.run(stream(100.0, 0.2, 1.0, pulse), 1.0)
    assert len(h.cues) > 50 and h.frames == {'platform_base'}


@pytest.mark.parametrize('tick_phase', [0.3, 0.7])
def test_slower_imu_is_stepped_per_period_of_its_stamps(rig: Rig, tick_phase: float) -> None:
    """A 50 Hz IMU: two steps per sample, or the timer fills in when it ticks 1.5 periods
    after a sample; either way the trajectory in stamp time is the 100 Hz one's."""
    ref = rig.make()
    ref.run(stream(100.0, 0.0, 3.0, pulse), 3.0)
    h = rig.make()
    h.run(stream(50.0, 0.0, 3.0, pulse, latency=0.0005), 3.0, tick_phase)
    st, p, _ = trajectory(h)
    assert 150 - 2 <= len(h.cues) <= 300 + 2
    assert np.all(np.diff(st) > 0)
    st_r, p_r, _ = trajectory(ref)
    x = np.interp(st, st_r, p_r[:, 0])
    assert np.max(np.abs(x - p[:, 0])) <= 0.05 * np.max(np.abs(p_r[:, 0]))


def test_paused_sim_with_standing_stamps_steps_per_period_of_arrival(rig: Rig) -> None:
    h = rig.make()
    h.run(stream(100.0, 0.0, 1.0, pulse), 1.0)
    n = len(h.cues)
    frozen = [(1.0 + k / 400.0, 101.0, pulse(1.0)) for k in range(1, 401)]   # 400 Hz, 1 s
    h.run(frozen, 2.0)
    paused = h.cues[n:]
    assert len(paused) == pytest.approx(100, abs=2)
    assert all(c.stamp == pytest.approx(101.0) for c in paused)
    assert not any(c.stale for c in paused)


# ---------------------------------------------------------------- bug 5: reordering
def test_out_of_order_stamp_keeps_cue_stamps_monotonic_and_adds_no_step(rig: Rig) -> None:
    ref = rig.make()
    samples = stream(100.0, 0.0, 2.0, pulse)
    ref.run(samples, 2.0)
    h = rig.make()
    bad = list(samples)
    t, st, f = bad[120]
    bad[120] = (t, st - 0.03, f)                  # one sample stamped 30 ms early
    h.run(bad, 2.0)
    st_h, p_h, _ = trajectory(h)
    assert np.all(np.diff(st_h) >= 0)
    assert len(h.cues) == len(ref.cues) - 1       # that sample is not a step of its own
    st_r, p_r, _ = trajectory(ref)
    x = np.interp(st_r, st_h, p_h[:, 0])
    assert np.max(np.abs(x - p_r[:, 0])) <= 1e-3 * np.max(np.abs(p_r[:, 0]))


def test_sim_reset_to_stamp_zero_still_restarts_the_time_base(rig: Rig) -> None:
    h = rig.make()
    h.run(stream(100.0, 0.0, 1.0, pulse, base=0.5), 1.0)
    n = len(h.cues)
    again = [(1.0 + k / 100.0, k / 100.0, pulse(0.0)) for k in range(0, 101)]
    h.run(again, 2.0)
    after = np.array([c.stamp for c in h.cues[n:]])
    assert after[0] == pytest.approx(0.0)
    assert np.all(np.diff(after) > 0) and len(after) == pytest.approx(100, abs=1)


# ---------------------------------------------------------------- bugs 3, 4: parameters
def test_tracker_bandwidth_cross_checked_against_rate_hz(rig: Rig) -> None:
    with pytest.raises(StartupError, match=r'tracker_omega_rps.*rate_hz'):
        MotionCueNode(context=rig.context, parameter_overrides=[Parameter('rate_hz', value=20.0)])
    h = rig.make([Parameter('rate_hz', value=50.0)])
    res = h.node.set_parameters([Parameter('tracker_omega_rps', value=40.0)])[0]
    assert not res.successful
    assert 'tracker_omega_rps' in res.reason and 'rate_hz' in res.reason
    assert h.node._mc.params.tracker_omega_rps == 25.0
    old = h.node._mc
    res = h.node.set_parameters_atomically([Parameter('tracker_omega_rps', value=25.0),
                                            Parameter('knee_fraction', value=0.7)])
    assert res.successful and h.node._mc is not old      # at the boundary: accepted


def test_limit_below_the_current_pose_refused_without_a_jump(rig: Rig) -> None:
    h = rig.make()
    tilt = stream(100.0, 0.0, 15.0, lambda t: (0.0, 5.0, G_MPS2))
    h.run(tilt, 15.0)
    p0, v0, _ = h.node._mc.state_vectors()
    assert math.degrees(p0[3]) > 14.0
    small = [math.radians(5.0)] * 3
    res = h.node.set_parameters_atomically([Parameter('angle_limit_rad', value=small),
                                            Parameter('tilt_max_rad',
                                                      value=math.radians(4.0))])
    assert not res.successful and 'angle_limit_rad' in res.reason
    assert h.node._mc.params.angle_limit_rad == CueingParams().angle_limit_rad
    # a limit the platform can still stop inside is taken, and the pose does not jump
    res = h.node.set_parameters([Parameter('angle_limit_rad', value=[0.27, 0.27, 0.27])])[0]
    assert res.successful
    n = len(h.cues)
    h.run(stream(100.0, 15.01, 16.0, lambda t: (0.0, 5.0, G_MPS2)), 16.0)
    p = np.array([c.pos for c in h.cues[n - 1:]])
    _, vlim, alim = replace(CueingParams(), angle_limit_rad=(0.27,) * 3).limits()
    assert np.all(np.abs(np.diff(p, axis=0)) <= vlim * 0.01 + 1e-12)


# ---------------------------------------------------------------- the pure step clock
@pytest.mark.parametrize('imu_hz', [100.0, 400.0, 1000.0])
def test_cue_clock_counts_one_step_per_period_under_jitter(imu_hz: float) -> None:
    """Jittered arrivals (0-4 ms latency) and timer ticks (+/- 1 ms): 100 steps per second
    of stamp time, stamps never going back, within a step of the ideal count."""
    rng = np.random.default_rng(int(imu_hz))
    clk = CueClock(0.01)
    n_s = 10.0
    ks = np.arange(int(n_s * imu_hz))
    events = [(k / imu_hz + rng.uniform(0.0, 0.004), 1, 100.0 + k / imu_hz) for k in ks]
    events += [(k * 0.01 + 0.003 + rng.uniform(-0.001, 0.001), 0, 0.0)
               for k in range(int(n_s * 100))]
    steps, stamps = 0, []
    for t, kind, st in sorted(events):
        n, stamp = (clk.on_sample(int(round(st * 1e9)), t) if kind else clk.on_tick(t))
        steps += n
        if n and stamp is not None:
            stamps.append(stamp)
    assert steps == pytest.approx(n_s * 100, abs=2)
    assert np.all(np.diff(np.array(stamps, dtype=np.int64)) >= 0)
    assert len(stamps) >= n_s * 100 * 0.97


# ---------------------------------------------------------------- audit: use_sim_time
@pytest.mark.parametrize('executor', ['events', 'single'])
def test_under_use_sim_time_the_watchdog_runs_in_wall_time_when_the_sim_dies(
        executor: str, ros_env: dict[str, str]) -> None:
    """``motion_cue -p use_sim_time:=true`` went silent when the sim died: its hold/stale
    timer ran on the node's clock, i.e. on /clock, which stops with the sim. Real executor,
    real time, no /clock in this domain (sim time stands at 0, as a dead sim's stands):
    fresh cues while samples come, then stale cues at the output rate."""
    import time  # noqa: PLC0415

    from rclpy.executors import SingleThreadedExecutor  # noqa: PLC0415
    from rclpy.experimental import EventsExecutor  # noqa: PLC0415
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    node = MotionCueNode(context=ctx, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('rt_priority', value=0)])
    cues: list[tuple[float, bool]] = []

    class Recorder:
        def publish(self, msg: object) -> None:
            cues.append((time.monotonic(), bool(msg.stale)))  # type: ignore[attr-defined]

    node._pub = Recorder()  # type: ignore[assignment]
    ex = (EventsExecutor(context=ctx) if executor == 'events'
          else SingleThreadedExecutor(context=ctx))
    ex.add_node(node)
    try:
        t0 = time.monotonic()
        k = 0
        while time.monotonic() < t0 + 0.5:             # the sim alive: 100 Hz samples
            if time.monotonic() >= t0 + 0.01 * k:
                node._on_imu(imu(100.0 + 0.01 * k, (0.5, 0.0, G_MPS2)))
                k += 1
            ex.spin_once(timeout_sec=0.002)
        t_dead = time.monotonic()
        assert cues and not cues[-1][1]                # fresh while fed
        while time.monotonic() < t_dead + 1.0:         # the sim dead
            ex.spin_once(timeout_sec=0.01)
        after = [c for c in cues if c[0] > t_dead]
        assert len(after) >= 50, f'{len(after)} cues in 1 s after the sim died'
        assert after[-1][1], 'not stale 1 s after the last sample'
        assert node.get_clock().clock_type == rclpy.clock.ClockType.ROS_TIME
        assert node.get_clock().now().nanoseconds == 0   # sim time stood still meanwhile
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


# ---------------------------------------------------------------- audit: clean shutdown
def test_a_publish_failing_because_the_context_shut_down_ends_quietly(
        ros_env: dict[str, str]) -> None:
    """SIGINT/SIGTERM: rclpy's handler shuts the context down from another thread, maybe
    while a callback publishes: RCLError ``publisher's context is invalid``, a traceback and
    exit status 1 (2 of 6 stops in the audit). Now that callback and the spin end quietly;
    the same error while the context is ok still propagates (real errors are not hidden)."""
    from amphib_dynamics.nodes.rt import spin_until_shutdown  # noqa: PLC0415
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    node = MotionCueNode(context=ctx)
    try:
        node._on_imu(imu(100.0, (0.0, 0.0, G_MPS2)))       # published: the context is ok
        real = node._pub

        class Broken:
            def publish(self, msg: object) -> None:
                raise RuntimeError('Failed to publish: something else')

        node._pub = Broken()  # type: ignore[assignment]
        with pytest.raises(RuntimeError, match='something else'):
            node._on_imu(imu(100.01, (0.0, 0.0, G_MPS2)))
        node._pub = real

        class Executor:
            """spin_once runs a callback that publishes after the signal shut down."""

            def add_node(self, _node: object) -> None:
                pass

            def spin_once(self, timeout_sec: float) -> None:
                rclpy.try_shutdown(context=ctx)             # the signal handler's thread
                node._on_imu(imu(100.02, (0.0, 0.0, G_MPS2)))
                raise RuntimeError("Failed to publish: publisher's context is invalid")

        spin_until_shutdown(node, Executor())  # type: ignore[arg-type]
        node._on_imu(imu(100.03, (0.0, 0.0, G_MPS2)))       # publish after shutdown: quiet
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_spin_until_shutdown_lets_a_real_error_through(ros_env: dict[str, str]) -> None:
    from amphib_dynamics.nodes.rt import spin_until_shutdown  # noqa: PLC0415
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    node = MotionCueNode(context=ctx)

    class Executor:
        def add_node(self, _node: object) -> None:
            pass

        def spin_once(self, timeout_sec: float) -> None:
            raise RuntimeError('a real failure')

    try:
        with pytest.raises(RuntimeError, match='a real failure'):
            spin_until_shutdown(node, Executor())  # type: ignore[arg-type]
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
