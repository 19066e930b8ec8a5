#!/usr/bin/env python3
"""Benchmark of the live graph: sim at 1 kHz internal / 100 Hz output, and motion_cue.

Starts ``sim`` (default ramp-entry scenario, its driver profile) and ``motion_cue`` as real
processes on loopback DDS in a private ROS domain, sends START, listens for ``--duration``
seconds and reports:

* real-time factor (sim time advanced / wall time, from the sim's diagnostics windows and
  end to end from the IMU stamps);
* publish lateness: the sim's own (publication finished minus the scheduled output instant,
  per diagnostics window: median of the p50s, max of the p99s) and as received here
  (receive time minus the scheduled wall instant of the sample: ``stamp + wall_minus_sim``);
* dropped steps, substeps, CPU of the sim and motion_cue processes (from /proc);
* sim -> motion_cue -> platform latency, stamp-based: a MotionCue carries the stamp of the
  IMU sample it renders; latency = its receive time minus that sample's scheduled instant
  (end to end), and minus the IMU's receive time here (the motion_cue hop alone);
* the machine's own floor at the same time: a bare Python process that only sleeps to the
  same 10 ms grid and records how late it woke (normal scheduling, and with ``rt_priority``
  a second one under SCHED_FIFO one level above the nodes: the best any thread gets here).
  No process on this machine can be woken more punctually than that, so it is the yardstick
  for the sim's lateness and the latency.

Usage: ``scripts/bench_sim.py [--duration 60] [--json out.json]`` (after scripts/setup.sh;
source scripts/env.sh first). Numbers measured on a shared machine are provisional.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import random
import signal
import statistics
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
LIB = ROOT / 'install' / 'amphib_dynamics' / 'lib' / 'amphib_dynamics'
SCENARIO = ROOT / 'src' / 'amphib_dynamics' / 'config' / 'ramp_entry.yaml'


def _cpu_s(pid: int) -> float:
    """utime + stime of a process and its children that were waited for (s)."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    ticks = os.sysconf('SC_CLK_TCK')
    return (int(fields[11]) + int(fields[12])) / ticks


def _pct(values: list[float], q: float) -> float:
    if not values:
        return float('nan')
    s = sorted(values)
    return s[min(int(q / 100.0 * len(s)), len(s) - 1)]


FLOOR_PROBE = """
import json, sys, time
period, n = 0.01, int(float(sys.argv[1]) / 0.01)
late = []
nxt = time.monotonic() + period
for _ in range(n):
    d = nxt - time.monotonic()
    if d > 0:
        time.sleep(d)
    late.append((time.monotonic() - nxt) * 1e3)
    nxt += period
print(json.dumps(late))
"""


def _window_p99(samples: list[tuple[int, float]]) -> float | None:
    """Median over 1-s windows (by stamp) of the p99 in each: comparable to the sim's own."""
    by: dict[int, list[float]] = {}
    for stamp_ns, v in samples:
        by.setdefault(stamp_ns // 1_000_000_000, []).append(v)
    p99s = [_pct(v, 99) for v in by.values() if len(v) >= 50]
    return round(statistics.median(p99s), 3) if p99s else None


def main() -> int:
    from _args import integer, real  # scripts/_args.py: run as a script
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=real(1.0, 3600.0), default=60.0,
                    help='seconds of RUNNING, 1 .. 3600 (default 60)')
    ap.add_argument('--json', type=Path, default=None, help='also write the results here')
    ap.add_argument('--rt-priority', type=integer(0, 99), default=20,
                    help='rt_priority of sim, motion_cue and this receiver (default 20 = the '
                         "nodes' default; 0 = normal scheduling; 0 .. 99)")
    ap.add_argument('--executor', choices=('events', 'single'), default='events',
                    help='executor of sim, motion_cue and this receiver (default events)')
    args = ap.parse_args()
    if not (LIB / 'sim').exists():
        print(f'bench_sim: {LIB / "sim"} not found: run scripts/setup.sh', file=sys.stderr)
        return 1
    domain = random.SystemRandom().randrange(101, 231)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1')
    os.environ.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')

    from diagnostic_msgs.msg import DiagnosticArray  # noqa: PLC0415
    import rclpy  # noqa: PLC0415 (after the domain is chosen)
    from rclpy.node import Node  # noqa: PLC0415
    from sensor_msgs.msg import Imu  # noqa: PLC0415

    from amphib_dynamics.nodes.rt import make_executor, set_realtime_priority  # noqa: PLC0415
    from amphib_msgs.msg import MotionCue  # noqa: PLC0415
    from amphib_msgs.srv import SimCommand  # noqa: PLC0415

    procs = []
    log = Path(os.environ.get('TMPDIR', '/tmp'))
    rt = ['-p', f'rt_priority:={args.rt_priority}', '-p', f'executor:={args.executor}']
    for exe, extra in (('sim', ['-p', f'scenario:={SCENARIO}', '-p', 'use_scenario_driver:=true',
                                *rt]),
                       ('motion_cue', rt)):
        err = open(log / f'bench_sim_{exe}.err', 'wb')
        procs.append(subprocess.Popen([str(LIB / exe), '--ros-args', *extra], env=env,
                                      stdout=subprocess.DEVNULL, stderr=err,
                                      start_new_session=True))
    floor_cmds = {'': [sys.executable, '-c', FLOOR_PROBE, str(args.duration)]}  # normal
    if 0 < args.rt_priority < 99:   # and one under SCHED_FIFO just above the nodes: the best
        # any thread gets on this machine (~20 us of work per wake: no load on the graph)
        floor_cmds['_rt'] = ['chrt', '-f', str(args.rt_priority + 1), *floor_cmds['']]
    rclpy.init()
    node = Node('bench_sim')
    ex = make_executor(args.executor)
    if args.rt_priority > 0:     # this receiver stands for the platform's (real-time) driver
        set_realtime_priority(args.rt_priority, node.get_logger(), all_threads=True)
    ex.add_node(node)
    imu_rx: dict[int, float] = {}
    cue_rx: list[tuple[int, float, bool]] = []
    diags: list[dict[str, str]] = []

    def ns(stamp) -> int:
        return stamp.sec * 1_000_000_000 + stamp.nanosec

    node.create_subscription(Imu, 'imu/data',  # first receipt of each stamp
                             lambda m: imu_rx.setdefault(ns(m.header.stamp), time.monotonic()),
                             1000)
    node.create_subscription(MotionCue, 'motion/cue', lambda m: cue_rx.append(
        (ns(m.header.stamp), time.monotonic(), m.stale)), 1000)
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diags.append(
        {**{kv.key: kv.value for kv in m.status[0].values}, 'rx': time.monotonic()}), 100)
    cli = node.create_client(SimCommand, 'sim/command')
    try:
        if not cli.wait_for_service(timeout_sec=30.0):
            print('bench_sim: sim/command did not appear within 30 s', file=sys.stderr)
            return 1
        deadline = time.monotonic() + 30.0
        while (not cue_rx or not imu_rx) and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        cpu0 = [_cpu_s(p.pid) for p in procs]
        warm = cli.call_async(SimCommand.Request(command=SimCommand.Request.RESUME))
        while not warm.done():            # first call on a fresh client: DDS matching
            ex.spin_once(timeout_sec=0.01)
        imu_rx.clear()
        t_start = time.monotonic()
        fut = cli.call_async(SimCommand.Request(command=SimCommand.Request.START))
        while not fut.done() or not any(s > 0 for s in imu_rx):
            ex.spin_once(timeout_sec=0.001)
        start_effect = min(r for s, r in imu_rx.items() if s > 0) - t_start
        floors = {k: subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
                  for k, c in floor_cmds.items()}
        t0 = time.monotonic()
        imu_rx.clear()
        cue_rx.clear()
        n_diag0 = len(diags)
        while time.monotonic() - t0 < args.duration + 1.2:
            ex.spin_once(timeout_sec=0.05)
        wall = time.monotonic() - t0
        cpu1 = [_cpu_s(p.pid) for p in procs]
        floor_late: dict[str, list[float]] = {}
        for k, f in floors.items():
            try:
                floor_late[k] = json.loads(f.communicate(timeout=30)[0])
            except ValueError:
                floor_late[k] = []
        # freeze the measurement before PAUSE (while paused, the same stamp repeats)
        imu_meas = dict(imu_rx)
        cue_meas = list(cue_rx)
        diag_meas = list(diags)
        # PAUSE and RESUME: receive time of the last / first advancing sample after the request
        pause_rx: dict[int, float] = {}
        node.create_subscription(Imu, 'imu/data', lambda m: pause_rx.setdefault(
            ns(m.header.stamp), time.monotonic()), 1000)
        t_pause = time.monotonic()
        fut = cli.call_async(SimCommand.Request(command=SimCommand.Request.PAUSE))
        while time.monotonic() - t_pause < 1.0:
            ex.spin_once(timeout_sec=0.005)
        s_last = max(pause_rx)
        pause_effect = pause_rx[s_last] - t_pause
        t_resume = time.monotonic()
        fut = cli.call_async(SimCommand.Request(command=SimCommand.Request.RESUME))
        while time.monotonic() - t_resume < 1.0 and max(pause_rx) == s_last:
            ex.spin_once(timeout_sec=0.001)
        resume_effect = pause_rx[max(pause_rx)] - t_resume
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
        node.destroy_node()
        rclpy.try_shutdown()

    windows = [d for d in diag_meas[n_diag0:] if d.get('run_state') == 'RUNNING']
    full = windows[1:-1] if len(windows) > 2 else windows   # first/last window partial
    # sim time -> scheduled wall instant: the offset the sim reported in the first
    # diagnostics received after the sample (it changes only when steps are dropped)
    offsets = [(float(d['rx']), float(d['wall_minus_sim_s'])) for d in windows]

    def offset(rx: float) -> float:
        return next((o for t, o in offsets if t >= rx), offsets[-1][1] if offsets else math.nan)

    stamps = sorted(imu_meas)
    rx_late = [(imu_meas[s] - (s * 1e-9 + offset(imu_meas[s]))) * 1e3 for s in stamps]
    # end to end from the least-delayed samples of the first and last 5 s (lower envelope
    # of receive - stamp), so a stall of this receiving process does not bias it
    rtf_e2e = float('nan')
    if len(stamps) > 1000:
        head, tail = stamps[:500], stamps[-500:]
        off0 = min(imu_meas[s] - s * 1e-9 for s in head)
        off1 = min(imu_meas[s] - s * 1e-9 for s in tail)
        span = (tail[-1] - head[0]) * 1e-9
        rtf_e2e = span / (span + off1 - off0)
    first_cue: dict[int, float] = {}
    for s, r, stale in cue_meas:
        if not stale:
            first_cue.setdefault(s, r)
    fresh = [(s, r) for s, r in first_cue.items() if s in imu_meas]
    lat_e2e = [(r - (s * 1e-9 + offset(r))) * 1e3 for s, r in fresh]
    lat_hop = [(r - imu_meas[s]) * 1e3 for s, r in fresh]
    res = {
        'duration_s': round(wall, 2),
        'rtf_windows_mean': round(statistics.fmean(float(d['real_time_factor']) for d in full),
                                  5) if full else None,
        'rtf_windows_min': min(float(d['real_time_factor']) for d in full) if full else None,
        'rtf_end_to_end': round(rtf_e2e, 5),
        'sim_lateness_p50_ms_median': statistics.median(float(d['lateness_p50_ms'])
                                                        for d in full) if full else None,
        'sim_lateness_p99_ms_max': max(float(d['lateness_p99_ms']) for d in full)
        if full else None,
        'sim_lateness_p99_ms_median': statistics.median(float(d['lateness_p99_ms'])
                                                        for d in full) if full else None,
        # every output of the measured run (the sim's run histogram, 0.1 ms bins), not windows
        'sim_lateness_p99_ms_run': float(windows[-1]['lateness_p99_run_ms'])
        if windows and 'lateness_p99_run_ms' in windows[-1] else None,
        'sim_lateness_share_over_5ms_run': round(int(windows[-1]['lateness_over_5ms_run'])
                                                 / max(int(windows[-1]['outputs_run']), 1), 4)
        if windows and 'outputs_run' in windows[-1] else None,
        'sim_lateness_max_ms': max(float(d['lateness_max_ms']) for d in full) if full else None,
        'sim_wake_late_p99_ms_median': statistics.median(float(d['wake_late_p99_ms'])
                                                         for d in full) if full else None,
        'sim_work_p50_ms_median': statistics.median(float(d['work_p50_ms'])
                                                    for d in full) if full else None,
        'sim_work_p99_ms_median': statistics.median(float(d['work_p99_ms'])
                                                    for d in full) if full else None,
        'rx_lateness_p50_ms': round(_pct(rx_late, 50), 3),
        'rx_lateness_p99_ms': round(_pct(rx_late, 99), 3),
        'rx_lateness_p99_ms_median': _window_p99(list(zip(stamps, rx_late))),
        'dropped_steps': int(windows[-1]['dropped_steps_total']) if windows else None,
        'substeps_max': max(int(d['substeps_max']) for d in windows) if windows else None,
        'imu_messages': len(stamps),
        'cue_messages': len(cue_meas),
        'cue_stale_messages': sum(1 for _, _, st in cue_meas if st),
        'sim_cpu_percent': round(100.0 * (cpu1[0] - cpu0[0]) / wall, 1),
        'sim_cpu_percent_diag_median': statistics.median(float(d['cpu_percent'])
                                                         for d in full) if full else None,
        'motion_cue_cpu_percent': round(100.0 * (cpu1[1] - cpu0[1]) / wall, 1),
        'latency_e2e_ms_p50': round(_pct(lat_e2e, 50), 3),
        'latency_e2e_ms_p95': round(_pct(lat_e2e, 95), 3),
        'latency_e2e_ms_p99': round(_pct(lat_e2e, 99), 3),
        'latency_e2e_p99_ms_median': _window_p99(list(zip((s for s, _ in fresh), lat_e2e))),
        'latency_e2e_share_over_5ms': round(sum(x > 5.0 for x in lat_e2e)
                                            / max(len(lat_e2e), 1), 4),
        'latency_hop_ms_p50': round(_pct(lat_hop, 50), 3),
        'latency_hop_ms_p99': round(_pct(lat_hop, 99), 3),
        'start_effect_ms': round(start_effect * 1e3, 1),
        'pause_effect_ms': round(pause_effect * 1e3, 1),
        'resume_effect_ms': round(resume_effect * 1e3, 1),
        'rt_priority': args.rt_priority,
        'executor': args.executor,
        'load_average': os.getloadavg(),
    }
    for k, late in floor_late.items():
        res[f'floor{k}_wake_late_ms_p50'] = round(_pct(late, 50), 3)
        res[f'floor{k}_wake_late_ms_p99'] = round(_pct(late, 99), 3)
        # like the sim's numbers: p99 of each 1-s window (100 samples), median over windows
        res[f'floor{k}_wake_late_p99_ms_median'] = round(statistics.median(
            _pct(late[i:i + 100], 99) for i in range(0, len(late) - 99, 100)), 3) \
            if len(late) >= 100 else None
    text = json.dumps(res, indent=1)
    print(text)
    if args.json:
        args.json.write_text(text + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
