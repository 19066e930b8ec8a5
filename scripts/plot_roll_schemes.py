#!/usr/bin/env python3
"""Plot the virtual tank decays of schemes a-f and the GZ curve: docs/roll-schemes.png.

Usage: ``source scripts/env.sh; python scripts/plot_roll_schemes.py [--out PNG]``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from amphib_dynamics.roll import RollModel, RollParams  # noqa: E402
from amphib_dynamics.schemes import SCHEMES, apply_scheme  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--out', default='docs/roll-schemes.png')
    args = ap.parse_args()
    fig, axes = plt.subplots(2, 1, figsize=(9, 7))
    for name in SCHEMES:
        m = RollModel(apply_scheme(RollParams(), name))
        sol = m.simulate(12.0, 100.0, math.radians(5.0))
        axes[0].plot(sol.t_s, np.degrees(sol.phi),
                     label=f'{name}: T0 {m.natural_period_s():.2f} s, '
                           f'zeta {m.damping_ratio():.2f}', lw=1.0 if name != 'a' else 1.8)
        phi = np.radians(np.linspace(0.0, 20.0, 401))
        gz = -m.restoring_moment(phi) / m.weight_moment
        axes[1].plot(np.degrees(phi), gz, label=name)
    axes[0].set_xlabel('time after release (s)')
    axes[0].set_ylabel('roll (deg)')
    axes[0].set_title('Virtual tank test, 5 deg release, schemes a-f (Table 1)')
    axes[0].legend(fontsize=8, ncol=2)
    axes[0].grid(alpha=0.3)
    axes[1].set_xlabel('heel (deg)')
    axes[1].set_ylabel('GZ (m)')
    axes[1].set_title('Exact righting lever: side bodies lift out / submerge at 3-8 deg')
    axes[1].legend(fontsize=8, ncol=3)
    axes[1].grid(alpha=0.3)
    fig.tight_layout()
    try:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.out, dpi=110)
    except (OSError, ValueError) as err:
        raise SystemExit(f'plot_roll_schemes: cannot write {args.out}: {err}') from None
    print(f'plot_roll_schemes: wrote {args.out}')


if __name__ == '__main__':
    main()
