"""``tank_test``: write a virtual roll-decay tank test as an MTi MCAP (and MT export).

An offline generator (no ROS graph, so no rclpy): ``ros2 run amphib_dynamics tank_test
--scheme a --heel-deg 5 --side right --out trial.mcap``. Prints one summary line; a bad
option gives one line on stderr and exit status 1 (argparse's own errors: 2). Both output
paths (``--out``, ``--mt-export``) are checked before the trial is simulated
(:func:`amphib_dynamics.outputs.check_new_file`): an existing file or folder, a missing
folder or one that cannot be written is refused, so a refused run writes nothing.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys

from amphib_dynamics.mcap_bag import BagError
from amphib_dynamics.outputs import OutputError, check_new_file, write_error
from amphib_dynamics.roll import RollModel, RollParams
from amphib_dynamics.schemes import SCHEMES, apply_scheme
from amphib_dynamics.sensors import MtiNoise
from amphib_dynamics.tank import EFFECT_SPECS, TankTestConfig, parse_effects, run_tank_test


def build_parser() -> argparse.ArgumentParser:
    effects = '\n'.join(f'  {k:21s} {v[1]} (default value {v[0] or "-"})'
                        for k, v in EFFECT_SPECS.items())
    ap = argparse.ArgumentParser(
        prog='tank_test', formatter_class=argparse.RawDescriptionHelpFormatter,
        description='Virtual roll-decay tank test (Luo et al. 2020, sec. 3.4) recorded as an '
                    'Xsens MTi: /imu/data and /filter/euler into a rosbag2 MCAP.',
        epilog='effects (--effect NAME[=STRENGTH], repeatable):\n' + effects)
    ap.add_argument('--scheme', default='a', choices=sorted(SCHEMES),
                    help='side-body scheme of Table 1 (default a)')
    ap.add_argument('--heel-deg', type=float, default=5.0,
                    help='initial heel, 2..7 deg (default 5)')
    ap.add_argument('--side', default='right', choices=('left', 'right'),
                    help='side pushed down (default right = positive roll)')
    ap.add_argument('--duration', type=float, default=12.0,
                    help='record length after release, s (default 12)')
    ap.add_argument('--rate', type=float, default=100.0, help='output rate, 1..400 Hz')
    ap.add_argument('--noise-deg', type=float, default=0.02,
                    help='white orientation noise, deg RMS (default 0.02)')
    ap.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    ap.add_argument('--effect', action='append', default=[], metavar='NAME[=STRENGTH]',
                    help='switch an effect on/off or set its strength (see below)')
    ap.add_argument('--out', required=True, metavar='X.mcap', help='output MCAP file')
    ap.add_argument('--mt-export', metavar='X.txt', help='also write an MT Manager export')
    return ap


def run(argv: list[str] | None = None) -> int | str:
    args = build_parser().parse_args(argv)
    try:  # every output before any work: a refused run leaves nothing behind
        check_new_file(args.out, '--out', noun='a recording')
        if args.mt_export:
            if Path(args.mt_export).absolute() == Path(args.out).absolute():
                raise OutputError(f'--mt-export {args.mt_export}: the same file as --out')
            check_new_file(args.mt_export, '--mt-export', noun='an export')
    except OutputError as err:
        return f'tank_test: {err}'
    try:
        params = apply_scheme(RollParams(), args.scheme)
        upright = RollModel(params)
        k_ix = upright.k_ix
        effects = parse_effects(args.effect, k_ix=k_ix)
        cfg = TankTestConfig(scheme=args.scheme, heel0_deg=args.heel_deg, side=args.side,
                             duration_s=args.duration, rate_hz=args.rate,
                             noise=MtiNoise(orient_noise_deg=args.noise_deg), seed=args.seed,
                             effects=effects)
        rec = run_tank_test(cfg)
        from amphib_dynamics.tank import write_mcap
        write_mcap(rec, args.out)
    except (ValueError, BagError) as err:
        return f'tank_test: {err}'
    except OSError as err:
        return f'tank_test: {write_error(err.filename or args.out, err)}'
    if args.mt_export:
        from amphib_dynamics.mt_export import write_mt_export
        try:
            write_mt_export(rec, args.mt_export)
        except OSError as err:   # checked up front: a full disk, say; the .mcap is complete
            Path(args.mt_export).unlink(missing_ok=True)     # our own partial export
            return (f'tank_test: {write_error(args.mt_export, err, "--mt-export")} '
                    f'({args.out} was written and is complete)')
    tr = rec.truth
    t0 = t0_label(tr['natural_period_s'], upright.hydrostatics.gm_m, tr['inertia_kgm2'])
    print(f'tank_test: wrote {args.out} ({len(rec.t_s)} samples at {args.rate:g} Hz, '
          f'scheme {args.scheme}, heel {args.heel_deg:g} deg {args.side}, release at '
          f'{tr["t_release_s"]:.2f} s, peak roll {math.degrees(abs(rec.phi_rad).max()):.2f} '
          f'deg; {t0})')
    return 0


def t0_label(t0_s: float, gm_m: float, inertia_kgm2: float) -> str:
    """What the printed T0 is: the upright, undamped small-heel period of the linear
    restoring over the total inertia, without the radiation memory (``RollModel.
    natural_period_s``). A decay of the model does not show it: the damping lengthens the
    period (scheme b: 2.089 s) and the memory's returned wave moves it further (2.250 s,
    what rollid measures), see docs/roll-tank.md, section 2."""
    return (f'T0 {t0_s:.3f} s = 2 pi sqrt((I+A)/(rho g V GM)): upright GM {gm_m:.3f} m, '
            f'I+A {inertia_kgm2:.0f} kg m^2 (dry + side bodies + added inertia), linear '
            f'restoring, undamped, no radiation memory: not the decay\'s period')


def main(argv: list[str] | None = None) -> None:
    rc = run(argv)
    if isinstance(rc, str):
        print(rc, file=sys.stderr)
        sys.exit(1)
    sys.exit(rc)


if __name__ == '__main__':
    main()
