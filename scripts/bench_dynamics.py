#!/usr/bin/env python3
"""Benchmark of the amphib_dynamics core (numbers go to docs/dynamics.md).

Runs the shipped 60 s ramp-entry scenario at the 1 kHz default step, stepping the core
only (driver profile lookup included, no snapshots), best of N repeats, and reports the
process CPU time (what one dedicated core takes: the machines are shared, so wall time
under load is printed too), real-time factor and microseconds per step, overall and per
phase; the exact hull evaluation on its own; and a pure-Python reference loop so numbers
from differently loaded machines can be compared. Usage: scripts/bench_dynamics.py
[--repeat 5]
"""

from __future__ import annotations

import argparse
import time

from amphib_dynamics import hull
from amphib_dynamics.scenario import default_scenario
from amphib_dynamics.vehicle import AmphibVehicle, Phase


def main() -> int:
    from _args import integer  # scripts/_args.py: run as a script
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--repeat', type=integer(1, 1000), default=5,
                    help='repetitions, 1 .. 1000 (default 5)')
    args = ap.parse_args()
    sc = default_scenario()
    dt = sc.params.solver.dt_s
    n = int(round(sc.duration_s / dt))
    veh = AmphibVehicle(sc.params, sc.initial)
    t0 = time.process_time()
    x = 0.0
    for _k in range(1_000_000):
        x = x * 0.5 + 1.0
    ref_ns = (time.process_time() - t0) * 1e3
    print(f'reference loop (x = x*0.5 + 1.0): {ref_ns:.0f} ns/iteration CPU')
    best = best_wall = float('inf')
    for _ in range(args.repeat):
        veh.reset(sc.initial)
        at, step = sc.driver.at, veh.step
        c0, w0 = time.process_time(), time.perf_counter()
        for _k in range(n):
            step(dt, at(veh.t_s))
        best = min(best, time.process_time() - c0)
        best_wall = min(best_wall, time.perf_counter() - w0)
    assert veh.phase == Phase.AFLOAT
    print(f'ramp entry {sc.duration_s:g} s at {1 / dt:g} Hz: {n} steps in {best:.3f} s CPU '
          f'(best of {args.repeat}) = {best / n * 1e6:.2f} us/step, '
          f'{sc.duration_s / best:.0f}x real time; wall {best_wall:.3f} s under current load')
    # per phase
    veh.reset(sc.initial)
    per: dict[Phase, list[float]] = {ph: [0.0, 0.0] for ph in Phase}
    for _k in range(n):
        ph = veh.phase
        cmd = sc.driver.at(veh.t_s)
        t0 = time.process_time()
        veh.step(dt, cmd)
        per[ph][0] += time.process_time() - t0
        per[ph][1] += 1
    for ph, (tot, cnt) in per.items():
        if cnt:
            print(f'  {ph.name:12s} {int(cnt):6d} steps  {tot / cnt * 1e6:6.2f} us/step '
                  '(timer overhead included)')
    boxes = veh.boxes
    for roll, pitch in ((0.0, 0.1), (0.05, 0.1)):
        t0 = time.process_time()
        for _k in range(20000):
            hull.immersion(boxes, roll, pitch, 0.3)
        us = (time.process_time() - t0) / 20000 * 1e6
        print(f'  exact hull (5 boxes, roll {roll}, pitch {pitch}): {us:.1f} us per evaluation')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
