"""Truth-side generator of vehicle "field trials" with one hidden effect (issue 6).

A trial is the vehicle simulation (:class:`~amphib_dynamics.vehicle.AmphibVehicle`, 1 kHz)
driven through a field-trial scenario (a land run with acceleration, coast and braking, a
ramp entry and a stretch afloat) with ONE longitudinal/vertical effect switched on or
scaled beyond what the test plan (the nominal parameter set, the model under test) says,
recorded as a field trial would be: ``vehicle/odom`` (nav_msgs/Odometry, 100 Hz),
``imu/data`` (sensor_msgs/Imu at the CG, 100 Hz) and ``driver/input``
(amphib_msgs/DriverInput, 50 Hz), with sensor noise. A field trial has no force sensors, so
``vehicle/state`` (with its force breakdown) is NOT written.

The metadata record ``amphib_field_trial`` holds what the test engineer knows: the nominal
scenario (YAML, the test plan), the noise model, its level and the seed; never the effect,
its strength or the wave settings, so that a diagnosing test cannot read the answer.

Hidden effects (``strength`` ``s`` is the effect's own coefficient):

=========================  ==============================================================
``air_drag``               C_w A x (1 + s) (eq. 6): the frontal area first (up to its
                           25 m^2 limit), then C_w
``bulldozing_resistance``  tan(rho_dry) + tan(beta) x (1 + s) (eq. 4), through the track
                           entry angle beta
``compaction_resistance``  softer soil: k_c, k_phi x (1 + s)^-n on both soils so that the
                           compaction resistance grows by (1 + s); beta lowered so that
                           F_BUG is unchanged (eqs. 4, 5)
``track_slip``             adhesion u_R x (1 - s) on both soils (eq. 3)
``water_resistance``       hull resistance coefficient x (1 + s)
``added_mass``             surge added-mass fraction + s
``wave_force``             regular head-sea waves of amplitude s (m), period drawn from the
                           seed in 3..7 s (eqs. 7, 8, F_WAV)
=========================  ==============================================================

Effects OUTSIDE the diagnosis library (:data:`OUTSIDE_EFFECTS`: no library coefficient has
their shape; a diagnosis should call them unexplained, not name a library effect):

==============================  =========================================================
``driveline_efficiency``        mechanical efficiency engine -> sprocket x (1 - s): more
                                gearbox/final-drive loss than the plan (hot oil, worn
                                gears). It takes a share of the engine torque, so it acts
                                only under throttle on the ground (not while coasting or
                                braking, not on the jets); every library resistance acts
                                whenever the vehicle moves
``internal_resistance_speed``   speed term b of the track/running-gear internal
                                resistance R_in = W (a + b V) x (1 + s) (Wong 2008; worn
                                or over-tensioned tracks, dry pins): a land resistance
                                proportional to speed. On the field-trial run it is
                                nearly a multiple of air drag (~V^2): air drag x 6 leaves
                                only 1.1-1.6x the noise, so it is a weak test of the
                                unexplained verdict (see docs/vehicle-effects.md)
``bow_buoyancy_deficit``        the bow holds less volume than the box hull model: the
                                main hull box is ``s x L`` shorter at the bow (stern end,
                                side bodies, mass and CG unchanged), so the main hull
                                displaces ``s`` less at every draft, all of it forward
                                (a raked bow plate, chamfers, track recesses the box
                                model fills). Afloat the vehicle floats deeper and trims
                                bow down; on the ramp the buoyancy about the rear edge
                                builds later. Every library effect is a longitudinal
                                force (the wave's vertical force has zero mean): none
                                moves the floating height or trim
==============================  =========================================================

:func:`calibrate` finds the strength at which the effect's extra force carries a given
fraction of the RMS longitudinal force, defined here as the RMS over the run of the
propulsive force (track traction + water-jet thrust, which the resistances balance).
For the vertical ``bow_buoyancy_deficit`` the fraction is of the displacement instead: the
buoyancy it removes when floating level at the planned draft / the weight (``s`` x the main
hull's share of the displacement, :func:`displacement_share`).

Noise model (``level`` scales every white-noise deviation; seeded ``numpy`` Generator):
odometry position 0.02 m per axis, body velocity 0.02 m/s per axis, attitude 0.002 rad per
angle (RTK-GNSS/INS grade, white); IMU specific force 0.03 m/s^2 white plus a constant bias
drawn per trial with 0.02 m/s^2 deviation per axis (not scaled), gyro 0.002 rad/s white,
orientation 0.002 rad per angle.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
import math
import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from amphib_dynamics import hull as _hull
from amphib_dynamics import land as _land
from amphib_dynamics.mcap_bag import BagWriter
from amphib_dynamics.params import SimParams, updated
from amphib_dynamics.scenario import Scenario, load_scenario, scenario_to_yaml
from amphib_dynamics.vehicle import AmphibVehicle, DriverCommand

__all__ = ['OUTSIDE_EFFECTS', 'TRIAL_EFFECTS', 'FIELD_TRIAL_YAML', 'NoiseModel', 'TruthRun',
           'calibrate', 'displacement_share', 'field_trial_scenario', 'make_vehicle_trial',
           'run_truth', 'strength_fraction', 'truth_params']

TRIAL_EFFECTS: tuple[str, ...] = (
    'air_drag', 'bulldozing_resistance', 'compaction_resistance', 'track_slip',
    'water_resistance', 'added_mass', 'wave_force')
#: Valid strength per outside effect (inclusive), unit in the comment.
_OUTSIDE_RANGE = {'driveline_efficiency': (0.0, 0.5),          # 1 (share of eta lost)
                  'internal_resistance_speed': (-1.0, 20.0),   # 1 (factor on b - 1)
                  'bow_buoyancy_deficit': (0.0, 0.3)}          # 1 (share of L lost)
#: Hidden effects that are NOT in the diagnosis library (amphib_rollid.vehicle.effects).
OUTSIDE_EFFECTS: tuple[str, ...] = tuple(_OUTSIDE_RANGE)
_ALL_EFFECTS = TRIAL_EFFECTS + OUTSIDE_EFFECTS

#: The field-trial scenario: flat sandy loam, accelerate through gears 1-3, coast, brake,
#: crawl in first gear down the 15 deg ramp into the water, full throttle afloat.
FIELD_TRIAL_YAML = """\
name: field_trial_ramp_entry
duration_s: 60.0
seed: 0
soil: sandy_loam
initial: {x_m: 0.0, y_m: 0.0, yaw_rad: 0.0, speed_mps: 0.0}
params:
  ramp: {crest_x_m: 180.0, slope_rad: 0.2618, length_m: 40.0, waterline_distance_m: 12.0}
driver:
  - {t_s: 0.0, throttle: 0.6, brake: 0.0, steering: 0.0, mode: auto, gear: 1}
  - {t_s: 3.0, gear: 2}
  - {t_s: 7.0, gear: 3, throttle: 0.7}
  - {t_s: 16.0, throttle: 0.0}
  - {t_s: 21.0, brake: 0.2}
  - {t_s: 25.0, brake: 0.0, throttle: 0.4, gear: 1}
  - {t_s: 42.0, throttle: 1.0}
"""

_MODE_CODE = {'auto': 0, 'land': 1, 'water': 2}


def field_trial_scenario(duration_s: float | None = None) -> Scenario:
    """The field-trial scenario (:data:`FIELD_TRIAL_YAML`), optionally shortened."""
    s = load_scenario(FIELD_TRIAL_YAML)
    return s if duration_s is None else replace(s, duration_s=float(duration_s))


@dataclass(frozen=True)
class NoiseModel:
    """Sensor noise of a field trial (see the module docstring); SI units."""

    level: float = 1.0
    position_m: float = 0.02
    velocity_mps: float = 0.02
    attitude_rad: float = 0.002
    accel_mps2: float = 0.03
    accel_bias_mps2: float = 0.02
    gyro_rps: float = 0.002

    def __post_init__(self) -> None:
        for name in ('level', 'position_m', 'velocity_mps', 'attitude_rad', 'accel_mps2',
                     'accel_bias_mps2', 'gyro_rps'):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and 0.0 <= v <= 100.0):
                raise ValueError(f'noise.{name} = {v!r}: valid range 0 .. 100')

    def describe(self) -> str:
        """One-line text for the metadata."""
        k = self.level
        return (f'white: odom position {k * self.position_m:g} m, velocity '
                f'{k * self.velocity_mps:g} m/s, attitude {k * self.attitude_rad:g} rad; IMU '
                f'accel {k * self.accel_mps2:g} m/s^2 + bias N(0, {self.accel_bias_mps2:g}) '
                f'per trial, gyro {k * self.gyro_rps:g} rad/s, orientation '
                f'{k * self.attitude_rad:g} rad')


def _drag_area_changes(p: SimParams, factor: float) -> dict[str, object]:
    """C_w A x ``factor``: the frontal area first (up to its 25 m^2 limit), then C_w."""
    target = p.vehicle.drag_coeff * p.vehicle.frontal_area_m2 * factor
    area = min(p.vehicle.frontal_area_m2 * factor, 25.0)
    return {'vehicle.frontal_area_m2': area, 'vehicle.drag_coeff': target / area}


def truth_params(p: SimParams, effect: str | None, strength: float, *,
                 wave_period_s: float = 4.0) -> SimParams:
    """The parameter set of the truth: ``p`` with one effect switched on / scaled.

    Parameters
    ----------
    p : SimParams
        Nominal (test-plan) parameters.
    effect : str or None
        One of :data:`TRIAL_EFFECTS` or :data:`OUTSIDE_EFFECTS`; None = no hidden effect.
    strength : float
        The effect's coefficient (see the module docstring).
    wave_period_s : float, s
        Wave period for ``wave_force``.
    """
    s = float(strength)
    if effect in _OUTSIDE_RANGE:
        lo, hi = _OUTSIDE_RANGE[effect]
        if not (math.isfinite(s) and lo <= s <= hi):
            raise ValueError(f'strength of {effect} = {s!r}: valid range {lo:g} .. {hi:g}')
    if effect is None or (s == 0.0 and effect in _ALL_EFFECTS):
        return p
    if effect == 'air_drag':
        return updated(p, _drag_area_changes(p, 1.0 + s))
    if effect == 'bulldozing_resistance':
        tr = math.tan(p.soil.friction_angle_rad)
        tb = (1.0 + s) * (tr + math.tan(p.vehicle.track_entry_angle_rad)) - tr
        return updated(p, {'vehicle.track_entry_angle_rad': math.atan(max(tb, 0.0))})
    if effect == 'compaction_resistance':
        ch: dict[str, object] = {}
        for g in ('soil', 'wet_soil'):
            soil = getattr(p, g)
            ch[f'{g}.k_c'] = soil.k_c * (1.0 + s) ** (-soil.n)
            ch[f'{g}.k_phi'] = soil.k_phi * (1.0 + s) ** (-soil.n)
        tr = math.tan(p.soil.friction_angle_rad)
        tb = (tr + math.tan(p.vehicle.track_entry_angle_rad)) / (1.0 + s) - tr
        ch['vehicle.track_entry_angle_rad'] = math.atan(max(tb, 0.0))
        return updated(p, ch)
    if effect == 'track_slip':
        # u_R = adhesion_factor (tan(phi) + c A/W) (params.adhesion_coeff): x (1 - s)
        return updated(p, {'soil.adhesion_factor': p.soil.adhesion_factor * (1.0 - s),
                           'wet_soil.adhesion_factor': p.wet_soil.adhesion_factor * (1.0 - s)})
    if effect == 'water_resistance':
        return updated(p, {'hull.resistance_coeff_n_s2_m2':
                           p.hull.resistance_coeff_n_s2_m2 * (1.0 + s)})
    if effect == 'added_mass':
        return updated(p, {'hull.added_mass_surge_frac': p.hull.added_mass_surge_frac + s})
    if effect == 'wave_force':
        return updated(p, {'water.wave_amplitude_m': s, 'water.wave_period_s': wave_period_s})
    if effect == 'internal_resistance_speed':
        # R_in = W (a + b V): b x (1 + s) (land.internal_resistance, Wong 2008)
        return updated(p, {'vehicle.internal_resistance_speed_n_per_t_kmh':
                           p.vehicle.internal_resistance_speed_n_per_t_kmh * (1.0 + s)})
    if effect == 'driveline_efficiency':
        return updated(p, {'driveline.efficiency': p.driveline.efficiency * (1.0 - s)})
    if effect == 'bow_buoyancy_deficit':
        # main hull box s L shorter at the bow: its centre moves s L / 2 aft; the side
        # bodies (placed relative to that centre) are moved back to where they were
        dx = 0.5 * p.hull.length_m * s
        return updated(p, {'hull.length_m': p.hull.length_m * (1.0 - s),
                           'hull.forward_m': p.hull.forward_m - dx,
                           'side_bodies.front_x_m': p.side_bodies.front_x_m + dx,
                           'side_bodies.rear_x_m': p.side_bodies.rear_x_m + dx})
    raise ValueError(f'effect = {effect!r}: valid {", ".join(_ALL_EFFECTS)} or None')


@dataclass(frozen=True)
class TruthRun:
    """The noise-free truth sampled at the odometry rate (generator side only)."""

    t_s: NDArray[np.float64]
    position_m: NDArray[np.float64]        # (N, 3) odom
    rpy_rad: NDArray[np.float64]           # (N, 3)
    velocity_body_mps: NDArray[np.float64]  # (N, 3)
    rate_body_rps: NDArray[np.float64]     # (N, 3)
    specific_force_mps2: NDArray[np.float64]  # (N, 3)
    phase: NDArray[np.int64]
    forces: dict[str, NDArray[np.float64]]
    wetted: NDArray[np.float64]
    driver_t_s: NDArray[np.float64]
    driver: tuple[DriverCommand, ...]


_FORCE_KEYS = ('traction', 'traction_demand', 'adhesion_limit', 'bulldozing_resistance',
               'compaction_resistance', 'air_drag', 'water_resistance', 'wave_force',
               'thrust', 'ground_support', 'internal_resistance')


def run_truth(scenario: Scenario, params: SimParams | None = None, *, dt_s: float = 0.001,
              rate_hz: float = 100.0, driver_rate_hz: float = 50.0) -> TruthRun:
    """Run the simulation the way the live sim would: driver input sampled at
    ``driver_rate_hz`` and held (zero-order) until the next message, 1 kHz steps."""
    p = params if params is not None else scenario.params
    n_steps = int(round(scenario.duration_s / dt_s))
    out_every = int(round(1.0 / (rate_hz * dt_s)))
    drv_every = int(round(1.0 / (driver_rate_hz * dt_s)))
    veh = AmphibVehicle(p, scenario.initial)
    n_out = n_steps // out_every + 1
    pos = np.empty((n_out, 3))
    rpy = np.empty((n_out, 3))
    vel = np.empty((n_out, 3))
    rate = np.empty((n_out, 3))
    sf = np.empty((n_out, 3))
    phase = np.empty(n_out, dtype=np.int64)
    wet = np.empty(n_out)
    forces = {k: np.empty(n_out) for k in _FORCE_KEYS}
    drv_t: list[float] = []
    drv: list[DriverCommand] = []
    cmd = scenario.driver.at(0.0)
    j = 0
    for k in range(n_steps + 1):
        if k % out_every == 0 and j < n_out:
            s = veh.snapshot()
            pos[j], rpy[j], vel[j] = s.position_m, s.rpy_rad, s.velocity_body_mps
            rate[j], sf[j] = s.angular_rate_body_rps, s.specific_force_body_mps2
            phase[j] = int(s.phase)
            wet[j] = s.wetted_fraction
            for key in _FORCE_KEYS:
                forces[key][j] = float(getattr(s.forces, key))
            j += 1
        if k == n_steps:
            break
        if k % drv_every == 0:
            cmd = scenario.driver.at(k * dt_s)
            drv_t.append(k * dt_s)
            drv.append(cmd)
        veh.step(dt_s, cmd)
    return TruthRun(t_s=np.arange(n_out, dtype=np.float64) * (out_every * dt_s),
                    position_m=pos, rpy_rad=rpy, velocity_body_mps=vel, rate_body_rps=rate,
                    specific_force_mps2=sf, phase=phase, forces=forces, wetted=wet,
                    driver_t_s=np.array(drv_t), driver=tuple(drv))


def _extra_force(effect: str, s: float, nominal: SimParams, tr: TruthRun) -> NDArray[np.float64]:
    """The hidden effect's extra longitudinal force along the truth run, N."""
    f = tr.forces
    if effect in ('air_drag', 'water_resistance', 'compaction_resistance'):
        key = {'air_drag': 'air_drag', 'water_resistance': 'water_resistance',
               'compaction_resistance': 'compaction_resistance'}[effect]
        return np.asarray(f[key] * s / (1.0 + s))
    if effect == 'bulldozing_resistance':
        return np.asarray(f['bulldozing_resistance'] * s / (1.0 + s))
    if effect == 'track_slip':
        lim_nominal = f['adhesion_limit'] / max(1.0 - s, 1e-6)
        nominal_t = np.sign(f['traction_demand']) * np.minimum(np.abs(f['traction_demand']),
                                                               lim_nominal)
        return np.asarray(nominal_t - f['traction'])
    if effect == 'added_mass':
        du = np.gradient(tr.velocity_body_mps[:, 0], tr.t_s)
        return np.asarray(s * nominal.vehicle.mass_kg * du * (tr.phase == 3))
    if effect == 'wave_force':
        return np.asarray(f['wave_force'])
    if effect == 'internal_resistance_speed':
        # R_in = W (a + b' V) with b' = b (1 + s): the extra part is s b V / (a + b' V) R_in
        v = nominal.vehicle
        a = v.internal_resistance_n_per_t
        b = v.internal_resistance_speed_n_per_t_kmh * (1.0 + s) * 3.6   # per m/s
        bv = b * np.abs(tr.velocity_body_mps[:, 0])
        share = np.divide(bv, a + bv, out=np.zeros_like(bv), where=(a + bv) > 0.0)
        return np.asarray(f['internal_resistance'] * share * s / (1.0 + s))
    if effect == 'driveline_efficiency':
        # the engine torque's share of the traction demand lost: s eta T_e i / r_z, at the
        # truth's speed, throttle and gear, where the tracks carry load
        d = nominal.driveline
        out = np.zeros(len(tr.t_s))
        i_drv = np.searchsorted(tr.driver_t_s, tr.t_s, side='right') - 1
        for j, (u, k) in enumerate(zip(tr.velocity_body_mps[:, 0], i_drv)):
            c = tr.driver[max(int(k), 0)]
            if c.mode == 'water' or tr.forces['ground_support'][j] <= 0.0:
                continue
            i_tot = _land.gear_ratio(d, c.gear) * d.final_drive_ratio
            om = _land.engine_speed(nominal, float(u), c.gear)
            out[j] = (s * d.efficiency * _land.engine_torque(d, om, c.throttle) * i_tot
                      / nominal.vehicle.sprocket_radius_m)
        return out
    raise ValueError(effect)


def displacement_share(p: SimParams) -> float:
    """Main hull's share of the displacement when floating level at the planned mass.

    The field trial floats with the side bodies partly immersed; the bow deficit takes a
    share ``s`` of the main hull box's volume only, i.e. ``s`` x this of the displacement.
    """
    boxes = _hull.vehicle_boxes(p)
    rho = p.water.density_kg_m3
    d0 = _hull.float_equilibrium(boxes, p.vehicle.mass_kg, rho)
    v_main = _hull.immersion(boxes[:1], 0.0, 0.0, d0)[0]
    return float(v_main * rho / p.vehicle.mass_kg)


def strength_fraction(effect: str, s: float, scenario: Scenario, *,
                      wave_period_s: float = 4.0) -> float:
    """RMS of the effect's extra force / RMS propulsive force, on the truth run.

    For ``bow_buoyancy_deficit`` (a vertical effect): the buoyancy lost when floating level
    at the planned draft / the weight, ``s`` x :func:`displacement_share`.
    """
    if effect == 'bow_buoyancy_deficit':
        return s * displacement_share(scenario.params)
    tr = run_truth(scenario, truth_params(scenario.params, effect, s,
                                          wave_period_s=wave_period_s))
    extra = _extra_force(effect, s, scenario.params, tr)
    drive = np.abs(tr.forces['traction']) + np.abs(tr.forces['thrust'])
    return float(np.sqrt(np.mean(extra ** 2)) / max(np.sqrt(np.mean(drive ** 2)), 1e-9))


def calibrate(effect: str, strength_frac: float, scenario: Scenario | None = None, *,
              wave_period_s: float = 4.0, upper: float | None = None,
              rel_tol: float = 0.05) -> float:
    """Smallest strength at which ``effect`` carries ``strength_frac`` of the RMS
    longitudinal force (within ``rel_tol`` above it).

    The fraction grows monotonically with the strength but not always linearly (track slip
    starts only where the demand meets the lowered adhesion limit), so: one proportional
    guess, then bisection on a bracket (about 6 truth runs).
    ``bow_buoyancy_deficit``: the lost buoyancy is linear in ``s``, solved directly.
    """
    scn = scenario if scenario is not None else field_trial_scenario()
    if effect == 'bow_buoyancy_deficit':
        return strength_frac / displacement_share(scn.params)
    hi = upper if upper is not None else {'track_slip': 0.95, 'added_mass': 1.5,
                                          'wave_force': 1.0, 'air_drag': 8.0,
                                          'driveline_efficiency': 0.5}.get(effect, 3.0)

    def frac(x: float) -> float:
        return strength_fraction(effect, x, scn, wave_period_s=wave_period_s)

    lo = 0.0
    s = min(0.1 * hi, hi)
    f = frac(s)
    if f > 0:
        guess = min(s * strength_frac / f * (1.0 + 0.5 * rel_tol), hi)
        fg = frac(guess)
        if strength_frac <= fg <= strength_frac * (1.0 + rel_tol):
            return guess
        if fg >= strength_frac:
            hi = guess
        else:
            lo = guess
    elif f < strength_frac:
        lo = s
    for _ in range(12):
        mid = 0.5 * (lo + hi)
        fm = frac(mid)
        if strength_frac <= fm <= strength_frac * (1.0 + rel_tol):
            return mid
        if fm >= strength_frac:
            hi = mid
        else:
            lo = mid
    return hi


def _quat(roll: float, pitch: float, yaw: float) -> dict[str, float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return {'x': sr * cp * cy - cr * sp * sy, 'y': cr * sp * cy + sr * cp * sy,
            'z': cr * cp * sy - sr * sp * cy, 'w': cr * cp * cy + sr * sp * sy}


def _stamp(t_s: float) -> dict[str, int]:
    ns = int(round(t_s * 1e9))
    return {'sec': ns // 1_000_000_000, 'nanosec': ns % 1_000_000_000}


def _vec(v: Sequence[float]) -> dict[str, float]:
    return {'x': float(v[0]), 'y': float(v[1]), 'z': float(v[2])}


def write_trial(tr: TruthRun, path: str | os.PathLike[str], *, noise: NoiseModel,
                seed: int, scenario: Scenario) -> Path:
    """Write a truth run with sensor noise as a field-trial MCAP (see the module docstring)."""
    rng = np.random.default_rng(seed)
    k = noise.level
    n = len(tr.t_s)
    pos = tr.position_m + rng.normal(0.0, k * noise.position_m, (n, 3))
    vel = tr.velocity_body_mps + rng.normal(0.0, k * noise.velocity_mps, (n, 3))
    att = tr.rpy_rad + rng.normal(0.0, k * noise.attitude_rad, (n, 3))
    bias = rng.normal(0.0, noise.accel_bias_mps2, 3)
    acc = tr.specific_force_mps2 + bias + rng.normal(0.0, k * noise.accel_mps2, (n, 3))
    gyr = tr.rate_body_rps + rng.normal(0.0, k * noise.gyro_rps, (n, 3))
    iatt = tr.rpy_rad + rng.normal(0.0, k * noise.attitude_rad, (n, 3))
    out = Path(path)
    meta = {'amphib_field_trial': {
        'scenario_yaml': scenario_to_yaml(scenario), 'noise_model': noise.describe(),
        'noise_level': f'{noise.level:g}', 'seed': str(seed),
        'odom_rate_hz': f'{1.0 / float(tr.t_s[1] - tr.t_s[0]):g}',
        'generator': 'amphib_dynamics.hidden_vehicle_effects'}}
    zeros36 = [0.0] * 36
    with BagWriter(out, metadata=meta) as w:
        w.add_topic('vehicle/odom', 'nav_msgs/msg/Odometry')
        w.add_topic('imu/data', 'sensor_msgs/msg/Imu', 'best_effort')
        w.add_topic('driver/input', 'amphib_msgs/msg/DriverInput')
        events = [(float(t), 1, i) for i, t in enumerate(tr.driver_t_s)]
        events += [(float(t), 0, i) for i, t in enumerate(tr.t_s)]
        events.sort()
        for t, kind, i in events:
            ns = int(round(t * 1e9))
            hdr = {'stamp': _stamp(t), 'frame_id': 'odom'}
            if kind == 1:
                c = tr.driver[i]
                w.write_msg('driver/input', {
                    'header': {'stamp': _stamp(t), 'frame_id': ''}, 'throttle': c.throttle,
                    'brake': c.brake, 'steering': c.steering,
                    'propulsion_mode': _MODE_CODE[c.mode], 'gear': c.gear}, ns)
                continue
            w.write_msg('vehicle/odom', {
                'header': hdr, 'child_frame_id': 'base_link',
                'pose': {'pose': {'position': _vec(pos[i]),
                                  'orientation': _quat(*att[i])}, 'covariance': zeros36},
                'twist': {'twist': {'linear': _vec(vel[i]), 'angular': _vec(gyr[i])},
                          'covariance': zeros36}}, ns)
            w.write_msg('imu/data', {
                'header': {'stamp': _stamp(t), 'frame_id': 'imu_link'},
                'orientation': _quat(*iatt[i]), 'orientation_covariance': [0.0] * 9,
                'angular_velocity': _vec(gyr[i]), 'angular_velocity_covariance': [0.0] * 9,
                'linear_acceleration': _vec(acc[i]),
                'linear_acceleration_covariance': [0.0] * 9}, ns)
    return out


def make_vehicle_trial(effect: str | None, *, strength: float | None = None,
                       strength_frac: float = 0.03, noise_level: float = 1.0, seed: int = 0,
                       out_path: str | os.PathLike[str],
                       scenario: Scenario | None = None) -> Path:
    """Make one field-trial MCAP with ``effect`` hidden (None = no hidden effect).

    Parameters
    ----------
    effect : str or None
        One of :data:`TRIAL_EFFECTS` or :data:`OUTSIDE_EFFECTS`.
    strength : float, optional
        The effect's coefficient; default :func:`calibrate` to ``strength_frac``.
    strength_frac : float
        Fraction of the RMS longitudinal force the effect carries (when ``strength`` is
        not given).
    noise_level : float
        Scale of the white sensor noise (:class:`NoiseModel`).
    seed : int
        Seeds the noise, the accelerometer bias and the wave period.
    out_path : path
        The ``.mcap`` file to write.
    scenario : Scenario, optional
        Default :func:`field_trial_scenario`.
    """
    if effect is not None and effect not in _ALL_EFFECTS:
        raise ValueError(f'effect = {effect!r}: valid {", ".join(_ALL_EFFECTS)} or None')
    scn = scenario if scenario is not None else field_trial_scenario()
    rng = np.random.default_rng([seed, 7])
    wave_period = float(rng.uniform(3.0, 7.0))
    s = 0.0
    if effect is not None:
        s = strength if strength is not None else calibrate(
            effect, strength_frac, scn, wave_period_s=wave_period)
    truth = run_truth(scn, truth_params(scn.params, effect, s, wave_period_s=wave_period))
    return write_trial(truth, out_path, noise=NoiseModel(level=noise_level), seed=seed,
                       scenario=scn)
