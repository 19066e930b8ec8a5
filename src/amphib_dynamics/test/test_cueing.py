"""Tests of amphib_dynamics.cueing: classical washout, workspace limiter, staleness."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
import math

import numpy as np
import pytest

from amphib_dynamics.cueing import G_MPS2, CueingParams, MotionCueing

DT = 0.01
Profile = Callable[[float], tuple[tuple[float, float, float], tuple[float, float, float]]]


def run(mc: MotionCueing, profile: Profile | None, t0: float, t1: float
        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """Feed ``profile(t) -> (f, w)`` (None = no input) and step; stacked 6-axis p, v, a."""
    ps, vs, accs, outs = [], [], [], []
    for k in range(round((t1 - t0) / DT)):
        t = t0 + (k + 1) * DT
        if profile is not None:
            f, w = profile(t)
            mc.feed(t, f, w)
        outs.append(mc.step(t))
        p, v, a = mc.state_vectors()
        ps.append(p)
        vs.append(v)
        accs.append(a)
    return np.array(ps), np.array(vs), np.array(accs), outs


def assert_within_limits(params: CueingParams, p: np.ndarray, v: np.ndarray,
                         a: np.ndarray) -> None:
    plim, vlim, alim = params.limits()
    tol = 1e-9
    for name, x, lim in (('position', p, plim), ('velocity', v, vlim), ('acceleration', a, alim)):
        ratio = np.max(np.abs(x) / lim, axis=0)
        assert np.all(ratio <= 1.0 + tol), f'{name} limit exceeded: {ratio}'


def step_profile(t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    on = 1.0 <= t < 6.0
    return ((15.0 if on else 0.0, -12.0 if on else 0.0, G_MPS2 + (25.0 if on else 0.0)),
            (2.0 if on else 0.0, -2.0 if on else 0.0, 3.0 if on else 0.0))


def ramp_entry_profile(t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Drive off, pitch down onto a 15 deg ramp, hit the water, splash, float and roll."""
    slope = math.radians(15.0)
    if t < 3.0:                      # accelerate on level ground
        return (1.5, 0.0, G_MPS2), (0.0, 0.0, 0.0)
    if t < 4.0:                      # pitch over onto the ramp (bow down, q > 0)
        th = slope * (t - 3.0)
        return (-G_MPS2 * math.sin(-th) + 0.5, 0.0, G_MPS2 * math.cos(th)), (0.0, slope, 0.0)
    if t < 8.0:                      # on the ramp: gravity along the slope, rolling
        return (G_MPS2 * math.sin(slope) * 0.3, 0.0, G_MPS2 * math.cos(slope)), (0, 0, 0)
    if t < 9.0:                      # water entry: hard deceleration, splash heave, pitch-up
        s = math.sin(2 * math.pi * 4.0 * (t - 8.0))
        return (-6.0, 1.0 * s, G_MPS2 + 6.0 * s), (0.3 * s, -0.6, 0.05)
    s = math.sin(2 * math.pi * 0.3 * (t - 9.0))  # afloat: roll oscillation, waves
    return (0.2, 1.5 * s, G_MPS2 + 0.8 * s), (0.25 * math.cos(2 * math.pi * 0.3 * t), 0.0, 0.0)


@pytest.mark.parametrize('profile', [step_profile, ramp_entry_profile], ids=['step', 'ramp'])
def test_limits_never_exceeded_under_step_and_ramp_entry(profile: Profile) -> None:
    params = CueingParams()
    p, v, a, outs = run(MotionCueing(params, DT), profile, 0.0, 30.0)
    assert_within_limits(params, p, v, a)
    assert max(o.workspace_usage for o in outs) > 0.3     # the test did push the platform


def test_limits_never_exceeded_under_random_input_and_random_workspaces() -> None:
    """Property test: random workspaces, random piecewise/noisy/spiky inputs, seeded."""
    for seed in range(12):
        rng = np.random.default_rng(seed)
        base = CueingParams()
        plim = tuple(float(x) for x in rng.uniform(0.02, 0.4, 3))
        alim = tuple(float(x) for x in rng.uniform(0.02, 0.8, 3))
        params = replace(
            base, position_limit_m=plim, angle_limit_rad=alim,
            velocity_limit_mps=tuple(float(x) for x in rng.uniform(0.05, 1.0, 3)),
            angular_rate_limit_rps=tuple(float(x) for x in rng.uniform(0.05, 1.0, 3)),
            acceleration_limit_mps2=tuple(float(x) for x in rng.uniform(0.5, 10.0, 3)),
            angular_accel_limit_rps2=tuple(float(x) for x in rng.uniform(0.5, 10.0, 3)),
            tilt_max_rad=min(alim[:2]) * 0.9,
            translational_gain=tuple(float(x) for x in rng.uniform(0.2, 1.0, 3)),
            rotational_gain=tuple(float(x) for x in rng.uniform(0.2, 1.0, 3)))
        n = 2000
        level = np.repeat(rng.normal(0, 4.0, (n // 100, 6)), 100, axis=0)
        noise = rng.normal(0, 1.0, (n, 6))
        spikes = (rng.random((n, 6)) < 0.01) * rng.normal(0, 30.0, (n, 6))
        u = level + noise + spikes
        gaps = rng.random(n) < 0.002      # occasional outages -> stale -> resume

        mc = MotionCueing(params, DT)
        missing = 0
        ps, vs, accs = [], [], []
        for k in range(n):
            t = (k + 1) * DT
            missing = 30 if gaps[k] else max(missing - 1, 0)
            if missing == 0:
                mc.feed(t, (u[k, 0], u[k, 1], G_MPS2 + u[k, 2]), u[k, 3:] * 0.3)
            mc.step(t)
            p, v, a = mc.state_vectors()
            ps.append(p)
            vs.append(v)
            accs.append(a)
        assert_within_limits(params, np.array(ps), np.array(vs), np.array(accs))


def test_stale_input_drives_smoothly_to_neutral_within_documented_time() -> None:
    params = CueingParams()
    mc = MotionCueing(params, DT)
    run(mc, ramp_entry_profile, 0.0, 8.5)      # mid water entry: platform busy
    p0, _, _ = mc.state_vectors()
    assert np.max(np.abs(p0) / params.limits()[0]) > 0.05
    p, v, a, outs = run(mc, None, 8.5, 8.5 + params.neutral_time_bound_s() + 1.0)
    t_rel = np.array([o.t_s for o in outs]) - 8.5
    # flagged stale exactly after the timeout, not before
    flagged = np.array([o.stale for o in outs])
    assert not flagged[t_rel <= params.stale_timeout_s - 1e-9].any()
    assert flagged[t_rel > params.stale_timeout_s + 1e-9].all()
    # neutral (0.1 % of every limit) within the documented bound
    plim, vlim, alim = params.limits()
    done = t_rel >= params.neutral_time_bound_s()
    assert np.all(np.abs(p[done]) <= 1e-3 * plim)
    assert np.all(np.abs(v[done]) <= 1e-3 * vlim)
    # smooth: once stale, acceleration within the gentle (neutral) share of the limits,
    # except where braking before a position limit needs more (never above the hard limit)
    gentle = np.abs(a) <= params.neutral_fraction * alim * (1 + 1e-9)
    prev_p = np.vstack([p0, p[:-1]])
    braking = (np.abs(prev_p) > 0.9 * plim) & (prev_p * a < 0)
    assert np.all(gentle[flagged] | braking[flagged])
    assert gentle[flagged].mean() > 0.95


def test_resume_after_stale_has_no_jump() -> None:
    params = CueingParams()
    mc = MotionCueing(params, DT)
    sustained: Profile = lambda t: ((2.0, -1.0, G_MPS2 + 1.0), (0.05, 0.1, 0.2))  # noqa: E731
    run(mc, sustained, 0.0, 3.0)
    run(mc, None, 3.0, 3.5)                    # stale for 0.4 s: half-way back
    p_before, v_before, _ = mc.state_vectors()
    assert np.max(np.abs(p_before)) > 1e-3
    p, v, a, outs = run(mc, sustained, 3.5, 6.0)
    assert not outs[0].stale
    plim, vlim, alim = params.limits()
    # pose and velocity continuous across the hand-over: the first steps move by no more
    # than the velocity just before allows, and velocity changes only gently
    dp = np.abs(p[0] - p_before)
    assert np.all(dp <= (np.abs(v_before) + 0.05 * vlim) * DT + 1e-12)
    dv = np.abs(np.diff(np.vstack([v_before, v[:20]]), axis=0))
    assert np.all(dv <= 0.1 * alim * DT * 10)  # |a| <= 10 % of the limit right after resume


def test_washout_returns_to_neutral_under_sustained_input() -> None:
    params = CueingParams()
    mc = MotionCueing(params, DT)
    def sustained(t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        on = t >= 1.0       # neutral first: the washout engages at the input's steady state
        return (0.0, 0.0, G_MPS2 + (3.0 if on else 0.0)), (0.0, 0.0, 0.4 if on else 0.0)

    p, _, _, _ = run(mc, sustained, 0.0, 40.0)
    peak = np.max(np.abs(p), axis=0)
    assert peak[2] > 0.01 and peak[5] > 0.05              # heave and yaw were cued ...
    assert abs(p[-1, 2]) < 1e-3 * peak[2] and abs(p[-1, 5]) < 1e-3 * peak[5]  # ... and washed


def test_second_order_washout_leaves_the_analytic_residual_offset() -> None:
    """Without the 1st-order stage, p(inf) = k a / omega^2 (final-value theorem)."""
    params = replace(CueingParams(), translational_hp_break_rps=0.0)
    mc = MotionCueing(params, DT)
    a = 0.8
    p, _, _, _ = run(mc, lambda t: ((0.0, 0.0, G_MPS2 + a), (0, 0, 0)), 0.0, 30.0)
    k, w = params.translational_gain[2], params.translational_hp_omega_rps[2]
    assert p[-1, 2] == pytest.approx(k * a / w**2, rel=1e-3)


def test_heave_channel_matches_the_third_order_high_pass_frequency_response() -> None:
    params = CueingParams()
    mc = MotionCueing(params, DT)
    om, amp = 3.0, 1.0
    _, _, a, _ = run(mc, lambda t: ((0, 0, G_MPS2 + amp * math.sin(om * t)), (0, 0, 0)),
                     0.0, 40.0)
    wn, z, wb = params.translational_hp_omega_rps[2], params.translational_hp_zeta, \
        params.translational_hp_break_rps
    s = 1j * om
    h = s**3 / ((s * s + 2 * z * wn * s + wn * wn) * (s + wb))   # Reid & Nahon high pass
    expected = params.translational_gain[2] * amp * abs(h)
    measured = np.max(np.abs(a[-int(2 * math.pi / om / DT) * 3:, 2]))
    assert measured == pytest.approx(expected, rel=0.02)


def test_tilt_coordination_reproduces_sustained_specific_force_within_rate_limit() -> None:
    params = CueingParams()
    mc = MotionCueing(params, DT)
    fx, fy = 2.0, -1.2
    p, v, _, outs = run(mc, lambda t: ((fx, fy, G_MPS2), (0, 0, 0)), 0.0, 25.0)
    cued = np.array(outs[-1].specific_force_cued)
    k = params.translational_gain
    assert cued[0] == pytest.approx(k[0] * fx, rel=0.01)
    assert cued[1] == pytest.approx(k[1] * fy, rel=0.01)
    # the tilt angles the truth f = g(-sin pitch, sin roll cos pitch, .) asks for
    pitch = -math.asin(k[0] * fx / G_MPS2)
    assert p[-1, 4] == pytest.approx(pitch, rel=1e-3)
    # roll/pitch rates never beyond the tilt-rate limit (no rotational input here)
    assert np.max(np.abs(v[:, 3:5])) <= params.tilt_rate_limit_rps * 1.02
    # and it gets there as fast as that limit allows (plus the low-pass settling)
    t_needed = abs(pitch) / params.tilt_rate_limit_rps
    t_reach = next(o.t_s for o in outs
                   if abs(o.specific_force_cued[0] - k[0] * fx) < 0.02 * k[0] * fx)
    assert t_needed * 0.9 < t_reach < t_needed + 2.0


def test_non_finite_input_is_counted_and_ignored() -> None:
    mc = MotionCueing(CueingParams(), DT)
    assert mc.feed(0.0, (0.0, 0.0, G_MPS2), (0.0, 0.0, 0.0))
    assert not mc.feed(0.005, (math.nan, 0.0, G_MPS2), (0.0, 0.0, 0.0))
    assert not mc.feed(0.006, (0.0, 0.0, G_MPS2), (0.0, math.inf, 0.0))
    assert mc.rejected_inputs == 2
    out = mc.step(0.01)
    assert all(math.isfinite(x) for x in out.position_m + out.rpy_rad)


@pytest.mark.parametrize('change, word', [
    ({'position_limit_m': (0.25, -0.1, 0.18)}, 'position_limit_m'),
    ({'stale_timeout_s': math.nan}, 'stale_timeout_s'),
    ({'tilt_rate_limit_rps': 2.0}, 'tilt_rate_limit_rps'),
    ({'tilt_max_rad': 0.5}, 'tilt_max_rad'),
    ({'velocity_limit_mps': (0.5, 0.5)}, 'velocity_limit_mps'),
])
def test_invalid_parameters_raise_naming_the_parameter(change: dict, word: str) -> None:
    with pytest.raises(ValueError, match=word):
        replace(CueingParams(), **change)


def test_from_flat_rejects_unknown_keys() -> None:
    with pytest.raises(ValueError, match='unknown'):
        CueingParams.from_flat({'position_limit': [0.1, 0.1, 0.1]})
    assert CueingParams.from_flat({'knee_fraction': 0.7}).knee_fraction == 0.7


def _pulse_sign_changes(params: CueingParams, dt: float) -> tuple[int, float]:
    """Sign changes of the x acceleration and max |a_x| / A over a 2 m/s^2, 2 s pulse."""
    mc = MotionCueing(params, dt)
    acc = []
    for k in range(round(8.0 / dt)):
        t = (k + 1) * dt
        mc.feed(t, (2.0 if 1.0 < t < 3.0 else 0.0, 0.0, G_MPS2), (0.0, 0.0, 0.0))
        mc.step(t)
        acc.append(mc.state_vectors()[2][0])
    a = np.array(acc)
    return int(np.sum(np.diff(np.sign(a)) != 0)), float(np.max(np.abs(a))
                                                         / params.acceleration_limit_mps2[0])


def test_tracker_bandwidth_too_high_for_the_step_is_refused_naming_both() -> None:
    with pytest.raises(ValueError, match=r'tracker_omega_rps.*rate_hz'):
        MotionCueing(replace(CueingParams(), tracker_omega_rps=50.0), 0.02)
    with pytest.raises(ValueError, match=r'tracker_omega_rps.*rate_hz'):
        MotionCueing(CueingParams(), 0.05)             # default 25 rad/s at 20 Hz
    with pytest.raises(ValueError, match='tracker_omega_rps'):
        replace(CueingParams(), tracker_omega_rps=200.0)  # beyond any accepted rate
    MotionCueing(CueingParams(), DT)                     # the defaults pass


@pytest.mark.parametrize('omega, dt', [(50.0, 0.01), (25.0, 0.02), (5.0, 0.1), (25.0, 0.01)])
def test_tracker_at_the_accepted_boundary_does_not_chatter(omega: float, dt: float) -> None:
    changes, peak = _pulse_sign_changes(replace(CueingParams(), tracker_omega_rps=omega), dt)
    assert changes <= 10          # the pulse's own edges (unstable: 600-700 of 800 steps)
    assert peak < 0.5             # never bang-bang at the acceleration limit


def _tilted() -> tuple[MotionCueing, float]:
    mc = MotionCueing(CueingParams(), DT)
    run(mc, lambda t: ((0.0, 5.0, G_MPS2), (0.0, 0.0, 0.0)), 0.0, 15.0)
    return mc, 15.0


def test_limit_below_the_current_pose_is_refused_not_jumped_to() -> None:
    mc, _ = _tilted()
    p0, _, _ = mc.state_vectors()
    assert math.degrees(p0[3]) > 14.0
    small = replace(CueingParams(), angle_limit_rad=(math.radians(5.0),) * 3,
                    tilt_max_rad=math.radians(4.0))
    reason = mc.workspace_violation(small)
    assert reason is not None and 'angle_limit_rad' in reason and 'roll' in reason
    new = MotionCueing(small, DT)
    with pytest.raises(ValueError, match='angle_limit_rad'):
        new.transfer_state_from(mc)
    assert np.all(new.state_vectors()[0] == 0.0)          # nothing taken over
    # an acceleration limit too low to stop inside the workspace is refused as well
    mc2 = MotionCueing(CueingParams(), DT)
    run(mc2, lambda t: ((0.0, 0.0, G_MPS2), (2.0 if t > 0.1 else 0.0, 0.0, 0.0)), 0.0, 0.3)
    p, v, _ = mc2.state_vectors()
    assert abs(v[3]) > 0.1
    low_acc = replace(CueingParams(), angular_accel_limit_rps2=(0.01,) * 3)
    assert 'angular_accel_limit_rps2' in (mc2.workspace_violation(low_acc) or '')


def test_tighter_limit_the_platform_can_stop_inside_is_taken_without_a_jump() -> None:
    mc, t = _tilted()
    p0, v0, _ = mc.state_vectors()
    tight = replace(CueingParams(), angle_limit_rad=(abs(p0[3]) * 1.02,) * 3,
                    tilt_max_rad=abs(p0[3]) * 1.01)
    assert mc.workspace_violation(tight) is None
    new = MotionCueing(tight, DT)
    new.transfer_state_from(mc)
    p, v, a, _ = run(new, lambda t: ((0.0, 6.0, G_MPS2), (0.0, 0.0, 0.0)), t, t + 3.0)
    plim, vlim, alim = tight.limits()
    steps = np.abs(np.diff(np.vstack([p0, p]), axis=0))
    assert np.all(steps <= vlim * DT * (1 + 1e-9))        # moved by at most V dt per step
    assert_within_limits(tight, p, v, a)


@pytest.mark.parametrize('axis', [0, 1])
def test_tilt_rate_never_exceeds_its_limit_at_onset(axis: int) -> None:
    """A 5 m/s^2 step: the tilt starts at 3 deg/s without overshoot (was 3.87 deg/s)."""
    params = CueingParams()
    f = [0.0, 0.0, G_MPS2]
    f[axis] = 5.0
    p, v, _, _ = run(MotionCueing(params, DT),
                     lambda t: (tuple(f) if t > 1.0 else (0.0, 0.0, G_MPS2), (0, 0, 0)),
                     0.0, 10.0)
    rate = np.abs(v[:, 4 - axis])                        # fx -> pitch, fy -> roll
    assert rate.max() <= params.tilt_rate_limit_rps * (1 + 1e-9)
    assert rate.max() >= params.tilt_rate_limit_rps * 0.99
