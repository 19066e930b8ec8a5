"""MTi sensor model: geometry of the outputs and the documented noise statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amphib_dynamics.sensors import (
    G_STANDARD,
    ImuNoiseStream,
    MtiNoise,
    euler_to_quat,
    measure,
    quat_to_euler,
)

QUIET = MtiNoise(orient_noise_deg=0.0, gyro_noise_density=0.0, accel_noise_density=0.0)


def _still(n: int, roll: float = 0.0, pitch: float = 0.0) -> list[np.ndarray]:
    z = np.zeros(n)
    return [z + roll, z + pitch, z, z, z, z]


def test_quaternion_euler_round_trip_and_rep103_signs() -> None:
    rng = np.random.default_rng(0)
    r, p, y = rng.uniform(-1, 1, 50), rng.uniform(-1.2, 1.2, 50), rng.uniform(-3, 3, 50)
    q = euler_to_quat(r, p, y)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    r2, p2, y2 = quat_to_euler(q)
    np.testing.assert_allclose(np.stack([r2, p2, y2]), np.stack([r, p, y]), atol=1e-10)
    # positive roll rotates body +y (left) upward: q = (sin(r/2), 0, 0, cos(r/2))
    q1 = euler_to_quat(np.array([0.2]), np.array([0.0]), np.array([0.0]))[0]
    assert q1 == pytest.approx([math.sin(0.1), 0.0, 0.0, math.cos(0.1)])


def test_specific_force_at_rest_is_gravity_up_in_body_axes() -> None:
    rng = np.random.default_rng(1)
    roll, pitch = math.radians(10.0), math.radians(-4.0)
    s = measure(*_still(5, roll, pitch), rate_hz=100.0, noise=QUIET, rng=rng)
    g = 9.81
    expected = g * np.array([-math.sin(pitch), math.cos(pitch) * math.sin(roll),
                             math.cos(pitch) * math.cos(roll)])
    np.testing.assert_allclose(s.accel_mps2, np.tile(expected, (5, 1)), atol=1e-12)
    assert s.accel_mps2[0, 1] > 0.0          # right side down: up leans toward +y (left)
    np.testing.assert_allclose(s.euler_deg[:, 0], 10.0, atol=1e-12)
    np.testing.assert_allclose(s.gyro_rps, 0.0, atol=0.0)


def test_rolling_imu_above_the_axis_feels_tangential_and_centripetal_acceleration() -> None:
    rng = np.random.default_rng(2)
    n = 3
    z = np.zeros(n)
    roll_dot, roll_ddot = np.full(n, 0.5), np.full(n, 2.0)
    s = measure(z, z, roll_dot, z, roll_ddot, z, rate_hz=100.0, noise=QUIET, rng=rng,
                lever_m=(0.0, 0.0, 0.5))
    # alpha x r = (2,0,0) x (0,0,0.5) = (0,-1,0); omega x (omega x r) = (0,0,-0.125)
    np.testing.assert_allclose(s.accel_mps2[0], [0.0, -1.0, 9.81 - 0.125], atol=1e-12)
    np.testing.assert_allclose(s.gyro_rps[0], [0.5, 0.0, 0.0], atol=1e-12)


def test_noise_statistics_match_the_documented_model() -> None:
    n = 40000
    rate = 100.0
    noise = MtiNoise(orient_noise_deg=0.1, gyro_noise_density=0.01, accel_noise_density=60.0)
    s = measure(*_still(n), rate_hz=rate, noise=noise, rng=np.random.default_rng(3))
    roll_sd = float(np.std(s.euler_deg[:, 0]))
    assert roll_sd == pytest.approx(0.1, rel=0.03)
    r_q, _, _ = quat_to_euler(s.quat_xyzw)
    np.testing.assert_allclose(np.degrees(r_q), s.euler_deg[:, 0], atol=1e-9)
    gyro_sd = np.std(s.gyro_rps, axis=0)
    expected_g = math.radians(0.01) * math.sqrt(rate)
    np.testing.assert_allclose(gyro_sd, expected_g, rtol=0.03)
    acc_sd = np.std(s.accel_mps2, axis=0)
    np.testing.assert_allclose(acc_sd, 60e-6 * G_STANDARD * math.sqrt(rate), rtol=0.03)
    # white: lag-1 autocorrelation ~ 0
    e = s.euler_deg[:, 0] - s.euler_deg[:, 0].mean()
    assert abs(float(np.dot(e[1:], e[:-1]) / np.dot(e, e))) < 0.03


def test_biases_are_constant_per_record_with_the_documented_spread() -> None:
    noise = MtiNoise(orient_noise_deg=0.0, orient_bias_deg=0.2, gyro_noise_density=0.0,
                     gyro_bias_dps=0.05, accel_noise_density=0.0)
    biases = []
    for seed in range(400):
        s = measure(*_still(4), rate_hz=100.0, noise=noise, rng=np.random.default_rng(seed))
        assert np.ptp(s.euler_deg[:, 0]) == 0.0
        biases.append((s.euler_deg[0, 0], math.degrees(s.gyro_rps[0, 0])))
    b = np.array(biases)
    assert float(np.std(b[:, 0])) == pytest.approx(0.2, rel=0.12)
    assert float(np.std(b[:, 1])) == pytest.approx(0.05, rel=0.12)


def test_quantisation_and_mounting_bias() -> None:
    noise = MtiNoise(orient_noise_deg=0.0, quantisation_deg=0.01, gyro_noise_density=0.0,
                     accel_noise_density=0.0)
    roll = np.radians(np.linspace(0.0, 1.0, 101) + 0.0033)
    z = np.zeros_like(roll)
    s = measure(roll, z, z, z, z, z, rate_hz=100.0, noise=noise,
                rng=np.random.default_rng(0), roll_bias_rad=math.radians(0.5))
    np.testing.assert_allclose(s.euler_deg[:, 0] / 0.01, np.round(s.euler_deg[:, 0] / 0.01),
                               atol=1e-9)
    assert float(np.mean(s.euler_deg[:, 0] - np.degrees(roll))) == pytest.approx(0.5,
                                                                                  abs=0.005)


def test_noise_ranges() -> None:
    with pytest.raises(ValueError, match='orient_noise_deg'):
        MtiNoise(orient_noise_deg=-0.1)


def test_live_stream_has_the_documented_statistics_and_biases_per_record() -> None:
    """Sample by sample (the live imu/data): white parts from the densities, biases per run."""
    noise = MtiNoise(orient_noise_deg=0.05, orient_bias_deg=0.3, gyro_bias_dps=0.2,
                     accel_bias_mps2=0.05)
    rate = 100.0
    q_true = euler_to_quat(np.array(0.1), np.array(-0.05), np.array(0.7))   # a fixed attitude
    w_true, f_true = np.array([0.01, -0.02, 0.03]), np.array([0.2, -0.1, 9.7])

    def record(stream: ImuNoiseStream, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        out = [stream.sample(q_true, w_true, f_true) for _ in range(n)]
        eul = np.array([quat_to_euler(q) for q, _, _ in out])
        return eul, np.array([w for _, w, _ in out]), np.array([a for _, _, a in out])

    stream = ImuNoiseStream(noise, rate, seed=3)
    eul, gyro, acc = record(stream, 4000)
    truth = np.array(quat_to_euler(q_true))
    d2r = math.pi / 180.0
    np.testing.assert_allclose(eul.std(axis=0), 0.05 * d2r, rtol=0.08)
    np.testing.assert_allclose(gyro.std(axis=0), 0.01 * d2r * 10.0, rtol=0.08)
    np.testing.assert_allclose(acc.std(axis=0), 60e-6 * G_STANDARD * 10.0, rtol=0.08)
    # the means carry this record's biases (yaw has none), not the truth
    np.testing.assert_allclose(eul.mean(axis=0) - truth, stream.orient_bias_rad, atol=2e-4)
    np.testing.assert_allclose(gyro.mean(axis=0) - w_true, stream.gyro_bias_rps, atol=1e-4)
    np.testing.assert_allclose(acc.mean(axis=0) - f_true, stream.accel_bias_mps2, atol=5e-4)
    assert stream.orient_bias_rad[2] == 0.0 and abs(stream.orient_bias_rad[0]) > 0.0
    first = stream.accel_bias_mps2.copy()
    stream.restart()                                 # a reset: a new record, new biases
    assert not np.allclose(stream.accel_bias_mps2, first)
    # reproducible from the seed; no noise configured = the truth
    again = record(ImuNoiseStream(noise, rate, seed=3), 50)[2]
    np.testing.assert_array_equal(again, acc[:50])
    q, w, a = ImuNoiseStream(QUIET, rate).sample(q_true, w_true, f_true)
    np.testing.assert_allclose(q, q_true, atol=1e-12)
    np.testing.assert_array_equal(w, w_true)
    np.testing.assert_array_equal(a, f_true)
    with pytest.raises(ValueError, match='rate_hz'):
        ImuNoiseStream(noise, 0.0)
    with pytest.raises(ValueError, match='seed'):
        ImuNoiseStream(noise, rate, seed=-1)


def test_imu_message_covariances_are_the_variance_of_the_error_it_carries() -> None:
    """REP-145: what imu/data's covariances declare is what its values scatter by around
    the truth, biases (over records) and quantisation included. (They were the data sheet's
    0.2 deg / 1.0 deg, 10x / 50x the default model's scatter.) The truth has zeros."""
    from types import SimpleNamespace

    from amphib_dynamics.nodes import convert

    noise = MtiNoise(orient_noise_deg=0.05, orient_bias_deg=0.03, quantisation_deg=0.1,
                     gyro_bias_dps=0.05, accel_bias_mps2=0.01)
    stream = ImuNoiseStream(noise, 100.0, seed=3)
    rpy = (0.02, -0.05, 0.7)
    snap = SimpleNamespace(quat_xyzw=euler_to_quat(*rpy), angular_rate_body_rps=(0.1, 0.0, -0.2),
                           specific_force_body_mps2=(0.5, -0.1, 9.8))
    t = convert.stamp(0.0)
    err_a, err_w, err_f = [], [], []
    for _ in range(4000):
        stream.restart()                      # one sample per record: biases vary too
        msg = convert.imu(snap, t, stream)
        q = msg.orientation
        err_a.append(np.subtract(quat_to_euler(np.array([q.x, q.y, q.z, q.w])), rpy))
        w, f = msg.angular_velocity, msg.linear_acceleration
        err_w.append(np.subtract((w.x, w.y, w.z), snap.angular_rate_body_rps))
        err_f.append(np.subtract((f.x, f.y, f.z), snap.specific_force_body_mps2))
    for errs, cov in ((err_a, msg.orientation_covariance),
                      (err_w, msg.angular_velocity_covariance),
                      (err_f, msg.linear_acceleration_covariance)):
        declared = np.asarray(cov).reshape(3, 3)
        assert np.count_nonzero(declared - np.diag(np.diag(declared))) == 0
        assert np.diag(declared) == pytest.approx(np.mean(np.square(errs), axis=0), rel=0.1)
    truth = convert.imu(snap, t, None)
    assert not any(truth.orientation_covariance) and not any(truth.angular_velocity_covariance)
