"""Xsens MTi sensor model: what the IMU on the tank model records (section 3.4 of [Luo]).

Outputs, as the ``xsens_mti_ros2_driver`` publishes them:

- ``/imu/data`` (``sensor_msgs/Imu``, frame ``imu_link``): orientation quaternion of the
  body in ENU (REP-103 body axes: x forward, y left, z up), angular velocity in body axes
  (rad/s), linear acceleration = specific force in body axes (m/s^2, +9.81 up at rest);
- ``/filter/euler`` (``geometry_msgs/Vector3Stamped``): roll, pitch, yaw in degrees (x =
  roll), ZYX order, from the same filtered orientation.

Noise model (all terms independent, drawn from the ``numpy.random.Generator`` passed in):

- orientation (the MTi's fusion filter output): white noise of standard deviation
  ``orient_noise_deg`` on each Euler angle, plus a constant bias ``orient_bias_deg`` on
  roll and pitch (in-run, drawn once per record with that standard deviation), then
  optional quantisation to ``quantisation_deg``. The noisy Euler angles give both the
  quaternion and ``/filter/euler``, so both carry the same error;
- gyroscope: white noise of density ``gyro_noise_density`` (deg/s/sqrt(Hz)), standard
  deviation ``density sqrt(rate)`` per sample, plus a constant bias of standard deviation
  ``gyro_bias_dps``;
- accelerometer: white noise of density ``accel_noise_density`` (micro-g/sqrt(Hz)), plus a
  constant bias of standard deviation ``accel_bias_mps2``.

Defaults: the MTi-300 AHRS data sheet (Xsens, MTi 100-series, 2020): gyro noise density
0.01 deg/s/sqrt(Hz), accelerometer 60 ug/sqrt(Hz); roll/pitch dynamic accuracy 0.2 deg
RMS -- of which the white part in a calm tank is much smaller; ``orient_noise_deg`` 0.02
deg is the white scatter seen on a model held still (our assumption, the tank-test
default), 0.1 deg the noisy case.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np
from numpy.typing import NDArray

from amphib_dynamics.roll import _check_ranges, _meta

__all__ = ['G_STANDARD', 'ImuNoiseStream', 'ImuSamples', 'MtiNoise', 'euler_to_quat', 'measure',
           'quat_to_euler']

FloatArray = NDArray[np.float64]
G_STANDARD = 9.80665  # m/s^2, the unit "g" of accelerometer data sheets


@dataclass(frozen=True)
class MtiNoise:
    """Documented MTi noise model (see the module docstring for the sources)."""

    orient_noise_deg: float = field(default=0.02, metadata=_meta(
        'deg', 0.0, 5.0, 'white noise (1 sigma) on roll, pitch, yaw',
        'assumption: scatter of a filtered MTi held still'))
    orient_bias_deg: float = field(default=0.0, metadata=_meta(
        'deg', 0.0, 5.0, '1-sigma of a constant roll/pitch bias drawn per record'))
    quantisation_deg: float = field(default=0.0, metadata=_meta(
        'deg', 0.0, 1.0, 'resolution of the angles (0 = none)'))
    gyro_noise_density: float = field(default=0.01, metadata=_meta(
        'deg/s/sqrt(Hz)', 0.0, 10.0, 'gyro rate noise density', 'MTi-300 data sheet'))
    gyro_bias_dps: float = field(default=0.0, metadata=_meta(
        'deg/s', 0.0, 10.0, '1-sigma of a constant gyro bias per record'))
    accel_noise_density: float = field(default=60.0, metadata=_meta(
        'ug/sqrt(Hz)', 0.0, 1.0e4, 'accelerometer noise density', 'MTi-300 data sheet'))
    accel_bias_mps2: float = field(default=0.0, metadata=_meta(
        'm/s^2', 0.0, 5.0, '1-sigma of a constant accelerometer bias per record'))

    def __post_init__(self) -> None:
        _check_ranges(self)

    def describe(self) -> dict[str, str]:
        """The model as strings (for MCAP metadata)."""
        return {
            'orient_noise_deg': f'{self.orient_noise_deg:g}',
            'orient_bias_deg': f'{self.orient_bias_deg:g}',
            'quantisation_deg': f'{self.quantisation_deg:g}',
            'gyro_noise_density_dps_rthz': f'{self.gyro_noise_density:g}',
            'gyro_bias_dps': f'{self.gyro_bias_dps:g}',
            'accel_noise_density_ug_rthz': f'{self.accel_noise_density:g}',
            'accel_bias_mps2': f'{self.accel_bias_mps2:g}',
        }


@dataclass(frozen=True)
class ImuSamples:
    """What the MTi records, one row per sample."""

    quat_xyzw: FloatArray    # (N, 4) body -> ENU
    gyro_rps: FloatArray     # (N, 3) body axes
    accel_mps2: FloatArray   # (N, 3) specific force, body axes
    euler_deg: FloatArray    # (N, 3) roll, pitch, yaw


def euler_to_quat(roll: FloatArray, pitch: FloatArray, yaw: FloatArray) -> FloatArray:
    """ZYX Euler angles (rad) -> quaternion ``(x, y, z, w)`` of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = np.cos(0.5 * roll), np.sin(0.5 * roll)
    cp, sp = np.cos(0.5 * pitch), np.sin(0.5 * pitch)
    cy, sy = np.cos(0.5 * yaw), np.sin(0.5 * yaw)
    return np.stack([
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ], axis=-1)


def quat_to_euler(q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Quaternion ``(x, y, z, w)`` -> ZYX roll, pitch, yaw (rad)."""
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def measure(roll: FloatArray, pitch: FloatArray, roll_dot: FloatArray, pitch_dot: FloatArray,
            roll_ddot: FloatArray, pitch_ddot: FloatArray, *, rate_hz: float,
            noise: MtiNoise, rng: np.random.Generator, gravity_mps2: float = 9.81,
            lever_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
            roll_bias_rad: float = 0.0) -> ImuSamples:
    """Turn the true attitude history into MTi samples (yaw held at 0 by the tether).

    Parameters
    ----------
    roll, pitch : ndarray, rad
        True REP-103 roll and pitch of the body (ZYX, yaw 0).
    roll_dot, pitch_dot, roll_ddot, pitch_ddot : ndarray, rad/s, rad/s^2
        Their rates and accelerations (Euler rates; with yaw fixed the body rates are
        ``p = roll_dot``, ``q = pitch_dot cos(roll)``, ``r = -pitch_dot sin(roll)``).
    rate_hz : float, Hz
        Sample rate (sets the white-noise standard deviation from the densities).
    noise : MtiNoise
    rng : numpy.random.Generator
    gravity_mps2 : float, m/s^2
    lever_m : (x, y, z), m
        IMU position relative to the roll/pitch centre (G), body axes: adds the tangential
        and centripetal acceleration of that point to the specific force.
    roll_bias_rad : float, rad
        Mounting bias of the IMU about x (a truth-side effect: the sensor reads roll + bias).
    """
    n = len(roll)
    d2r = math.pi / 180.0
    # body rates (yaw fixed: psi_dot = 0)
    cphi, sphi = np.cos(roll), np.sin(roll)
    p = roll_dot
    q = pitch_dot * cphi
    r = -pitch_dot * sphi
    pd = roll_ddot
    qd = pitch_ddot * cphi - pitch_dot * roll_dot * sphi
    rd = -pitch_ddot * sphi - pitch_dot * roll_dot * cphi
    omega = np.stack([p, q, r], axis=-1)
    alpha = np.stack([pd, qd, rd], axis=-1)
    lever = np.broadcast_to(np.asarray(lever_m, dtype=float), omega.shape)
    a_point = np.cross(alpha, lever) + np.cross(omega, np.cross(omega, lever))
    cth, sth = np.cos(pitch), np.sin(pitch)
    g_body = gravity_mps2 * np.stack([-sth, cth * sphi, cth * cphi], axis=-1)  # R^T (0,0,g)
    f_true = g_body + a_point

    # orientation (fusion filter) error
    ob = rng.normal(0.0, noise.orient_bias_deg * d2r, size=2) if noise.orient_bias_deg else (
        np.zeros(2))
    eul = np.stack([roll + roll_bias_rad, pitch, np.zeros(n)], axis=-1)
    if noise.orient_noise_deg:
        eul = eul + rng.normal(0.0, noise.orient_noise_deg * d2r, size=(n, 3))
    eul[:, 0] += ob[0]
    eul[:, 1] += ob[1]
    eul_deg = np.degrees(eul)
    if noise.quantisation_deg:
        eul_deg = np.round(eul_deg / noise.quantisation_deg) * noise.quantisation_deg
    eul_q = np.radians(eul_deg)
    quat = euler_to_quat(eul_q[:, 0], eul_q[:, 1], eul_q[:, 2])

    gyro = omega.copy()
    if noise.gyro_noise_density:
        gyro += rng.normal(0.0, noise.gyro_noise_density * d2r * math.sqrt(rate_hz),
                           size=(n, 3))
    if noise.gyro_bias_dps:
        gyro += rng.normal(0.0, noise.gyro_bias_dps * d2r, size=3)
    acc = f_true.copy()
    if noise.accel_noise_density:
        acc += rng.normal(0.0, noise.accel_noise_density * 1e-6 * G_STANDARD
                          * math.sqrt(rate_hz), size=(n, 3))
    if noise.accel_bias_mps2:
        acc += rng.normal(0.0, noise.accel_bias_mps2, size=3)
    return ImuSamples(quat_xyzw=quat, gyro_rps=gyro, accel_mps2=acc, euler_deg=eul_deg)


class ImuNoiseStream:
    """The same MTi noise model, one sample at a time (the live sim's ``imu/data``).

    The biases are drawn when the stream starts and again at every :meth:`restart` (one
    "record" = one run from a reset); the white parts per sample, from ``seed``'s generator,
    so a run is reproducible.

    Parameters
    ----------
    noise : MtiNoise
    rate_hz : float, Hz
        Sample rate (sets the white-noise standard deviations from the densities).
    seed : int
    """

    def __init__(self, noise: MtiNoise, rate_hz: float, seed: int = 0):
        if not (rate_hz > 0.0 and math.isfinite(rate_hz)):
            raise ValueError(f'rate_hz must be > 0, not {rate_hz}')
        if seed < 0:
            raise ValueError(f'seed must be >= 0, not {seed}')
        d2r = math.pi / 180.0
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self._s_orient = noise.orient_noise_deg * d2r
        self._s_gyro = noise.gyro_noise_density * d2r * math.sqrt(rate_hz)
        self._s_acc = noise.accel_noise_density * 1e-6 * G_STANDARD * math.sqrt(rate_hz)
        self.restart()

    def variances(self) -> tuple[tuple[float, float, float], tuple[float, float, float],
                                 tuple[float, float, float]]:
        """Variance of the error this stream adds to each axis of (roll, pitch, yaw) in rad^2,
        the rates in (rad/s)^2 and the specific force in (m/s^2)^2: white noise, plus the
        per-record bias's prior, plus the angles' quantisation (step^2 / 12). What
        ``sensor_msgs/Imu``'s covariances should say (REP-145)."""
        n, d2r = self.noise, math.pi / 180.0
        quant = (n.quantisation_deg * d2r) ** 2 / 12.0
        white = self._s_orient ** 2 + quant
        bias = (n.orient_bias_deg * d2r) ** 2
        gyro = self._s_gyro ** 2 + (n.gyro_bias_dps * d2r) ** 2
        acc = self._s_acc ** 2 + n.accel_bias_mps2 ** 2
        return (white + bias, white + bias, white), (gyro,) * 3, (acc,) * 3

    def restart(self) -> None:
        """Draw the per-record biases afresh (roll/pitch, gyro, accelerometer)."""
        n, d2r = self.noise, math.pi / 180.0
        self.orient_bias_rad = np.append(self.rng.normal(0.0, n.orient_bias_deg * d2r, 2), 0.0)
        self.gyro_bias_rps = self.rng.normal(0.0, n.gyro_bias_dps * d2r, 3)
        self.accel_bias_mps2 = self.rng.normal(0.0, n.accel_bias_mps2, 3)

    def sample(self, quat_xyzw: FloatArray, gyro_rps: FloatArray,
               accel_mps2: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """True orientation (body -> ENU), body rates and specific force -> what the MTi reads."""
        roll, pitch, yaw = quat_to_euler(np.asarray(quat_xyzw, dtype=float))
        eul = np.array([roll, pitch, yaw]) + self.orient_bias_rad \
            + self.rng.normal(0.0, self._s_orient, 3)
        if self.noise.quantisation_deg:
            step = math.radians(self.noise.quantisation_deg)
            eul = np.round(eul / step) * step
        quat = euler_to_quat(eul[0], eul[1], eul[2])
        gyro = np.asarray(gyro_rps, dtype=float) + self.gyro_bias_rps \
            + self.rng.normal(0.0, self._s_gyro, 3)
        acc = np.asarray(accel_mps2, dtype=float) + self.accel_bias_mps2 \
            + self.rng.normal(0.0, self._s_acc, 3)
        return quat, gyro, acc
