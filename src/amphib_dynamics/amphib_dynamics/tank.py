"""Virtual roll-decay tank test (section 3.4 of [Luo]), recorded as an Xsens MTi would.

The floating model rests at its equilibrium heel, is pushed to the initial heel (2-7 deg,
to the left or the right) by a smooth (cycloidal) push, held still, and released; the
free roll decay follows from :class:`amphib_dynamics.roll.RollModel`. The whole record --
rest, push, hold, decay -- is sampled at ``rate_hz`` (100 Hz like the MTi default; 1-400
allowed) through :func:`amphib_dynamics.sensors.measure` and written to a rosbag2-compatible
MCAP (``/imu/data`` ``sensor_msgs/msg/Imu`` and ``/filter/euler``
``geometry_msgs/msg/Vector3Stamped`` in degrees), with the metadata record
``amphib_tank_test``: scheme, heel, side, seed, rate and noise model -- never the effect
switches (a diagnosing test must not be able to read the answer).

Times: ``t_s`` of the record starts at 0 at the first sample; the stamps are
``start_time_ns + t_s``. The release instant is kept on the truth side
(``record.truth['t_release_s']``), not in the file.

References
----------
.. [Luo] Luo, Song & Li (2020), sec. 3.4 (test procedure), Table 1 (schemes).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from pathlib import Path
import struct
from typing import Any

import numpy as np
from numpy.typing import NDArray

from amphib_dynamics.roll import RollEffects, RollModel, RollParams, _check_ranges, _meta
from amphib_dynamics.schemes import apply_scheme, get_scheme
from amphib_dynamics.sensors import MtiNoise, measure

__all__ = ['IMU_TOPIC', 'EULER_TOPIC', 'TankRecord', 'TankTestConfig', 'run_tank_test',
           'write_mcap']

FloatArray = NDArray[np.float64]
IMU_TOPIC = '/imu/data'
EULER_TOPIC = '/filter/euler'
FRAME_ID = 'imu_link'
#: 2026-01-01T00:00:00Z, the default stamp of the first sample (deterministic files).
DEFAULT_START_NS = 1_767_225_600_000_000_000


@dataclass(frozen=True)
class TankTestConfig:
    """One virtual tank test (contract E). Angles in degrees as the lab states them."""

    scheme: str = 'a'
    heel0_deg: float = field(default=5.0, metadata=_meta(
        'deg', 2.0, 7.0, 'initial heel relative to the rest heel', '[Luo] sec. 3.4: 2-7 deg'))
    side: str = 'right'
    duration_s: float = field(default=12.0, metadata=_meta(
        's', 1.0, 600.0, 'record length after release'))
    rate_hz: float = field(default=100.0, metadata=_meta(
        'Hz', 1.0, 400.0, 'MTi output rate', 'MTi default 100 Hz, 1-400 Hz'))
    noise: MtiNoise = field(default_factory=MtiNoise)
    seed: int = 0
    effects: RollEffects = field(default_factory=RollEffects)
    rest_s: float = field(default=5.0, metadata=_meta(
        's', 0.0, 60.0, 'at rest before the push'))
    push_s: float = field(default=1.0, metadata=_meta(
        's', 0.05, 10.0, 'duration of the push to the initial heel'))
    hold_s: float = field(default=1.5, metadata=_meta(
        's', 0.0, 60.0, 'held still at the initial heel before release'))
    start_time_ns: int = DEFAULT_START_NS

    def __post_init__(self) -> None:
        get_scheme(self.scheme)
        if self.side not in ('left', 'right'):
            raise ValueError(f"TankTestConfig.side = {self.side!r}: use 'left' or 'right'")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f'TankTestConfig.seed = {self.seed!r}: a non-negative integer')
        _check_ranges(self)

    @property
    def pre_release_s(self) -> float:
        return self.rest_s + self.push_s + self.hold_s


@dataclass
class TankRecord:
    """A recorded tank test (contract E): truth and what the MTi recorded, one row per
    sample; ``truth`` is the generator side only (per-effect moments, release time, the
    resolved coefficients) and never goes into a file."""

    t_s: FloatArray              # s, 0 at the first sample
    phi_rad: FloatArray          # true roll (REP-103)
    phi_dot_rps: FloatArray      # true roll rate
    imu_quat_xyzw: FloatArray    # (N, 4) ENU
    imu_gyro_rps: FloatArray     # (N, 3)
    imu_accel_mps2: FloatArray   # (N, 3)
    euler_deg: FloatArray        # (N, 3) x = roll
    truth: dict[str, Any]
    meta: dict[str, str]
    pitch_rad: FloatArray = field(default_factory=lambda: np.zeros(0))
    start_time_ns: int = DEFAULT_START_NS

    @property
    def rate_hz(self) -> float:
        return float(self.meta.get('rate_hz', 100.0))


def _roll_params(cfg: TankTestConfig, params: Any | None) -> RollParams:
    if params is None:
        base = RollParams()
    elif isinstance(params, RollParams):
        base = params
    else:
        base = RollParams.from_sim(params)
    return apply_scheme(base, cfg.scheme)


def _push(t: float, cfg: TankTestConfig) -> tuple[float, float, float]:
    """Push profile (fraction of the heel, its rate 1/s and acceleration 1/s^2): cycloidal
    ``s = u - sin(2 pi u) / (2 pi)``, ``u = (t - rest) / push``, so that the roll, its rate and
    its acceleration are continuous (a hand push has no acceleration jump)."""
    u = (t - cfg.rest_s) / cfg.push_s
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    w = 2.0 * math.pi
    return (u - math.sin(w * u) / w, (1.0 - math.cos(w * u)) / cfg.push_s,
            w * math.sin(w * u) / cfg.push_s ** 2)


def run_tank_test(cfg: TankTestConfig, params: Any | None = None, *,
                  roll_params: RollParams | None = None,
                  linear_damping_ix: float | None = None) -> TankRecord:
    """Simulate one tank test and its MTi record.

    Parameters
    ----------
    cfg : TankTestConfig
    params : SimParams or RollParams, optional
        The vehicle (default: :class:`RollParams` defaults); the scheme's gaps replace the
        side-body gaps.
    roll_params : RollParams, optional
        Use exactly these (the scheme is not applied) -- the generator's way.
    linear_damping_ix : float, optional, 1/s
        Override of N/(I+A).
    """
    p = roll_params if roll_params is not None else _roll_params(cfg, params)
    model = RollModel(p, cfg.effects, linear_damping_ix=linear_damping_ix)
    e = cfg.effects
    rng = np.random.default_rng(cfg.seed)
    rate = cfg.rate_hz
    sign = 1.0 if cfg.side == 'right' else -1.0        # REP-103: + = right side down
    phi_rest = model.equilibrium_heel()
    # rest before the push: the equilibrium, unless a mass shifted during the push
    phi_pre_rest = phi_rest if e.rest_heel_rad is None else e.rest_heel_rad
    phi_rel = sign * math.radians(cfg.heel0_deg)
    slosh0 = None
    if e.second_mode_mu > 0.0:
        def phi_fn(t: float) -> float:
            return phi_pre_rest + phi_rel * _push(t, cfg)[0]

        def phidd_fn(t: float) -> float:
            return phi_rel * _push(t, cfg)[2]

        slosh0 = model.slosh_while_held(cfg.pre_release_s, phi_fn, phidd_fn)
    sol = model.simulate(cfg.duration_s, rate, phi_pre_rest + phi_rel, slosh0=slosh0)

    n_pre = int(round(cfg.pre_release_s * rate))
    t_pre = np.arange(n_pre) / rate
    # rest -> cycloidal push -> hold, then the simulated decay
    push = [_push(float(t), cfg) for t in t_pre]
    ramp = np.array([v[0] for v in push])
    ramp_d = np.array([v[1] for v in push])
    ramp_dd = np.array([v[2] for v in push])
    phi_pre = phi_pre_rest + phi_rel * ramp
    th0 = e.pitch0_rad
    pitch_pre = th0 * ramp
    t_rel = n_pre / rate
    t_all = np.concatenate([t_pre, t_rel + sol.t_s])
    phi = np.concatenate([phi_pre, sol.phi])
    phid = np.concatenate([phi_rel * ramp_d, sol.phi_dot])
    phidd = np.concatenate([phi_rel * ramp_dd, sol.phi_ddot])
    th = np.concatenate([pitch_pre, sol.pitch])
    thd = np.concatenate([th0 * ramp_d, sol.pitch_dot])
    thdd = np.concatenate([th0 * ramp_dd, sol.pitch_ddot])
    imu = measure(phi, th, phid, thd, phidd, thdd, rate_hz=rate, noise=cfg.noise, rng=rng,
                  gravity_mps2=p.gravity_mps2, lever_m=(0.0, p.imu_y_m, p.imu_z_m),
                  roll_bias_rad=e.sensor_bias_rad)
    moments = {k: np.concatenate([np.zeros(n_pre), v]) for k, v in sol.moments.items()}
    states = {k: np.concatenate([np.zeros(n_pre), v]) for k, v in sol.states.items()}
    truth: dict[str, Any] = {
        't_release_s': t_rel,
        'phi_rest_rad': phi_rest,
        'phi0_rad': phi_pre_rest + phi_rel,
        'phi_pre_rest_rad': phi_pre_rest,
        'moments_nm': moments,
        'states': states,
        'inertia_kgm2': model.inertia,
        'k_ix': model.k_ix,
        'c_ix': model.c_ix,
        'd_ix': model.d_ix,
        'natural_period_s': model.natural_period_s(),
        'damping_ratio': model.damping_ratio(),
        'memory': {'a_ix': model.mem_a, 'tau_s': model.mem_tau, 'omega_rps': model.mem_omega,
                   'delay_s': model.mem_delay},
        'effects': e,
        'roll_params': p,
    }
    meta = {
        'generator': 'amphib_dynamics.tank',
        'scheme': cfg.scheme,
        'front_gap_m': f'{p.front_gap_m:g}',
        'rear_gap_m': f'{p.rear_gap_m:g}',
        'heel0_deg': f'{cfg.heel0_deg:g}',
        'side': cfg.side,
        'seed': str(cfg.seed),
        'rate_hz': f'{rate:g}',
        'duration_s': f'{cfg.duration_s:g}',
        'frame': 'ENU',
        'imu_frame_id': FRAME_ID,
        **{f'noise.{k}': v for k, v in cfg.noise.describe().items()},
    }
    return TankRecord(t_s=t_all, phi_rad=phi, phi_dot_rps=phid, imu_quat_xyzw=imu.quat_xyzw,
                      imu_gyro_rps=imu.gyro_rps, imu_accel_mps2=imu.accel_mps2,
                      euler_deg=imu.euler_deg, truth=truth, meta=meta, pitch_rad=th,
                      start_time_ns=cfg.start_time_ns)


def _cov(sigma: float) -> list[float]:
    v = sigma * sigma
    return [v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, v]


def _header_struct(frame_id: str) -> tuple[str, bytes]:
    """struct format (after the 4-byte CDR encapsulation) of a std_msgs/Header, padded to 8."""
    fid = frame_id.encode() + b'\0'
    pad = (-(12 + len(fid))) % 8
    return f'iII{len(fid)}s{pad}x', fid


def cdr_imu(stamp_ns: int, frame_id: str, quat: list[float], gyro: list[float],
            accel: list[float], cov_o: list[float], cov_g: list[float],
            cov_a: list[float]) -> bytes:
    """CDR (little-endian, XCDR1) bytes of a sensor_msgs/msg/Imu, packed directly.

    Byte-identical to the schema-driven encoder of :mod:`amphib_dynamics.mcap_bag` (a test
    checks it), ~50x faster: the layout of this fixed message is known.
    """
    hfmt, fid = _header_struct(frame_id)
    return b'\x00\x01\x00\x00' + struct.pack(
        '<' + hfmt + '4d9d3d9d3d9d', stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000,
        len(fid), fid, *quat, *cov_o, *gyro, *cov_g, *accel, *cov_a)


def cdr_vector3_stamped(stamp_ns: int, frame_id: str, vec: list[float]) -> bytes:
    """CDR bytes of a geometry_msgs/msg/Vector3Stamped (see :func:`cdr_imu`)."""
    hfmt, fid = _header_struct(frame_id)
    return b'\x00\x01\x00\x00' + struct.pack(
        '<' + hfmt + '3d', stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000, len(fid),
        fid, *vec)


def write_mcap(record: TankRecord, path: str | Path) -> None:
    """Write the record as a rosbag2-compatible MCAP (contract E).

    Topics ``/imu/data`` (``sensor_msgs/msg/Imu``, frame ``imu_link``) and
    ``/filter/euler`` (``geometry_msgs/msg/Vector3Stamped``, degrees, x = roll); metadata
    ``amphib_tank_test`` = ``record.meta`` (no effect switches). Raises
    ``amphib_dynamics.mcap_bag.BagError`` (one line) when the file cannot be written.
    """
    from amphib_dynamics.mcap_bag import BATCH_CHUNK_TIME_S, BagWriter

    rate = record.rate_hz
    d2r = math.pi / 180.0
    o_sd = float(record.meta.get('noise.orient_noise_deg', '0')) * d2r
    g_sd = float(record.meta.get('noise.gyro_noise_density_dps_rthz', '0')) * d2r * math.sqrt(
        rate)
    a_sd = float(record.meta.get('noise.accel_noise_density_ug_rthz', '0')) * 1e-6 * \
        9.80665 * math.sqrt(rate)
    cov_o, cov_g, cov_a = _cov(o_sd), _cov(g_sd), _cov(a_sd)
    stamps = record.start_time_ns + np.round(record.t_s * 1e9).astype(np.int64)
    q = record.imu_quat_xyzw.tolist()
    w = record.imu_gyro_rps.tolist()
    a = record.imu_accel_mps2.tolist()
    eu = record.euler_deg.tolist()
    # offline: the whole file is written in a fraction of a second, so the chunks are cut by
    # log time (1 s of trial each, mcap_bag's batch policy): a file cut short keeps every
    # second before the cut (with one chunk per trial, a cut lost all of it)
    with BagWriter(path, metadata={'amphib_tank_test': dict(record.meta)},
                   chunk_time_s=BATCH_CHUNK_TIME_S) as bag:
        bag.add_topic(IMU_TOPIC, 'sensor_msgs/msg/Imu')
        bag.add_topic(EULER_TOPIC, 'geometry_msgs/msg/Vector3Stamped')
        for i, ns in enumerate(stamps.tolist()):
            bag.write(IMU_TOPIC, cdr_imu(ns, FRAME_ID, q[i], w[i], a[i], cov_o, cov_g, cov_a),
                      ns)
            bag.write(EULER_TOPIC, cdr_vector3_stamped(ns, FRAME_ID, eu[i]), ns)


def with_effects(cfg: TankTestConfig, **changes: Any) -> TankTestConfig:
    """``cfg`` with some effect fields changed."""
    return replace(cfg, effects=replace(cfg.effects, **changes))


#: ``--effect`` names of the tank_test executable: (what it sets, default strength, help).
EFFECT_SPECS: dict[str, tuple[str, str]] = {
    'linear': ('', 'linear truth: linear restoring and damping only (no value)'),
    'linear_restoring': ('', 'restoring -k phi from GM instead of the exact GZ (no value)'),
    'restoring_geometry': ('', 'exact GZ of hull + side bodies (the default; no value)'),
    'side_body_emergence': ('1', 'damping follows the side bodies\' immersion (1 on, 0 off)'),
    'linear_damping': ('1', 'multiplier of the physical linear damping'),
    'quadratic_damping': ('1', 'multiplier of the side bodies\' eddy damping'),
    'radiation_memory': ('1', 'multiplier of the reflected-wave memory kernel'),
    'cubic_damping': ('1', 'e/Ix, s/rad^2'),
    'quadratic_restoring': ('5', 'p/Ix, 1/(s^2 rad)'),
    'cubic_restoring': ('200', 'cubic restoring / Ix, 1/(s^2 rad^2)'),
    'restoring_breakpoint': ('-3,3', 'dk/Ix (1/s^2)[,phi_b (deg)]'),
    'coulomb_friction': ('0.01', 'f/Ix, rad/s^2'),
    'wave_excitation': ('0.05', 'A/Ix (rad/s^2)[,omega (rad/s)[,phase (rad)[,decay (1/s)]]]'),
    'roll_offset': ('0.5', 'IMU mounting bias, deg'),
    'heel_offset': ('0.5', 'heel at rest from an off-centre mass, deg'),
    'coupling': ('2', 'C/Ix, roll acceleration per rad of pitch (1/s^2)'),
    'pitch0': ('0.3', 'pitch at release, deg'),
    'second_mode': ('0.05', 'sloshing-mode moment ratio mu (outside the rollid library)'),
}


def parse_effects(specs: list[str] | tuple[str, ...], base: RollEffects | None = None,
                  *, k_ix: float | None = None) -> RollEffects:
    """Apply ``NAME[=STRENGTH]`` items (the ``--effect`` option) to ``base``.

    ``k_ix`` (k/(I+A), 1/s^2) converts ``heel_offset`` degrees to a heeling moment; when it
    is None the default vehicle's value is used. ValueError (one line) on a bad item.
    """
    eff = base if base is not None else RollEffects()
    for item in specs:
        name, _, value = item.partition('=')
        name = name.strip()
        if name not in EFFECT_SPECS:
            raise ValueError(f'--effect {item!r}: unknown effect; known: '
                             f'{", ".join(EFFECT_SPECS)}')
        text = value.strip() or EFFECT_SPECS[name][0]
        try:
            nums = [float(v) for v in text.split(',')] if text else []
        except ValueError:
            raise ValueError(f'--effect {item!r}: strength must be a number '
                             f'({EFFECT_SPECS[name][1]})') from None
        if name in ('linear', 'linear_restoring', 'restoring_geometry'):
            if nums:
                raise ValueError(f'--effect {name} takes no value')
            if name == 'linear':
                eff = replace(eff, restoring='linear', quadratic_damping_scale=0.0,
                              side_body_emergence=False, memory_scale=0.0)
            else:
                eff = replace(eff, restoring='linear' if name == 'linear_restoring'
                              else 'geometry')
            continue
        if len(nums) > (4 if name == 'wave_excitation' else
                        2 if name == 'restoring_breakpoint' else 1):
            raise ValueError(f'--effect {item!r}: too many values ({EFFECT_SPECS[name][1]})')
        v = nums[0]
        ch: dict[str, Any]
        if name == 'side_body_emergence':
            ch = {'side_body_emergence': v != 0.0}
        elif name == 'linear_damping':
            ch = {'linear_damping_scale': v}
        elif name == 'quadratic_damping':
            ch = {'quadratic_damping_scale': v}
        elif name == 'radiation_memory':
            ch = {'memory_scale': v}
        elif name == 'cubic_damping':
            ch = {'cubic_damping_ix': v}
        elif name == 'quadratic_restoring':
            ch = {'quadratic_restoring_ix': v}
        elif name == 'cubic_restoring':
            ch = {'cubic_restoring_ix': v}
        elif name == 'restoring_breakpoint':
            ch = {'breakpoint_dk_ix': v}
            if len(nums) > 1:
                ch['breakpoint_phi_rad'] = math.radians(nums[1])
        elif name == 'coulomb_friction':
            ch = {'coulomb_ix': v}
        elif name == 'wave_excitation':
            ch = {'wave_amp_ix': v}
            for key, x in zip(('wave_omega_rps', 'wave_phase_rad', 'wave_decay_1ps'),
                              nums[1:]):
                ch[key] = x
        elif name == 'roll_offset':
            ch = {'sensor_bias_rad': math.radians(v)}
        elif name == 'heel_offset':
            kk = k_ix if k_ix is not None else RollModel(RollParams()).k_ix
            ch = {'offset_moment_ix': kk * math.radians(v)}
        elif name == 'coupling':
            ch = {'coupling_pitch_ix': v}
        elif name == 'pitch0':
            ch = {'pitch0_rad': math.radians(v)}
        else:  # second_mode
            ch = {'second_mode_mu': v}
        try:
            eff = replace(eff, **ch)
        except ValueError as err:
            raise ValueError(f'--effect {item!r}: {err}') from None
    return eff
