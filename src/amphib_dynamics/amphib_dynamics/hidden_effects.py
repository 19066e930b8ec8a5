"""Truth-side hidden-effect generator (issue 6): tank trials with one effect switched on.

Each trial is a virtual tank test (:mod:`amphib_dynamics.tank`) whose truth is the
**linear** roll equation (linear restoring ``k phi`` from the geometry's GM, linear damping
``N phi'``; eq. 9 of [Luo]) -- so that a linear model is exactly right when no effect is
hidden -- plus at most one effect, named as in the rollid term library:

==========================  ===================================================================
``quadratic_damping``       ``-(d/Ix) |phi'| phi'``
``cubic_damping``           ``-(e/Ix) phi'^3``
``quadratic_restoring``     ``-(p/Ix) phi |phi|`` (random sign: hardening or softening)
``cubic_restoring``         ``-(q/Ix) phi^3`` (random sign)
``coulomb_friction``        ``-(f/Ix) sign(phi')`` (smoothed over 1e-3 rad/s, as the library)
``restoring_breakpoint``    ``-(dk/Ix) sign(phi) max(|phi| - phi_b, 0)``, ``dk < 0``: a side
                            body leaving the water beyond ``phi_b`` (0.3-0.6 of the heel)
``wave_excitation``         ``(A/Ix) exp(-sigma t) cos(omega t + psi)``, omega 0.6-1.6 omega_0
``radiation_memory``        ``-int K(tau) phi'(t - tau) dtau``, ``K = a exp(-tau/tau_r)
                            cos(omega_r tau)`` (no delay: the library's kernel form;
                            tau_r 0.35-1 roll periods, omega_r 0.8-1.25 omega_0)
``delayed_memory``          the same kernel shifted by a transit delay ``tau_d`` = 0.3-1
                            roll periods (the reflected wave of the virtual tank, whose
                            default delay is ``2 gap / c_g``)
``roll_offset``             a constant heeling moment ``m0/Ix`` that appears with the push
                            (a loose mass shifted): the decay settles at a heel other than the
                            rest before the push, which the loader removes
``coupling``                ``+(c/Ix) theta(t)``, theta = the pitch the MTi also records
``second_mode``             a coupled, strongly hardening sloshing mode (outside the library):
                            an equivalent pendulum on a pivot ``kappa = h/l`` = 0.5-1.5 of its
                            length above the roll axis (inertial coupling both ways, see
                            :mod:`amphib_dynamics.roll`), omega_s 0.8-1.25 omega_0, beta
                            psi_max^2 = 1.5-3 so that its frequency sweeps as it decays
==========================  ===================================================================

The effect is calibrated so that it carries at least ``strength_frac`` of the RMS moment
after release: ``RMS(M_effect) / RMS(M_total) >= strength_frac`` with ``M_total = (I + A)
phi''`` the sum of all moments of the truth breakdown (for ``roll_offset`` the constant
moment itself), the same measure for every effect, the out-of-library ``second_mode``
included (the part that linear restoring and damping cannot absorb, the residual after a
least-squares projection on ``phi`` and ``phi'``, is reported as
``TrialSpec.share_orthogonal``). The coefficient is found by scaling a trial value (the
share is nearly proportional to it) and checked on the final simulation. (Until this
change the second mode's liquid was driven by its damping only, and its share, then
measured by the orthogonal part, saturated near 8 %: a 15 % mode could not be made.)

Per seed the generator varies, within plausible ranges: the scheme (a-f, i.e. k and I),
the hull's added inertia (0.1-0.3) and CG height (0.55-0.8 m), the linear damping ratio
(0.03-0.10), the heel (3-7 deg) and side, the pitch at release (0.3-1 deg, either sign) and
the pitch period (2.5-3.5 s) and damping (0.05-0.15), the effect's own free parameters, and
the sensor noise. The same seed gives the same vehicle, heel and noise for every effect
(paired trials). The MCAP's metadata is that of any tank test -- scheme, heel, seed, noise
model -- and never names the effect.

References
----------
.. [Luo] Luo, Song & Li (2020), eqs. (9)-(11), sec. 3.4.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from pathlib import Path
from typing import Any

import numpy as np

from amphib_dynamics.roll import RollEffects, RollModel, RollParams
from amphib_dynamics.schemes import SCHEMES, apply_scheme
from amphib_dynamics.sensors import MtiNoise
from amphib_dynamics.tank import TankRecord, TankTestConfig, run_tank_test, write_mcap

__all__ = ['EFFECTS', 'NOISE_LEVELS_DEG', 'OUTSIDE', 'TrialSpec', 'effect_share',
           'generate', 'make_trial']

#: Library effects (names identical to amphib_rollid.terms).
EFFECTS: tuple[str, ...] = (
    'quadratic_damping', 'cubic_damping', 'quadratic_restoring', 'cubic_restoring',
    'coulomb_friction', 'restoring_breakpoint', 'wave_excitation', 'radiation_memory',
    'roll_offset', 'coupling', 'delayed_memory')
#: Effects outside the library.
OUTSIDE: tuple[str, ...] = ('second_mode',)
#: Order of the effect-specific random streams (fixed: an effect added later comes last, so
#: that every earlier effect's trials stay bit-identical).
_STREAMS: tuple[str, ...] = (
    'quadratic_damping', 'cubic_damping', 'quadratic_restoring', 'cubic_restoring',
    'coulomb_friction', 'restoring_breakpoint', 'wave_excitation', 'radiation_memory',
    'roll_offset', 'coupling', 'second_mode', 'delayed_memory')
#: The two noise levels of the benchmark (white orientation noise, deg RMS).
NOISE_LEVELS_DEG: tuple[float, float] = (0.02, 0.1)
DEFAULT_DURATION_S = 20.0
#: Upper bound of the sloshing hardening (1/rad^2): a stiffer mode would follow the roll
#: quasi-statically (tiny slosh angle, huge mass ratio) and act like a linear memory.
_BETA_MAX = 2.0e4


@dataclass(frozen=True)
class TrialSpec:
    """The hidden truth of one generated trial (never written to the file)."""

    effect: str | None
    strength_frac: float
    share: float                 # achieved RMS moment share of the effect
    coefficients: dict[str, float]
    k_ix: float                  # 1/s^2
    c_ix: float                  # 1/s, c/(I+A) = eq. 9's 2 N_x / I_x (rollid's N/Ix is half)
    heel0_deg: float
    side: str
    scheme: str
    noise_deg: float
    seed: int
    #: the part of the share that linear restoring and damping cannot absorb (residual of
    #: the effect's moment after a least-squares fit of ``a phi + b phi'``; 0 for none and
    #: roll_offset)
    share_orthogonal: float = 0.0


#: Name of an effect's moment in the truth breakdown where it differs from the effect's.
_MOMENT_KEY: dict[str, str] = {'delayed_memory': 'radiation_memory'}


def effect_share(record: TankRecord, effect: str, *, orthogonal: bool = False) -> float:
    """RMS moment share of ``effect`` after release, from the truth breakdown.

    With ``orthogonal``, only the part of the effect's moment that linear restoring and
    damping cannot absorb counts: its residual after a least-squares fit of ``a phi + b
    phi'`` (a stricter measure; the plain share is always at least as large).
    """
    m = record.truth['moments_nm']
    post = record.t_s >= record.truth['t_release_s']
    total = sum(v[post] for v in m.values())
    rms_total = float(np.sqrt(np.mean(total ** 2)))
    eff = m[_MOMENT_KEY.get(effect, effect)][post]
    if orthogonal:
        basis = np.stack([record.phi_rad[post], record.phi_dot_rps[post]], axis=1)
        coef, *_ = np.linalg.lstsq(basis, eff, rcond=None)
        eff = eff - basis @ coef
    rms_eff = float(np.sqrt(np.mean(eff ** 2)))
    return rms_eff / rms_total if rms_total > 0 else 0.0


def _effect_changes(effect: str, c: float, prm: dict[str, float]) -> dict[str, Any]:
    """RollEffects fields for ``effect`` at coefficient ``c`` (library units)."""
    if effect == 'quadratic_damping':
        return {'quadratic_damping_ix': c}
    if effect == 'cubic_damping':
        return {'cubic_damping_ix': c}
    if effect == 'quadratic_restoring':
        return {'quadratic_restoring_ix': prm['sign'] * c}
    if effect == 'cubic_restoring':
        return {'cubic_restoring_ix': prm['sign'] * c}
    if effect == 'coulomb_friction':
        return {'coulomb_ix': c}
    if effect == 'restoring_breakpoint':
        return {'breakpoint_dk_ix': -c, 'breakpoint_phi_rad': prm['phi_b']}
    if effect == 'wave_excitation':
        return {'wave_amp_ix': c, 'wave_omega_rps': prm['omega'], 'wave_phase_rad':
                prm['phase'], 'wave_decay_1ps': prm['decay']}
    if effect in ('radiation_memory', 'delayed_memory'):
        return {'memory_a_ix': prm['sign'] * c, 'memory_tau_s': prm['tau'],
                'memory_omega_rps': prm['omega'],
                'memory_delay_s': prm['delay'] if effect == 'delayed_memory' else 0.0,
                'memory_scale': 1.0}
    if effect == 'roll_offset':
        return {'offset_moment_ix': prm['sign'] * c, 'rest_heel_rad': 0.0}
    if effect == 'coupling':
        return {'coupling_pitch_ix': prm['sign'] * c}
    if effect == 'second_mode':
        return {'second_mode_mu': c, 'second_mode_omega_rps': prm['omega'],
                'second_mode_zeta': prm['zeta'], 'second_mode_beta': prm['beta'],
                'second_mode_kappa': prm['kappa']}
    raise ValueError(f'effect {effect!r}: use None, one of {", ".join(EFFECTS)} or '
                     f'{", ".join(OUTSIDE)}')


#: First guess of each effect's coefficient (library units), near a 3 % share.
_PROBE: dict[str, float] = {
    'quadratic_damping': 0.5, 'cubic_damping': 2.0, 'quadratic_restoring': 5.0,
    'cubic_restoring': 50.0, 'coulomb_friction': 0.01, 'restoring_breakpoint': 0.7,
    'wave_excitation': 0.02, 'radiation_memory': 0.07, 'roll_offset': 0.007, 'coupling': 2.0,
    'second_mode': 0.1, 'delayed_memory': 0.07}

#: Coefficient key of each effect in the rollid term library.
_LIBRARY_KEY: dict[str, str] = {
    'quadratic_damping': 'd/Ix', 'cubic_damping': 'e/Ix', 'quadratic_restoring': 'p/Ix',
    'cubic_restoring': 'q/Ix', 'coulomb_friction': 'f/Ix', 'restoring_breakpoint': 'dk/Ix',
    'wave_excitation': 'A_w', 'radiation_memory': 'a_r', 'roll_offset': 'm0/Ix',
    'coupling': 'c_pitch', 'second_mode': 'mu', 'delayed_memory': 'a_r'}


def generate(effect: str | None, *, strength_frac: float = 0.03, noise_deg: float = 0.02,
             seed: int = 0, duration_s: float = DEFAULT_DURATION_S,
             rate_hz: float = 100.0) -> tuple[TankRecord, TrialSpec]:
    """Generate one trial in memory: the record (truth included) and its hidden spec.

    Parameters
    ----------
    effect : str or None
        A name of :data:`EFFECTS`, ``'second_mode'`` (outside the library), or None (the
        linear truth alone).
    strength_frac : float
        Minimum RMS moment share of the effect (0.001 .. 0.5; default 3 %).
    noise_deg : float, deg
        White orientation noise (RMS) of the MTi (0 .. 1).
    seed : int
        Seeds the vehicle, heel, effect parameters and noise.
    """
    if effect is not None and effect not in EFFECTS + OUTSIDE:
        raise ValueError(f'effect {effect!r}: use None, one of {", ".join(EFFECTS)} or '
                         f'{", ".join(OUTSIDE)}')
    if not 0.001 <= strength_frac <= 0.5:
        raise ValueError(f'strength_frac = {strength_frac}: valid range 0.001 .. 0.5')
    if not 0.0 <= noise_deg <= 1.0:
        raise ValueError(f'noise_deg = {noise_deg} deg: valid range 0 .. 1 deg')
    rng = np.random.default_rng([seed, 0x5EED])
    scheme = str(rng.choice(sorted(SCHEMES)))
    params = apply_scheme(RollParams(
        added_inertia_frac=float(rng.uniform(0.1, 0.3)), kg_m=float(rng.uniform(0.55, 0.8)),
        pitch_period_s=float(rng.uniform(2.5, 3.5)),
        pitch_damping_ratio=float(rng.uniform(0.05, 0.15))), scheme)
    heel = float(rng.uniform(3.0, 7.0))
    side = 'left' if rng.random() < 0.5 else 'right'
    zeta = float(rng.uniform(0.03, 0.10))
    pitch0 = math.radians(float(rng.uniform(0.3, 1.0))) * (1.0 if rng.random() < 0.5 else -1.0)
    base_eff = RollEffects.linear(pitch0_rad=pitch0)
    probe = RollModel(params, base_eff)
    w0 = probe.omega0
    c_ix = 2.0 * zeta * w0                     # c/(I+A) = 2 zeta w0 = 2 N_x/I_x
    # the effect's own free parameters, from an effect-specific stream
    erng = np.random.default_rng([seed, 0xEFF, _STREAMS.index(effect) + 1 if effect else 0])
    prm = {
        'sign': 1.0 if erng.random() < 0.5 else -1.0,
        'phi_b': math.radians(heel) * float(erng.uniform(0.3, 0.6)),
        'omega': float(erng.uniform(0.6, 1.6)) * w0,
        'phase': float(erng.uniform(-math.pi, math.pi)),
        'decay': float(erng.uniform(0.0, 0.15)),
        'tau': float(erng.uniform(0.35, 1.0)) * 2.0 * math.pi / w0,
        'zeta': float(erng.uniform(0.02, 0.06)),
        'beta': 0.0,
        'hardening': float(erng.uniform(1.5, 3.0)),
    }
    if effect in ('radiation_memory', 'delayed_memory'):
        prm['omega'] = float(erng.uniform(0.8, 1.25)) * w0
        prm['sign'] = 1.0
    if effect == 'second_mode':
        prm['omega'] = float(erng.uniform(0.8, 1.25)) * w0
    # drawn last, so that every other effect's parameters stay those of earlier commits
    prm['kappa'] = float(erng.uniform(0.5, 1.5))
    prm['delay'] = float(erng.uniform(0.3, 1.0)) * 2.0 * math.pi / w0
    noise = MtiNoise(orient_noise_deg=noise_deg)

    def run(eff: RollEffects) -> TankRecord:
        cfg = TankTestConfig(scheme=scheme, heel0_deg=heel, side=side, duration_s=duration_s,
                             rate_hz=rate_hz, noise=noise, seed=seed, effects=eff)
        return run_tank_test(cfg, roll_params=params, linear_damping_ix=c_ix)

    coeffs: dict[str, float] = {}
    ortho = False          # every effect's share is measured the same way
    if effect is None:
        rec = run(base_eff)
        share = 0.0
    else:
        c = _PROBE[effect]
        for _ in range(12):
            try:
                rec = run(replace(base_eff, **_effect_changes(effect, c, prm)))
                break
            except ValueError:          # diverged (e.g. an active memory kernel): weaker
                c *= 0.3
        else:  # pragma: no cover
            raise RuntimeError(f'hidden effect {effect}: no stable strength found')
        share = effect_share(rec, effect, orthogonal=ortho)
        target = strength_frac * 1.03

        def calibrate(c: float, rec: TankRecord, share: float
                      ) -> tuple[float, TankRecord, float]:
            for _ in range(12):
                if share <= 0.0:
                    raise RuntimeError(f'hidden effect {effect}: zero share at c = {c}')
                c *= target / share
                try:
                    rec = run(replace(base_eff, **_effect_changes(effect, c, prm)))
                except ValueError:
                    c *= 0.5
                    continue
                share = effect_share(rec, effect, orthogonal=ortho)
                if strength_frac <= share <= 1.3 * strength_frac:
                    break
            return c, rec, share

        if effect == 'second_mode':
            # strongly hardening: beta psi_max^2 = 1.5 .. 3 at the largest slosh angle of the
            # final trial, so that its frequency sweeps as it decays and no single decaying
            # harmonic fits; beta and mu are set in turn (a few passes)
            for _ in range(4):
                psi = float(np.max(np.abs(rec.truth['states']['slosh_psi'])))
                hard = prm['beta'] * psi * psi
                if (0.8 * prm['hardening'] <= hard <= 1.25 * prm['hardening']
                        or (prm['beta'] >= _BETA_MAX and hard < prm['hardening'])):
                    break
                prm['beta'] = (min(prm['hardening'] / max(psi * psi, 1e-12), _BETA_MAX)
                               if hard == 0.0 else
                               min(prm['beta'] * prm['hardening'] / hard, _BETA_MAX))
                rec = run(replace(base_eff, **_effect_changes(effect, c, prm)))
                share = effect_share(rec, effect, orthogonal=ortho)
                c, rec, share = calibrate(c, rec, share)
        else:
            c, rec, share = calibrate(c, rec, share)
        if share < strength_frac:  # pragma: no cover - the share grows monotonically with c
            raise RuntimeError(f'hidden effect {effect}: share {share:.4f} < {strength_frac}')
        if effect in ('radiation_memory', 'delayed_memory'):
            # a hull is passive: the reflected wave cannot take more damping away, at any
            # frequency, than the linear damping gives (a delayed kernel's transform changes
            # sign); the damping is affine in the kernel amplitude c, so is its minimum
            def damping_min(c: float) -> tuple[float, float]:
                m = RollModel(params, replace(base_eff, **_effect_changes(effect, c, prm)),
                              linear_damping_ix=c_ix)
                w = np.linspace(0.0, 10.0 * max(prm['omega'], w0, 1.0 / prm['tau']), 20001)
                d = m.damping_at_ix(w)
                return float(np.min(d)), float(w[int(np.argmin(d))])

            low, at = damping_min(c)
            if low < 0.0:
                c_max = c * c_ix / (c_ix - low)
                share_max = effect_share(
                    run(replace(base_eff, **_effect_changes(effect, c_max, prm))), effect)
                raise ValueError(
                    f'hidden effect {effect}, seed {seed}: the kernel that carries '
                    f'{100 * share:.1f} % of the RMS moment makes the roll damping negative at '
                    f'{at:.2f} rad/s ({low:.3g} 1/s): an active hull whose roll grows by '
                    f'itself; a passive kernel of this seed carries at most '
                    f'{100 * share_max:.1f} % (strength_frac)')
        ch = _effect_changes(effect, c, prm)
        coeffs = {k: float(v) for k, v in ch.items() if isinstance(v, float)}
        # the signed value in the rollid library's key and sign convention
        first = next(iter(ch))
        coeffs[_LIBRARY_KEY[effect]] = float(ch[first])
        if effect == 'restoring_breakpoint':
            coeffs['phi_b'] = float(ch['breakpoint_phi_rad'])
        elif effect == 'wave_excitation':
            coeffs.update(omega_w=prm['omega'], psi_w=prm['phase'], sigma_w=prm['decay'])
        elif effect in ('radiation_memory', 'delayed_memory'):
            coeffs.update(tau_r=prm['tau'], omega_r=prm['omega'])
            if effect == 'delayed_memory':
                coeffs['tau_d'] = prm['delay']
    share_orth = (effect_share(rec, effect, orthogonal=True) if effect is not None
                  and effect != 'roll_offset' else 0.0)
    spec = TrialSpec(effect=effect, strength_frac=strength_frac, share=share,
                     share_orthogonal=share_orth,
                     coefficients=coeffs, k_ix=probe.k_ix, c_ix=c_ix, heel0_deg=heel,
                     side=side, scheme=scheme, noise_deg=noise_deg, seed=seed)
    rec.truth['spec'] = spec
    return rec, spec


def make_trial(effect: str | None, *, strength_frac: float = 0.03, noise_deg: float = 0.02,
               seed: int = 0, out_path: str | Path, duration_s: float = DEFAULT_DURATION_S
               ) -> Path:
    """Generate one hidden-effect trial and write it as a tank-test MCAP (contract E).

    See :func:`generate` for the parameters; returns ``out_path`` as a Path. The file's
    metadata does not name the effect.
    """
    rec, _ = generate(effect, strength_frac=strength_frac, noise_deg=noise_deg, seed=seed,
                      duration_s=duration_s)
    path = Path(out_path)
    write_mcap(rec, path)
    return path
