#!/usr/bin/env python3
"""Benchmark of the virtual tank test (issue 3: a 12 s tank test at 100 Hz in <= 0.2 s).

Usage: ``source scripts/env.sh; python scripts/bench_tank.py [--repeat N]``. Prints one line
per case: the median wall and CPU time of ``run_tank_test`` (the physics at 1 kHz RK4 plus
the MTi model), of ``write_mcap``, of the whole ``tank_test``-equivalent, and of one
hidden-effect trial (which calibrates its effect with a few simulations).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import statistics
import tempfile
import time

from amphib_dynamics.hidden_effects import generate
from amphib_dynamics.roll import RollEffects
from amphib_dynamics.tank import TankTestConfig, run_tank_test, write_mcap


def _time(fn, repeat: int) -> tuple[float, float]:
    """Median wall time and median CPU time of this process (s); the machine is shared, so
    the CPU time is the one-core cost and the wall time includes waiting for a core."""
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


def main() -> None:
    from _args import integer  # scripts/_args.py: run as a script
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--repeat', type=integer(1, 1000), default=7,
                    help='repetitions, 1 .. 1000 (default 7)')
    args = ap.parse_args()
    cases = {
        'tank a, physics default, 12 s @100 Hz': TankTestConfig(),
        'tank f, linear truth,   12 s @100 Hz': TankTestConfig(scheme='f',
                                                                effects=RollEffects.linear()),
        'tank a, + sloshing mode, 12 s @100 Hz': TankTestConfig(
            effects=RollEffects(second_mode_mu=0.05)),
        'tank a, 12 s @400 Hz (2 kHz internal)': TankTestConfig(rate_hz=400.0),
    }
    run_tank_test(TankTestConfig())                      # warm the hydrostatic table cache
    for name, cfg in cases.items():
        med, best = _time(lambda cfg=cfg: run_tank_test(cfg), args.repeat)
        print(f'{name}: run_tank_test wall {med * 1e3:.0f} ms, cpu {best * 1e3:.0f} ms')
    rec = run_tank_test(TankTestConfig())
    with tempfile.TemporaryDirectory() as tmp:
        i = [0]

        def write() -> None:
            i[0] += 1
            write_mcap(rec, Path(tmp) / f'{i[0]}.mcap')

        med, best = _time(write, args.repeat)
        print(f'write_mcap ({len(rec.t_s)} x 2 messages): wall {med * 1e3:.0f} ms, cpu '
              f'{best * 1e3:.0f} ms')
    med, best = _time(lambda: generate('cubic_damping', seed=1), max(3, args.repeat // 2))
    print(f'hidden-effect trial (20 s, calibrated): wall {med * 1e3:.0f} ms, cpu '
          f'{best * 1e3:.0f} ms')
    print(f'load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (medians)')


if __name__ == '__main__':
    main()
