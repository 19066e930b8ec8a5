"""AmphibVehicle: land -> ramp stage 1 -> ramp stage 2 -> afloat (contract C).

One rigid body in the vertical plane of its heading (surge/heave/pitch), plus yaw and y
(kinematic skid steering on land, differential thrust afloat) and roll afloat.

Ground phases (LAND, RAMP_STAGE1, RAMP_STAGE2) use two generalised coordinates: ``s``, the
path position of the tracks' *rear contact edge* along the terrain (state ``xr``, its odom X,
and ``v = ds/dt``), and ``theta``, the bow-up rotation of the vehicle about that edge relative
to the ground (eq. 8; locked to 0 on LAND and in stage 1). Lagrange's equations of the body
with the edge constrained to the ramp give (``delta`` from eq. 2 on the track coordinate)::

    delta m s'' - m n_c theta''           - m x_c theta'^2 = Q_s
    -m n_c s''  + (I_y + m (a^2 + h^2)) theta''           = Q_theta

with ``(x_c, n_c)`` the CG relative to the edge in ramp axes, ``Q_s`` the force along the
ramp (eqs. 7, 8: F_T - F_BUG - R_c + (F_G - Q) sin(alpha) - F_WAV ...) and ``Q_theta`` the
moment of gravity, buoyancy and wave force about the edge. In stage 1 the ground takes the
moment (``theta`` locked) as long as ``Q_theta <= 0``; stage 2 starts on the step it turns
positive, i.e. when the buoyancy moment exceeds the gravity moment about the rear contact
edge (see water_entry.py for why the *rear* edge). F_N is the constraint force normal to the
ramp (eq. 7 in stage 1; with the inertial term of the rotation in stage 2).

Integration: semi-implicit (symplectic) Euler at a fixed step: velocities first with the
accelerations of the current state, then positions with the new velocities. A constant
acceleration is therefore integrated exactly in velocity. The hull's exact immersed volume
(hull.py) is recomputed every ``solver.hull_update_steps`` steps; in between the buoyancy is
corrected linearly with the water-plane area for the change of immersion (heave).

Velocity is continuous across every phase change: each switch maps the generalised
velocities of one phase to the next (CG velocity and pitch rate unchanged).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
import math

from amphib_dynamics import hull as _hull
from amphib_dynamics import land as _land
from amphib_dynamics import water_entry as _we
from amphib_dynamics.params import G_MPS2, SimParams


class Phase(IntEnum):
    """Phase of the water-entry sequence (== amphib_msgs/VehicleState constants)."""

    LAND = 0
    RAMP_STAGE1 = 1
    RAMP_STAGE2 = 2
    AFLOAT = 3


_MODES = ('auto', 'land', 'water')


@dataclass(frozen=True)
class DriverCommand:
    """Driver controls: throttle/brake 0..1, steering -1 (right) .. +1 (left), gear -1..5."""

    throttle: float = 0.0
    brake: float = 0.0
    steering: float = 0.0
    mode: str = 'auto'
    gear: int = 1

    def __post_init__(self) -> None:
        for name, lo in (('throttle', 0.0), ('brake', 0.0), ('steering', -1.0)):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, int | float) \
                    or not math.isfinite(val) or not lo <= val <= 1.0:
                raise ValueError(f'{name} = {val!r}: valid range {lo:g} .. 1')
            object.__setattr__(self, name, float(val))
        if self.mode not in _MODES:
            raise ValueError(f'mode = {self.mode!r}: valid {", ".join(_MODES)}')
        if isinstance(self.gear, bool) or not isinstance(self.gear, int) \
                or not -1 <= self.gear <= 5:
            raise ValueError(f'gear = {self.gear!r}: valid range -1 .. 5 (0 = neutral)')


@dataclass(frozen=True)
class InitialConditions:
    """Start pose on land: CG odom x/y (m, x as on flat ground), yaw (rad), speed (m/s)."""

    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0
    speed_mps: float = 0.0

    def __post_init__(self) -> None:
        for name, lim in (('x_m', 1e5), ('y_m', 1e5), ('yaw_rad', math.pi),
                          ('speed_mps', 30.0)):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, int | float) \
                    or not math.isfinite(val) or not -lim <= val <= lim:
                raise ValueError(f'{name} = {val!r}: valid range {-lim:g} .. {lim:g}')
            object.__setattr__(self, name, float(val))


@dataclass(frozen=True)
class ForceBreakdown:
    """Forces along the direction of travel, N (names == amphib_msgs/VehicleState)."""

    traction: float = 0.0
    traction_demand: float = 0.0
    adhesion_limit: float = 0.0
    slip: bool = False
    bulldozing_resistance: float = 0.0
    compaction_resistance: float = 0.0
    air_drag: float = 0.0
    grade_force: float = 0.0
    buoyancy: float = 0.0
    ground_support: float = 0.0
    wave_force: float = 0.0
    water_resistance: float = 0.0
    thrust: float = 0.0


@dataclass(frozen=True)
class VehicleSnapshot:
    """Full state at one instant (contract C)."""

    t_s: float
    phase: Phase
    position_m: tuple[float, float, float]
    rpy_rad: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]
    velocity_body_mps: tuple[float, float, float]
    angular_rate_body_rps: tuple[float, float, float]
    specific_force_body_mps2: tuple[float, float, float]
    forces: ForceBreakdown
    sinkage_m: float
    draft_m: float
    speed_mps: float
    engine_speed_rps: float
    engine_load: float
    track_speed_mps: float
    wetted_fraction: float
    gear: int
    events: tuple[str, ...] = field(default_factory=tuple)
    velocity_world_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    accel_world_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    support_point_m: float = 0.0
    theta_rad: float = 0.0


def _quat_from_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def _world_to_body(roll: float, pitch: float, yaw: float, v: tuple[float, float, float]
                   ) -> tuple[float, float, float]:
    """R^T v with R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    x1, y1, z1 = cy * v[0] + sy * v[1], -sy * v[0] + cy * v[1], v[2]
    cp, sp = math.cos(pitch), math.sin(pitch)
    x2, z2 = cp * x1 - sp * z1, sp * x1 + cp * z1
    cr, sr = math.cos(roll), math.sin(roll)
    return (x2, cr * y1 + sr * z2, -sr * y1 + cr * z2)


class AmphibVehicle:
    """The amphibious tracked vehicle (contract C); see the module docstring for the model."""

    def __init__(self, params: SimParams, initial: InitialConditions | None = None) -> None:
        self.params = params
        self._setup()
        self.reset(initial)

    # ------------------------------------------------------------------ constants
    def _setup(self) -> None:
        p = self.params
        v, h, r, d = p.vehicle, p.hull, p.ramp, p.driveline
        self._m = v.mass_kg
        self._w = v.mass_kg * G_MPS2
        self._delta = [_land.mass_factor(p, g) for g in range(-1, 6)]
        self._itot = [_land.gear_ratio(d, g) * d.final_drive_ratio for g in range(-1, 6)]
        self._a = v.contact_length_m / 2.0 + v.cg_forward_m  # rear edge -> CG, along track
        self._hcg = v.cg_height_m
        self._l = v.contact_length_m
        self._b = v.track_width_m
        self._iy = v.inertia_pitch_kgm2
        self._ip = v.inertia_pitch_kgm2 + self._m * (self._a ** 2 + self._hcg ** 2)
        self._xc = r.crest_x_m
        self._alpha = r.slope_rad
        self._tan_a = math.tan(r.slope_rad)
        self._x_end = r.crest_x_m + r.length_m * math.cos(r.slope_rad)
        self._z_bottom = -r.length_m * math.sin(r.slope_rad)
        self._z_water = -r.waterline_distance_m * math.sin(r.slope_rad)
        self._wl = r.waterline_distance_m
        self._wet_band = r.wet_band_m
        self._rho = p.water.density_kg_m3
        self._rho_g = self._rho * G_MPS2
        self._boxes = _hull.vehicle_boxes(p)
        self._reach = max(
            math.sqrt(b.cx ** 2 + b.cz ** 2) + math.sqrt(b.ax ** 2 + b.az ** 2) + b.ay
            for b in self._boxes)
        self._vol_float = self._m / self._rho
        d0 = _hull.float_equilibrium(self._boxes, self._m, self._rho)
        self._d_float = d0
        _, _, awp = _hull.immersion(self._boxes, 0.0, 0.0, d0)
        self._awp_float = awp
        self._soil_dry = _we.SoilBlend.from_soil(p.soil, self._b)
        self._soil_wet = _we.SoilBlend.from_soil(p.wet_soil, self._b)
        self._tan_entry = math.tan(v.track_entry_angle_rad)
        # afloat inertias and damping (linear equivalents, hull.py stiffness at level float)
        self._m_surge = self._m * (1.0 + h.added_mass_surge_frac)
        self._m_heave = self._m * (1.0 + h.added_mass_heave_frac)
        self._i_pitch = v.inertia_pitch_kgm2 * (1.0 + h.added_inertia_pitch_frac)
        self._i_roll = v.inertia_roll_kgm2 * (1.0 + p.roll.added_inertia_frac)
        k_heave = self._rho_g * awp
        self._c_heave = 2.0 * h.heave_damping_ratio * math.sqrt(k_heave * self._m_heave)
        k_pitch = _we.pitch_stiffness(self._boxes, self._m, self._rho, d0)
        self._c_pitch = 2.0 * h.pitch_damping_ratio * math.sqrt(max(k_pitch, 0.0)
                                                                 * self._i_pitch)
        self._wave = _we.RegularWave.from_params(p)
        self._hull_every = p.solver.hull_update_steps
        self._dt_nominal = p.solver.dt_s

    # ------------------------------------------------------------------ state
    def reset(self, initial: InitialConditions | None = None) -> None:
        """Back to the initial conditions (land, at rest unless ``speed_mps``)."""
        ic = initial if initial is not None else InitialConditions()
        self._ic = ic
        self._t = 0.0
        self._phase = Phase.LAND
        self._xr = ic.x_m - self._a  # rear contact edge, odom X (x_m is the CG X on flat land)
        self._y = ic.y_m
        self._yaw = ic.yaw_rad
        self._v = ic.speed_mps
        self._th = 0.0
        self._thd = 0.0
        self._thdd = 0.0
        self._acc = 0.0
        self._yaw_rate = 0.0
        # afloat state (valid in AFLOAT): CG X, Z, pitch (bow down), their rates; roll
        self._X = self._Z = self._pitch = 0.0
        self._u = self._wz = self._q = 0.0
        self._du = self._dw = self._dq = 0.0
        self._roll = self._p = self._dp = 0.0
        # hull cache
        self._k_hull = 0
        self._vol = 0.0
        self._cob = (0.0, 0.0, 0.0)
        self._awp = 0.0
        self._d_hull = 0.0
        self._wetted_once = False
        self._splashed = False
        self._fn = self._w * math.cos(self._slope_at(self._xr))
        self._low_support_s = 0.0
        self._events: tuple[str, ...] = ()
        self._slipping = False
        self._f = ForceBreakdown()
        self._sinkage = 0.0
        self._support_pt = self._l / 2.0
        self._eng = self.params.driveline.engine_idle_speed_rps
        self._load = 0.0
        self._track_speed = self._v
        self._gear = 1
        self._pose_ground()

    @property
    def t_s(self) -> float:
        """Simulated time since reset, s."""
        return self._t

    @property
    def phase(self) -> Phase:
        return self._phase

    def _slope_at(self, xr: float) -> float:
        return self._alpha if self._xc <= xr < self._x_end else 0.0

    def _pose_ground(self) -> None:
        """CG position and bow-down pitch from the ground state (xr, theta)."""
        xr = self._xr
        if xr < self._xc:
            zr = 0.0
        elif xr < self._x_end:
            zr = -(xr - self._xc) * self._tan_a
        else:
            zr = self._z_bottom
        frac = (xr - self._xc + self._l) / self._l  # kinematic crest: slope share of contact
        frac = 0.0 if frac < 0.0 else (1.0 if frac > 1.0 else frac)
        if xr >= self._x_end:
            frac = 0.0
        self._gamma = self._alpha * frac if frac < 1.0 else self._alpha
        pb = self._gamma - self._th
        cp, sp = math.cos(pb), math.sin(pb)
        self._pitch = pb
        self._X = xr + self._a * cp + self._hcg * sp
        self._Z = zr - self._a * sp + self._hcg * cp

    # ------------------------------------------------------------------ step
    def step(self, dt_s: float, cmd: DriverCommand) -> None:
        """Advance by one fixed step ``dt_s`` under ``cmd`` (1 kHz default)."""
        self._events = ()
        if self._phase == Phase.AFLOAT:
            self._step_afloat(dt_s, cmd)
        else:
            self._step_ground(dt_s, cmd)
        self._t += dt_s

    def _update_hull(self, d: float, roll: float, pitch: float) -> float:
        """Buoyant volume now: exact every N steps, linear heave correction in between."""
        self._k_hull -= 1
        if self._k_hull <= 0:
            self._k_hull = self._hull_every
            vol, cob, awp = _hull.immersion(self._boxes, roll, pitch, d)
            self._vol, self._cob, self._awp, self._d_hull = vol, cob, awp, d
            return vol
        if self._vol <= 0.0 and self._awp <= 0.0:
            return 0.0
        vol = self._vol + self._awp * (d - self._d_hull)
        return vol if vol > 0.0 else 0.0

    def _step_ground(self, dt: float, cmd: DriverCommand) -> None:
        m, w = self._m, self._w
        gear = cmd.gear
        self._gear = gear
        v = self._v
        gamma = self._gamma
        cg, sg = math.cos(gamma), math.sin(gamma)
        # --- buoyancy (hull.py), only once the hull can reach the water
        d = self._z_water - self._Z
        q_b = 0.0
        mq = 0.0
        if d > -self._reach:
            vol = self._update_hull(d, 0.0, self._pitch)
            if vol > 0.0:
                q_b = self._rho_g * vol
                cx, _, cz = self._cob
                cp, sp = math.cos(self._pitch), math.sin(self._pitch)
                rh = cp * cx + sp * cz      # CB ahead of CG, horizontal
                rz = -sp * cx + cp * cz     # CB above CG
                th = self._th
                ct, st = math.cos(th), math.sin(th)
                xcg = self._a * ct - self._hcg * st
                ncg = self._a * st + self._hcg * ct
                # CB relative to the edge, ramp axes (e_s down-slope, e_n normal)
                bs = xcg + rh * cg - rz * sg
                bn = ncg + rh * sg + rz * cg
                mq = q_b * (bs * cg + bn * sg)  # buoyancy moment about the edge, bow up
                if not self._wetted_once:
                    self._wetted_once = True
                    self._events = ('water_contact',)
                    if self._phase == Phase.LAND:
                        self._phase = Phase.RAMP_STAGE1
                if not self._splashed and vol > 0.25 * self._vol_float:
                    self._splashed = True
                    self._events = (*self._events, 'splash')
        th = self._th
        ct, st = math.cos(th), math.sin(th)
        xcg = self._a * ct - self._hcg * st
        ncg = self._a * st + self._hcg * ct
        mg = -w * (xcg * cg + ncg * sg)  # gravity moment about the edge (bow up +)
        q_theta = mg + mq
        # --- wave force (Froude-Krylov), zero in calm water
        fw_s = fw_n = 0.0
        if self._wave.active and q_b > 0.0:
            fx, fz = self._wave.force(self._t, self._X, self._y, self._yaw,
                                      self._vol / max(self._awp, 1e-9))
            fw_s = fx * cg - fz * sg
            fw_n = fx * sg + fz * cg
        # --- ground support F_N (constraint normal to the ground)
        if self._phase == Phase.RAMP_STAGE2:
            fn = m * (xcg * self._thdd - ncg * self._thd ** 2) + (w - q_b) * cg - fw_n
        else:
            fn = (w - q_b) * cg - fw_n  # Eq. (7), F_z row with dv_z/dt = 0
        self._fn = fn
        # support point from the moment balance about the edge (trapezoid, water_entry.py)
        if self._phase == Phase.RAMP_STAGE2:
            x_n = 0.0
        else:
            x_n = -q_theta / fn if fn > 1e-9 else 0.0
        self._support_pt = x_n
        l_eff = _we.effective_contact_length(self._l, x_n)
        # --- soil (dry -> wet along the ramp) and Bekker resistances, eqs. (4), (5)
        xi = (self._xr - self._xc) / math.cos(self._alpha) + 0.5 * self._l
        wet = 1.0 - (self._wl - xi) / self._wet_band if self._wet_band > 0 else \
            (1.0 if xi >= self._wl else 0.0)
        wet = 0.0 if wet < 0.0 else (1.0 if wet > 1.0 else wet)
        sd, sw = self._soil_dry, self._soil_wet
        if wet == 0.0:
            soil = sd
        elif wet == 1.0:
            soil = sw
        else:
            soil = sd.blend(sw, wet)
        fn_pos = fn if fn > 0.0 else 0.0
        if soil.rigid or fn_pos == 0.0:
            zs = 0.0
            f_bug = r_c = 0.0
        else:
            pres = fn_pos / (2.0 * self._b * l_eff)
            zs = (pres / soil.k_eq) ** soil.inv_n  # Eq. (5) solved for t_g
            f_bug = 2.0 * self._b * zs * pres * (soil.tan_phi + self._tan_entry)  # Eq. (4)
            r_c = 2.0 * self._b * soil.k_eq * zs ** (soil.n + 1.0) / (soil.n + 1.0)  # Bekker
        self._sinkage = zs
        # --- driveline traction, eq. (3) cap
        it = self._itot[gear + 1]
        drive_tracks = cmd.mode != 'water'
        if it != 0.0 and drive_tracks:
            dp = self.params.driveline
            omega = abs(v) * it / self.params.vehicle.sprocket_radius_m
            if omega < dp.engine_idle_speed_rps:
                omega = dp.engine_idle_speed_rps
            te = _land.engine_torque(dp, omega, cmd.throttle)
            demand = te * it * dp.efficiency / self.params.vehicle.sprocket_radius_m
            if gear < 0:
                demand = -demand
            t_full = _land.engine_torque(dp, omega, 1.0)
            self._load = te / t_full if t_full > 0 else 0.0
        else:
            omega = self.params.driveline.engine_idle_speed_rps
            demand = 0.0
            self._load = 0.0
        self._eng = omega
        lim = soil.u_r * fn_pos  # Eq. (3)
        brake = cmd.brake * self.params.vehicle.max_brake_force_n
        vs = v / 0.05
        vs = -1.0 if vs < -1.0 else (1.0 if vs > 1.0 else vs)  # regularised sign(v)
        f_ground = demand - brake * vs
        slip = abs(f_ground) > lim
        ft = math.copysign(lim, f_ground) if slip else f_ground
        traction = math.copysign(min(abs(demand), lim), demand) if slip else demand
        if slip and not self._slipping:
            self._events = (*self._events, 'slip')
        self._slipping = slip
        self._track_speed = v * (1.0 + (abs(f_ground) - lim) / lim) if slip and lim > 0 else v
        # --- air drag, eq. (6), relative to the wind along the heading
        air = self.params.air
        cy, sy = math.cos(self._yaw), math.sin(self._yaw)
        v_h = v * cg
        v_rel = v_h - (air.wind_x_mps * cy + air.wind_y_mps * sy)
        veh = self.params.vehicle
        f_l = 0.5 * air.density_kg_m3 * v_rel * abs(v_rel) * veh.drag_coeff * \
            veh.frontal_area_m2  # Eq. (6)
        # water jets help once immersed (mode auto/water)
        thrust = 0.0
        if cmd.mode != 'land' and q_b > 0.0:
            thrust = self._jet_thrust(v_h, cmd.throttle) * min(q_b / w, 1.0)
        # --- generalised force along the ramp, eqs. (1), (7), (8)
        grade = (w - q_b) * sg
        q_s = ft - (f_bug + r_c) * vs + grade - f_l * cg + thrust * cg + fw_s
        delta_m = self._delta[gear + 1] * m
        if self._phase == Phase.RAMP_STAGE1 and q_theta > 0.0:
            self._phase = Phase.RAMP_STAGE2  # buoyancy moment > gravity moment (eq. 8)
            self._events = (*self._events, 'stage2')
        if self._phase == Phase.RAMP_STAGE2:
            b_ = -m * ncg
            r1 = q_s + m * xcg * self._thd ** 2
            det = delta_m * self._ip - b_ * b_
            acc = (r1 * self._ip - b_ * q_theta) / det
            thdd = (delta_m * q_theta - b_ * r1) / det
        else:
            acc = q_s / delta_m  # Eq. (1) / (7): delta m dv/dt = sum F_x
            thdd = 0.0
        # hold still when the resistances exceed the drive at rest (static friction)
        if v == 0.0 and abs(ft + grade + thrust * cg + fw_s - f_l * cg) <= f_bug + r_c \
                and thdd == 0.0:
            acc = 0.0
        self._acc = acc
        self._thdd = thdd
        # --- semi-implicit Euler
        v_new = v + acc * dt
        if v != 0.0 and v_new * v < 0.0 and (brake > 0.0 or demand == 0.0):
            v_new = 0.0  # brakes/resistances stop the vehicle, they do not reverse it
        self._v = v_new
        if thdd != 0.0 or self._thd != 0.0:
            self._thd += thdd * dt
            self._th += self._thd * dt
            if self._th < 0.0:
                self._th = 0.0
                self._thd = max(self._thd, 0.0)
        self._xr += v_new * cg * cy * dt
        self._y += v_new * cg * sy * dt
        vmax = 1.0 if abs(v_new) < 1.0 else abs(v_new)
        self._yaw_rate = cmd.steering * veh.max_yaw_rate_rps * (v_new / vmax if v_new else 0.0)
        self._yaw += self._yaw_rate * dt
        # forces report
        self._f = ForceBreakdown(
            traction=traction, traction_demand=demand, adhesion_limit=lim, slip=slip,
            bulldozing_resistance=f_bug, compaction_resistance=r_c, air_drag=f_l,
            grade_force=grade, buoyancy=q_b, ground_support=fn_pos, wave_force=fw_s,
            water_resistance=0.0, thrust=thrust)
        if self._phase == Phase.RAMP_STAGE2:
            lost = fn < self.params.solver.afloat_support_frac * w
            self._low_support_s = self._low_support_s + dt if lost else 0.0
            if fn < 0.0 or (lost and self._low_support_s >= self.params.solver.afloat_hold_s):
                self._pose_ground()
                self._to_afloat()
                return
        self._pose_ground()

    def _jet_thrust(self, u: float, throttle: float) -> float:
        d = self.params.driveline
        frac = 1.0 - u / d.thrust_zero_speed_mps
        return d.bollard_thrust_n * throttle * (frac if frac > 0.0 else 0.0)

    def _ground_cg_velocity(self) -> tuple[float, float, float]:
        """CG velocity (horizontal along heading, vertical) and pitch rate in ground phases."""
        ct, st = math.cos(self._th), math.sin(self._th)
        xcg = self._a * ct - self._hcg * st
        ncg = self._a * st + self._hcg * ct
        xd = self._v - ncg * self._thd   # ramp axes
        nd = xcg * self._thd
        cg, sg = math.cos(self._gamma), math.sin(self._gamma)
        return xd * cg + nd * sg, -xd * sg + nd * cg, -self._thd

    def _ground_cg_accel(self) -> tuple[float, float]:
        ct, st = math.cos(self._th), math.sin(self._th)
        xcg = self._a * ct - self._hcg * st
        ncg = self._a * st + self._hcg * ct
        xdd = self._acc - ncg * self._thdd - xcg * self._thd ** 2
        ndd = xcg * self._thdd - ncg * self._thd ** 2
        cg, sg = math.cos(self._gamma), math.sin(self._gamma)
        return xdd * cg + ndd * sg, -xdd * sg + ndd * cg

    def _to_afloat(self) -> None:
        """Switch to free floating with the CG velocity and pitch rate of the ground state."""
        vh, vz, q = self._ground_cg_velocity()
        self._u, self._wz, self._q = vh, vz, q
        self._roll = 0.0
        self._p = 0.0
        self._phase = Phase.AFLOAT
        self._events = (*self._events, 'afloat')
        self._k_hull = 0

    def _step_afloat(self, dt: float, cmd: DriverCommand) -> None:
        d = self._z_water - self._Z
        vol = self._update_hull(d, self._roll, self._pitch)
        q_b = self._rho_g * vol
        cx, cy_, cz = self._cob
        rh, ry, _ = _hull.body_to_level(self._roll, self._pitch, (cx, cy_, cz))
        u = self._u
        thrust = 0.0
        if cmd.mode != 'land':
            thrust = self._jet_thrust(u, cmd.throttle)
        k = self.params.hull.resistance_coeff_n_s2_m2
        r_w = k * u * abs(u)
        air = self.params.air
        cyw, syw = math.cos(self._yaw), math.sin(self._yaw)
        v_rel = u - (air.wind_x_mps * cyw + air.wind_y_mps * syw)
        veh = self.params.vehicle
        f_l = 0.5 * air.density_kg_m3 * v_rel * abs(v_rel) * veh.drag_coeff * \
            veh.frontal_area_m2  # Eq. (6)
        fwx = fwz = 0.0
        if self._wave.active and vol > 0.0:
            fwx, fwz = self._wave.force(self._t, self._X, self._y, self._yaw,
                                        vol / max(self._awp, 1e-9))
        du = (thrust - r_w - f_l + fwx) / self._m_surge
        dw = (q_b - self._w - self._c_heave * self._wz + fwz) / self._m_heave
        m_pitch = -rh * q_b  # buoyancy ahead of the CG lifts the bow (pitch is bow-down +)
        dq = (m_pitch - self._c_pitch * self._q) / self._i_pitch
        rp = self.params.roll
        pr = self._p
        m_roll = ry * q_b  # hydrostatic roll moment (REP-103: + lifts the left side)
        dp = (m_roll - rp.linear_damping_n_m_s * pr
              - rp.quadratic_damping_n_m_s2 * abs(pr) * pr) / self._i_roll
        # TODO(dyn-roll): replace the roll line above by roll.py's model when it lands.
        m_yaw = thrust * cmd.steering * self.params.driveline.thrust_arm_m
        dr = (m_yaw - self.params.hull.yaw_damping_n_m_s * self._yaw_rate) / \
            veh.inertia_yaw_kgm2
        self._du, self._dw, self._dq, self._dp = du, dw, dq, dp
        self._u += du * dt
        self._wz += dw * dt
        self._q += dq * dt
        self._p += dp * dt
        self._yaw_rate += dr * dt
        self._X += self._u * cyw * dt
        self._y += self._u * syw * dt
        self._Z += self._wz * dt
        self._pitch += self._q * dt
        self._roll += self._p * dt
        self._yaw += self._yaw_rate * dt
        self._fn = 0.0
        self._sinkage = 0.0
        self._eng = self.params.driveline.engine_idle_speed_rps + cmd.throttle * (
            self.params.driveline.engine_max_speed_rps
            - self.params.driveline.engine_idle_speed_rps)
        self._load = cmd.throttle
        self._track_speed = 0.0
        self._gear = cmd.gear
        self._f = ForceBreakdown(buoyancy=q_b, wave_force=fwx, water_resistance=r_w,
                                 thrust=thrust, air_drag=f_l)

    # ------------------------------------------------------------------ output
    def snapshot(self) -> VehicleSnapshot:
        """The state now (contract C)."""
        if self._phase == Phase.AFLOAT:
            vh, vz, q = self._u, self._wz, self._q
            ah, az = self._du, self._dw
            roll, p_rate = self._roll, self._p
            speed = self._u
        else:
            vh, vz, q = self._ground_cg_velocity()
            ah, az = self._ground_cg_accel()
            roll, p_rate = 0.0, 0.0
            speed = self._v
        pitch, yaw = self._pitch, self._yaw
        cy, sy = math.cos(yaw), math.sin(yaw)
        vel_w = (vh * cy, vh * sy, vz)
        acc_w = (ah * cy, ah * sy, az)
        vb = _world_to_body(roll, pitch, yaw, vel_w)
        fb = _world_to_body(roll, pitch, yaw, (acc_w[0], acc_w[1], acc_w[2] + G_MPS2))
        # body rates for small combined angles: p ~ roll rate, q ~ pitch rate, r ~ yaw rate
        ang = (p_rate, q, self._yaw_rate)
        d = self._z_water - self._Z
        n = _hull.up_in_body(roll, pitch)
        keel = min(n[0] * b.cx - abs(n[0]) * b.ax + n[1] * b.cy - abs(n[1]) * b.ay
                   + n[2] * b.cz - abs(n[2]) * b.az for b in self._boxes)
        draft = max(d - keel, 0.0)
        wetted = min(self._vol / self._vol_float, 1.0) if self._wetted_once else 0.0
        return VehicleSnapshot(
            t_s=self._t, phase=self._phase, position_m=(self._X, self._y, self._Z),
            rpy_rad=(roll, pitch, yaw), quat_xyzw=_quat_from_rpy(roll, pitch, yaw),
            velocity_body_mps=vb, angular_rate_body_rps=ang, specific_force_body_mps2=fb,
            forces=self._f, sinkage_m=self._sinkage, draft_m=draft, speed_mps=speed,
            engine_speed_rps=self._eng, engine_load=min(max(self._load, 0.0), 1.0),
            track_speed_mps=self._track_speed, wetted_fraction=max(wetted, 0.0),
            gear=self._gear, events=self._events, velocity_world_mps=vel_w,
            accel_world_mps2=acc_w, support_point_m=self._support_pt, theta_rad=self._th)
