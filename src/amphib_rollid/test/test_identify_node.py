"""In-process test of the ``identify`` node: publish a synthetic decay, check the result.

The decay comes from a truth model written here (linear damping + restoring, held at a heel
then released, with noise); the node sees only the Imu messages.
"""

from __future__ import annotations

from collections.abc import Iterator
import math
import time

from geometry_msgs.msg import Vector3Stamped
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu

from amphib_msgs.msg import RollIdResult
from amphib_rollid.live import DecayDetector, DetectorParams
from amphib_rollid.nodes.identify import IdentifyNode

N_TRUE, K_TRUE = 0.25, 9.0          # eq. (9): phi'' = -2 N phi' - k phi
T_RELEASE = 1000.0 + 4.0            # sensor time of the release, s


def truth_record(rate_hz: float = 100.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Rest 2 s, push to 5 deg in 1 s, hold 1 s, release, 16 s of decay, then rest."""
    t = 1000.0 + np.arange(0.0, 22.0, 1.0 / rate_hz)
    phi0 = math.radians(5.0)
    wd = math.sqrt(K_TRUE - N_TRUE ** 2)
    phi = np.zeros(t.size)
    tr = t - 1000.0
    push = (tr >= 2.0) & (tr < 3.0)
    phi[push] = phi0 * (0.5 - 0.5 * np.cos(math.pi * (tr[push] - 2.0)))
    phi[(tr >= 3.0) & (tr < 4.0)] = phi0
    s = tr >= 4.0
    u = tr[s] - 4.0
    phi[s] = phi0 * np.exp(-N_TRUE * u) * (np.cos(wd * u) + N_TRUE / wd * np.sin(wd * u))
    rng = np.random.default_rng(seed)
    return t, phi + rng.normal(0.0, math.radians(0.01), t.size)


@pytest.fixture
def ros() -> Iterator[None]:
    rclpy.init()
    try:
        yield
    finally:
        rclpy.try_shutdown()


def _node(**overrides: object) -> IdentifyNode:
    params = [Parameter(k, value=v) for k, v in {'model': 'linear', 'optimizer': 'fast',
                                                  **overrides}.items()]
    return IdentifyNode(parameter_overrides=params)


def _run(node: IdentifyNode, msg_type: str) -> list[RollIdResult]:
    feeder = rclpy.create_node('feeder')
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    topic = 'imu/data' if msg_type == 'imu' else 'filter/euler'
    pub = feeder.create_publisher(Imu if msg_type == 'imu' else Vector3Stamped, topic, qos)
    results: list[RollIdResult] = []
    feeder.create_subscription(RollIdResult, 'rollid/result', results.append, 10)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    ex.add_node(feeder)
    try:
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() == 0 or feeder.count_publishers(
                'rollid/result') == 0:
            assert time.monotonic() < deadline, 'no discovery within 10 s'
            ex.spin_once(timeout_sec=0.05)
        t, phi = truth_record()
        for i, (ti, p) in enumerate(zip(t, phi)):
            msg: Imu | Vector3Stamped
            if msg_type == 'imu':
                msg = Imu()
                msg.orientation.x = math.sin(p / 2.0)
                msg.orientation.w = math.cos(p / 2.0)
                msg.linear_acceleration.z = 9.80665
            else:
                msg = Vector3Stamped()
                msg.vector.x = math.degrees(p)
            msg.header.frame_id = 'imu_link'
            msg.header.stamp.sec = int(ti)
            msg.header.stamp.nanosec = int(round((ti - int(ti)) * 1e9))
            pub.publish(msg)
            # Let the node take it (reliable, depth 1000: nothing may be dropped).
            while node.received <= i - 500:
                ex.spin_once(timeout_sec=0.01)
            ex.spin_once(timeout_sec=0.0)
        deadline = time.monotonic() + 60.0
        while not results or node.received < t.size:
            assert time.monotonic() < deadline, 'no RollIdResult within 60 s'
            ex.spin_once(timeout_sec=0.1)
    finally:
        ex.shutdown()
        feeder.destroy_node()
    assert node.received == t.size
    return results


@pytest.mark.parametrize('msg_type', ['imu', 'euler'])
def test_identify_publishes_the_decay_parameters(ros: None, msg_type: str) -> None:
    topic = 'imu/data' if msg_type == 'imu' else 'filter/euler'
    extra = {} if msg_type == 'imu' else {'segments': '2'}
    node = _node(msg_type=msg_type, topic=topic, **extra)
    try:
        results = _run(node, msg_type)
    finally:
        node.destroy_node()
    res = results[0]
    assert len(results) == 1
    params = {p.name: p for p in res.params}
    assert params['N/Ix'].value == pytest.approx(N_TRUE, rel=0.03)
    assert params['k/Ix'].value == pytest.approx(K_TRUE, rel=0.02)
    assert params['N/Ix'].ci_low <= N_TRUE <= params['N/Ix'].ci_high
    assert params['k/Ix'].term == 'linear_restoring' and params['k/Ix'].unit == '1/s^2'
    assert res.t_release == pytest.approx(T_RELEASE, abs=0.03)
    assert res.natural_period == pytest.approx(2 * math.pi / math.sqrt(K_TRUE), rel=0.01)
    assert res.rmse_deg < 1.2 * 0.01
    assert res.terms and res.equation and res.source.startswith(topic)
    assert abs(res.offset) < math.radians(0.01)
    if msg_type == 'euler':       # a constant damping: both stages find the same N/Ix
        assert len(res.segments) == 2
        assert res.segments[0].t_end == pytest.approx(res.segments[1].t_start)
        for seg in res.segments:
            assert seg.n_over_ix == pytest.approx(N_TRUE, rel=0.15)
            assert seg.eta == pytest.approx(1.0, rel=0.15)
    else:
        assert len(res.segments) == 0


def test_detector_two_decays_and_a_disturbance() -> None:
    """Pure detector: a knock is ignored, two releases give two trials, re-excitation ends one."""
    t, phi = truth_record()
    dt = 0.01
    knock_t = 1000.0 - 3.0 + np.arange(0.0, 3.0, dt)
    knock = np.where(np.abs(knock_t - 998.5) < 0.05, math.radians(3.0), 0.0)
    second = t + (t[-1] - t[0]) + dt - 4.0           # starts while the first still decays
    tt = np.concatenate([knock_t, t, second[(second > t[-1])]])
    pp = np.concatenate([knock, phi, phi[second > t[-1]]])
    det = DecayDetector(DetectorParams(min_decay_s=2.0))
    trials = [tr for tr in (det.feed(float(a), float(b)) for a, b in zip(tt, pp)) if tr]
    last = det.flush()
    if last is not None:
        trials.append(last)
    assert len(trials) == 2, (det.rejected, [tr.meta for tr in trials])
    assert trials[0].t_release_s == pytest.approx(T_RELEASE, abs=0.03)
    assert trials[1].t_release_s == pytest.approx(T_RELEASE + 18.0 - 0.0, abs=0.05)
    assert any('min_decay_s' in r or 'no decay' in r for r in det.rejected)


def test_parameters_validated_atomically(ros: None) -> None:
    node = _node()
    try:
        ok = node.set_parameters([Parameter('end_fraction', value=0.1)])[0]
        assert ok.successful
        assert node._params.detector.end_fraction == 0.1        # applied after validation
        bad = node.set_parameters_atomically([Parameter('end_fraction', value=0.2),
                                              Parameter('model', value='no_such_term')])
        assert not bad.successful and 'no_such_term' in bad.reason
        assert node.get_parameter('end_fraction').value == 0.1     # nothing applied
        assert node._params.detector.end_fraction == 0.1
        bad = node.set_parameters_atomically([Parameter('min_decay_s', value=50.0),
                                              Parameter('max_decay_s', value=10.0)])
        assert not bad.successful and 'min_decay_s' in bad.reason
        out_of_range = node.set_parameters([Parameter('trigger_deg', value=100.0)])[0]
        assert not out_of_range.successful
        read_only = node.set_parameters([Parameter('topic', value='other')])[0]
        assert not read_only.successful
    finally:
        node.destroy_node()


def test_start_up_refuses_bad_parameters_in_one_line(ros: None) -> None:
    """Out of range, or a coupling to a channel the message type does not carry: the node
    refuses to start with one line (SystemExit), not rclpy's traceback."""
    for overrides, says in (({'trigger_deg': -1.0}, 'trigger_deg out of range'),
                            ({'model': 'linear,coupling[zzz]'}, 'no channel zzz'),
                            ({'model': 'linear,coupling[yaw_rate]', 'msg_type': 'euler'},
                             'no channel yaw_rate in euler')):
        with pytest.raises(SystemExit) as exc:
            _node(**overrides).destroy_node()
        text = str(exc.value.code)
        assert says in text and '\n' not in text, text
    node = _node(model='linear,coupling[pitch]', msg_type='euler')   # pitch it does carry
    node.destroy_node()


def test_segments_may_be_given_as_a_number(ros: None) -> None:
    """``-p segments:=3`` arrives as an integer: taken as '3' stages, not a type error."""
    node = _node(segments=3)
    try:
        assert node._params.segments == '3'
        assert node.set_parameters([Parameter('segments', value=2)])[0].successful
        assert node._params.segments == '2'
        assert not node.set_parameters([Parameter('segments', value=99)])[0].successful
    finally:
        node.destroy_node()


def test_detector_rebases_when_heeled_and_never_released() -> None:
    """A model left at a heel is a new rest level, not an endless armed state."""
    det = DecayDetector(DetectorParams(max_decay_s=5.0, pre_s=1.0))
    t = np.arange(0.0, 20.0, 0.01)
    phi = np.where(t < 2.0, 0.0, math.radians(3.0))
    for a, b in zip(t, phi):
        assert det.feed(float(a), float(b)) is None
    assert det.state == 'rest'
    assert any('never released' in r for r in det.rejected)
    assert len(det._t) < 200                      # history trimmed to pre_s
