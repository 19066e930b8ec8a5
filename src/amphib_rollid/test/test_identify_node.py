"""In-process test of the ``identify`` node: publish a synthetic decay, check the result.

The decay comes from a truth model written here (linear damping + restoring, held at a heel
then released, with noise); the node sees only the Imu messages.
"""

from __future__ import annotations

from collections.abc import Iterator
import math
import time

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu

from amphib_msgs.msg import RollIdResult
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


def test_identify_publishes_the_decay_parameters(ros: None) -> None:
    node = _node()
    feeder = rclpy.create_node('feeder')
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pub = feeder.create_publisher(Imu, 'imu/data', qos)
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
            msg = Imu()
            msg.header.frame_id = 'imu_link'
            msg.header.stamp.sec = int(ti)
            msg.header.stamp.nanosec = int(round((ti - int(ti)) * 1e9))
            msg.orientation.x = math.sin(p / 2.0)
            msg.orientation.w = math.cos(p / 2.0)
            msg.linear_acceleration.z = 9.80665
            pub.publish(msg)
            # Let the node take it (reliable, depth 1000: nothing may be dropped).
            while node.received <= i - 500:
                ex.spin_once(timeout_sec=0.01)
            ex.spin_once(timeout_sec=0.0)
        deadline = time.monotonic() + 60.0
        while not results:
            assert time.monotonic() < deadline, 'no RollIdResult within 60 s'
            ex.spin_once(timeout_sec=0.1)
    finally:
        ex.shutdown()
        node.destroy_node()
        feeder.destroy_node()
    res = results[0]
    assert len(results) == 1
    assert node.received == t.size
    params = {p.name: p for p in res.params}
    assert params['N/Ix'].value == pytest.approx(N_TRUE, rel=0.03)
    assert params['k/Ix'].value == pytest.approx(K_TRUE, rel=0.02)
    assert params['N/Ix'].ci_low <= N_TRUE <= params['N/Ix'].ci_high
    assert params['k/Ix'].term == 'linear_restoring' and params['k/Ix'].unit == '1/s^2'
    assert res.t_release == pytest.approx(T_RELEASE, abs=0.03)
    assert res.natural_period == pytest.approx(2 * math.pi / math.sqrt(K_TRUE), rel=0.01)
    assert res.rmse_deg < 1.2 * 0.01 * 1.5
    assert res.terms and res.equation and res.source.startswith('imu/data')
    assert abs(res.offset) < math.radians(0.01)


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
