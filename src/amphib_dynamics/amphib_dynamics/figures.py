"""Fig. 5 of Luo, Song & Li (2020) reproduced: acceleration, velocity, position along X and Z.

Command (entry point ``ramp_figure``)::

    ramp_figure [--scenario SCENARIO.yaml] [--out fig5.png] [--rate-hz 100]

runs the scenario (default: the shipped ``ramp_entry.yaml``) with the fixed-step core and
plots the CG's acceleration, velocity and position in odom X (forward, toward the water)
and Z (up; the paper's Z points down, we keep REP-103 and say so on the axis) through
land -> ramp stage 1 -> ramp stage 2 -> afloat, phase boundaries marked.

``--out`` is checked before the run: its extension names the format (one of matplotlib's,
:func:`image_formats`; a path without one, or ``fig.txt``, is refused in one line listing
them: matplotlib appended ``.png`` to the first and wrote ``adir.png`` for ``--out adir``
while the summary said ``wrote adir``), an existing folder is refused, an existing figure is
replaced, a missing folder is refused (:func:`amphib_dynamics.outputs.check_new_file`).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
import sys

import numpy as np
from numpy.typing import NDArray

from amphib_dynamics.outputs import OutputError, check_new_file, write_error
from amphib_dynamics.params import ParamError
from amphib_dynamics.scenario import (
    Scenario,
    ScenarioError,
    default_scenario_path,
    load_scenario_file,
)
from amphib_dynamics.vehicle import AmphibVehicle, Phase

_PHASE_NAMES = {Phase.LAND: 'land', Phase.RAMP_STAGE1: 'stage 1',
                Phase.RAMP_STAGE2: 'stage 2', Phase.AFLOAT: 'afloat'}
_PHASE_COLORS = {Phase.LAND: '#d9c7a7', Phase.RAMP_STAGE1: '#e8dcb5',
                 Phase.RAMP_STAGE2: '#bcd7e6', Phase.AFLOAT: '#9cc3e0'}


def trace(scenario: Scenario, rate_hz: float = 100.0) -> dict[str, NDArray[np.float64]]:
    """Run ``scenario`` and sample the CG motion at ``rate_hz``.

    Returns
    -------
    dict of ndarray
        ``t`` (s), ``phase`` (int), ``ax``, ``az`` (m/s^2), ``vx``, ``vz`` (m/s),
        ``x``, ``z`` (m), odom frame (Z up), plus ``pitch`` (rad) and forces ``buoyancy``,
        ``ground_support``, ``traction`` (N).
    """
    p = scenario.params
    dt = p.solver.dt_s
    every = max(1, int(round(1.0 / (rate_hz * dt))))
    veh = AmphibVehicle(p, scenario.initial)
    n_steps = int(round(scenario.duration_s / dt))
    keys = ('t', 'phase', 'ax', 'az', 'vx', 'vz', 'x', 'z', 'pitch', 'buoyancy',
            'ground_support', 'traction')
    rows: list[tuple[float, ...]] = []
    driver = scenario.driver
    for k in range(n_steps + 1):
        if k % every == 0:
            s = veh.snapshot()
            f = s.forces
            rows.append((s.t_s, float(s.phase), s.accel_world_mps2[0], s.accel_world_mps2[2],
                         s.velocity_world_mps[0], s.velocity_world_mps[2], s.position_m[0],
                         s.position_m[2], s.rpy_rad[1], f.buoyancy, f.ground_support,
                         f.traction))
        if k < n_steps:
            veh.step(dt, driver.at(veh.t_s))
    arr = np.array(rows, dtype=float)
    return {key: arr[:, i] for i, key in enumerate(keys)}


def plot_fig5(tr: dict[str, NDArray[np.float64]], out_path: str, title: str = '') -> None:
    """Write the Fig. 5 panels as PNG.

    Rows: acceleration, velocity, position (Fig. 5 a-c), and the forces of eqs. (7), (8)
    (buoyancy, ground support, traction) with the pitch. Columns: X over the run, Z over the
    run, and both over the water-entry window (from 3 s before water contact to 4 s after
    afloat). Phases are shaded, boundaries dashed.
    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.patches import Patch
    import matplotlib.pyplot as plt

    t = tr['t']
    phase = tr['phase'].astype(int)
    fig, axes = plt.subplots(4, 3, figsize=(15, 11), constrained_layout=True,
                             gridspec_kw={'width_ratios': [1.0, 1.0, 0.8]})
    rows = (('ax', 'az', 'acceleration (m/s$^2$)'), ('vx', 'vz', 'velocity (m/s)'),
            ('x', 'z', 'position (m)'))
    edges: list[int] = [0, *(int(i) + 1 for i in np.nonzero(np.diff(phase))[0]), len(t) - 1]
    spans = [(float(t[edges[i]]), float(t[edges[i + 1]]), Phase(int(phase[edges[i]])))
             for i in range(len(edges) - 1)]
    t_wet = spans[1][0] if len(spans) > 1 else t[0]
    t_afloat = spans[-1][0] if spans[-1][2] == Phase.AFLOAT else t[-1]
    win = (t >= t_wet - 3.0) & (t <= t_afloat + 4.0)

    def shade(ax: object, lo: float, hi: float) -> None:
        for t0, t1, ph in spans:
            if t1 >= lo and t0 <= hi:
                ax.axvspan(max(t0, lo), min(t1, hi), color=_PHASE_COLORS[ph],  # type: ignore[attr-defined]
                           alpha=0.45, lw=0)
        for t0, _, _ in spans[1:]:
            if lo <= t0 <= hi:
                ax.axvline(t0, color='0.3', lw=0.8, ls='--')  # type: ignore[attr-defined]

    for r, (kx, kz, label) in enumerate(rows):
        for c, (key, axis, color) in enumerate(((kx, 'X (forward)', 'C0'),
                                                (kz, 'Z (up)', 'C3'))):
            ax = axes[r, c]
            shade(ax, t[0], t[-1])
            ax.plot(t, tr[key], color=color, lw=1.4)
            ax.set_ylabel(f'{axis} {label}')
            ax.grid(True, alpha=0.3)
            ax.set_xlim(t[0], t[-1])
        ax = axes[r, 2]
        tw = t[win]
        shade(ax, tw[0], tw[-1])
        ax.plot(tw, tr[kx][win], color='C0', lw=1.4, label='X')
        ax.plot(tw, tr[kz][win], color='C3', lw=1.4, label='Z')
        ax.set_xlim(tw[0], tw[-1])
        ax.grid(True, alpha=0.3)
        ax.set_ylabel(label)
        ax.legend(loc='best', fontsize=8)
        if r == 0:
            ax.set_title('water entry (zoom)', fontsize=10)
    # row 4: the forces of eqs. (7), (8) and the pitch
    for c, lo, hi, sel in ((0, t[0], t[-1], slice(None)), (2, t[win][0], t[win][-1], win)):
        ax = axes[3, c]
        shade(ax, lo, hi)
        for key, lab, col in (('buoyancy', 'buoyancy Q', 'C0'),
                              ('ground_support', 'ground support F_N', 'C2'),
                              ('traction', 'traction F_T', 'C1')):
            ax.plot(t[sel], tr[key][sel] / 1e3, color=col, lw=1.3, label=lab)
        ax.set_xlim(lo, hi)
        ax.set_ylabel('force (kN)')
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize=8)
    ax = axes[3, 1]
    shade(ax, t[0], t[-1])
    ax.plot(t, np.degrees(tr['pitch']), color='C4', lw=1.3)
    ax.set_xlim(t[0], t[-1])
    ax.set_ylabel('pitch (deg, bow down +)')
    ax.grid(True, alpha=0.3)
    for c in range(3):
        axes[3, c].set_xlabel('time (s)')
    handles = [Patch(color=_PHASE_COLORS[ph], alpha=0.6,
                     label=f'{_PHASE_NAMES[ph]}  {t0:.1f}-{t1:.1f} s') for t0, t1, ph in spans]
    fig.legend(handles=handles, loc='outside lower center', ncol=len(handles), fontsize=10,
               frameon=False)
    fig.suptitle(title or 'Ramp water entry (cf. Luo et al. 2020, Fig. 5): CG motion in odom '
                 '(REP-103, Z up; the paper plots Z down)')
    fig.savefig(out_path, dpi=100)
    plt.close(fig)


def image_formats() -> list[str]:
    """File extensions matplotlib can write (``png``, ``pdf``, ``svg``, ...), sorted."""
    from matplotlib.figure import Figure
    return sorted(Figure().canvas.get_supported_filetypes())


def check_out(path: str) -> None:
    """OutputError (one line) unless ``path`` can be written as a figure: a writable path
    whose extension (any case) is a format of :func:`image_formats`."""
    check_new_file(path, '--out', overwrite=True)
    ext = Path(path).suffix.lower().lstrip('.')
    formats = image_formats()
    if ext not in formats:
        why = f'.{ext} is not an image format' if ext else 'no extension to name the format'
        raise OutputError(f'--out {path}: {why}; use one of '
                          f'{", ".join("." + f for f in formats)}')


def main(argv: Sequence[str] | None = None) -> int:
    """``ramp_figure``: run a scenario and write Fig. 5 as PNG. Returns the exit status."""
    ap = argparse.ArgumentParser(prog='ramp_figure', description=__doc__.splitlines()[0])
    ap.add_argument('--scenario', default=None,
                    help='scenario YAML (default: the shipped ramp_entry.yaml)')
    ap.add_argument('--out', default='fig5.png', help='output PNG (default fig5.png)')
    ap.add_argument('--rate-hz', type=float, default=100.0, help='sample rate of the plot')
    args = ap.parse_args(argv)
    try:
        if not args.rate_hz > 0:
            raise ScenarioError(f'--rate-hz = {args.rate_hz}: must be > 0')
        check_out(args.out)
        sc = load_scenario_file(args.scenario or default_scenario_path())
        tr = trace(sc, args.rate_hz)
        try:
            plot_fig5(tr, args.out, title='')
        except OSError as err:      # checked up front: a full disk, say
            raise write_error(args.out, err, '--out') from None
    except (ScenarioError, ParamError, OutputError) as err:
        print(f'ramp_figure: {err}', file=sys.stderr)
        return 1
    reached = sorted({int(x) for x in tr['phase']})
    names = ', '.join(_PHASE_NAMES[Phase(x)] for x in reached)
    print(f'ramp_figure: wrote {args.out} ({sc.name}, {sc.duration_s:g} s, phases: {names})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
