"""``sim`` node: the AmphibVehicle paced to the wall clock, and its ``--batch`` runner.

Live (contract G): ``ros2 run amphib_dynamics sim [--ros-args --params-file P.yaml]``

* starts IDLE (publishing at the output rate, time not advancing); ``sim/command``
  (amphib_msgs/srv/SimCommand) START / PAUSE / RESUME / RESET / EXIT / LOAD_SCENARIO with
  state-machine refusals that say why;
* a dedicated thread paces the vehicle: every output period (``output_rate_hz``, 100 Hz) it
  wakes, integrates the elapsed wall time in fixed steps of ``solver.dt_s`` (1 kHz), catching
  up after a late wake-up with extra substeps (at most ``max_catchup_steps``; beyond that the
  steps are dropped, counted, and the sim falls behind the wall clock) and publishes
  ``/clock``, ``vehicle/odom``, ``imu/data``, ``vehicle/state``, ``visual/pose``; ``sound/cue`` and
  ``cockpit/instruments`` at ``feeds_rate_hz`` (20 Hz); ``/diagnostics`` (absolute, as
  diagnostic_updater publishes it; statuses named after the node's fully qualified name) at
  1 Hz with its own timing (lateness percentiles, substeps, real-time factor, dropped steps,
  CPU, driver-input counters). With ``realtime: false`` it runs as fast as possible;
* wall time, whatever ``use_sim_time`` says: the pacer, the feeds and the diagnostics run on
  ``time.monotonic`` in the pacing thread, the EXIT delay and the one-time check for another
  ``/clock`` publisher on ROS timers on the steady clock (the sim publishes ``/clock``
  itself: its own sim time stands still while IDLE);
* ``driver/input`` (amphib_msgs/DriverInput): NaN/inf or an unknown mode is rejected,
  out-of-range values are clamped; both are counted and reported, never integrated;
* every vehicle/terrain/ramp/wave/solver setting is a ROS parameter generated from
  :func:`amphib_dynamics.params.param_specs` (``group.field``, description with unit, range,
  source); a set of changes is validated as a whole by :func:`~amphib_dynamics.params.updated`
  and rejected atomically with its reason; changes are applied at once while IDLE, otherwise
  at the next RESET (the result's reason says so);
* the run's start (``InitialConditions``) is the parameters ``initial.x_m``, ``initial.y_m``,
  ``initial.yaw_rad``, ``initial.speed_mps``, ``initial.afloat``, ``initial.roll_rad`` (ranges
  InitialConditions' own, :func:`initial_specs`): checked as a whole with the set's other
  changes (an afloat start on the new parameters, :func:`_checked_initial`), refused while
  RUNNING/PAUSED (needs a reset), applied at once while IDLE; LOAD_SCENARIO and a
  ``scenario`` at start-up replace them (and every ``group.field``) with the scenario's.

Batch: ``sim --batch SCENARIO.yaml [--duration S] --record OUT.mcap`` (parsed before any
rclpy initialisation; no DDS): the same vehicle, driver profile of the scenario, the same
topics and conversions (:mod:`amphib_dynamics.nodes.convert`) with simulation-time stamps,
as fast as possible, into a rosbag2-compatible MCAP (:class:`amphib_dynamics.mcap_bag.
BagWriter`, chunks of 1 s of simulation time); one summary line on stdout; a bad scenario,
option or output path gives one line on stderr, exit 1, before anything is written.

An argument outside ``--ros-args`` that the live node does not take (``sim --bacth ...``,
``sim --frob``) is refused in one line, exit 2 (it used to start a live sim that never
ended); parameter overrides the node does not declare are named in one warning at start-up.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, field, fields, replace
import functools
import gc
import importlib.metadata
import math
import re
import sys
import threading
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from amphib_dynamics.feeds import FeedParams, FeedState
from amphib_dynamics.mcap_bag import BATCH_CHUNK_TIME_S, BagError, BagWriter
from amphib_dynamics.nodes import convert
from amphib_dynamics.nodes.rt import (
    TypedNode,
    declare_executor,
    declare_rt_priority,
    init_or_exit,
    make_executor,
    own_args,
    print_help,
    refuse_own_args,
    set_normal_priority,
    set_realtime_priority,
    sigint_without_keyboard_interrupt,
    spin_until_shutdown,
    steady_clock,
    warn_undeclared_overrides,
)
from amphib_dynamics.outputs import OutputError, check_new_file
from amphib_dynamics.params import (
    ParamError,
    ParamSpec,
    SimParams,
    flatten,
    param_specs,
    updated,
)
from amphib_dynamics.scenario import (
    Scenario,
    ScenarioError,
    load_scenario_file,
    parse_scenario,
    read_scenario_text,
)
from amphib_dynamics.sensors import ImuNoiseStream, MtiNoise
from amphib_dynamics.topic_names import resolve_topic
from amphib_dynamics.vehicle import (
    INITIAL_LIMITS,
    AmphibVehicle,
    DriverCommand,
    InitialConditions,
    afloat_start_height,
)
from amphib_msgs.msg import CockpitInstruments, DriverInput, SoundCue, VehicleState
from amphib_msgs.srv import SimCommand

NODE_NAME = 'sim'
RUN_IDLE, RUN_RUNNING, RUN_PAUSED = 0, 1, 2
RUN_NAMES = {RUN_IDLE: 'IDLE', RUN_RUNNING: 'RUNNING', RUN_PAUSED: 'PAUSED'}

#: (topic, type) published at the output rate, then at the feeds rate (contract G)
FAST_TOPICS = (('/clock', 'rosgraph_msgs/msg/Clock'), ('vehicle/odom', 'nav_msgs/msg/Odometry'),
               ('imu/data', 'sensor_msgs/msg/Imu'),
               ('vehicle/state', 'amphib_msgs/msg/VehicleState'),
               ('visual/pose', 'geometry_msgs/msg/PoseStamped'))
FEED_TOPICS = (('sound/cue', 'amphib_msgs/msg/SoundCue'),
               ('cockpit/instruments', 'amphib_msgs/msg/CockpitInstruments'))
#: ``--feeds-rate`` of ``--batch`` when not given, Hz (the live ``feeds_rate_hz``'s default).
DEFAULT_FEEDS_RATE_HZ = 20.0
#: Options of ``sim`` outside ``--ros-args`` (for "did you mean" on a typo).
SIM_OPTIONS = ('--batch', '--duration', '--record', '--rate', '--feeds-rate', '--imu-seed',
               '--no-imu-noise', '--help', '--ros-args')
#: What ``--batch`` records besides the sim's outputs: the scenario's driver profile.
INPUT_TOPICS = (('driver/input', 'amphib_msgs/msg/DriverInput'),)
#: EXIT: the reply goes out, the process ends this long after it (steady clock), s.
EXIT_DELAY_S = 0.3
#: Another ``/clock`` publisher is looked for every this (steady clock), s, ...
CLOCK_CHECK_PERIOD_S = 1.0
#: ... this many times from start-up, warned about once (discovery of another process's
#: publisher took 2.5 s on loopback here).
CLOCK_CHECKS = 10


def max_gear() -> int:
    """Highest forward gear: the number of ``driveline.gearN_ratio`` parameters."""
    n = [int(m.group(1)) for s in param_specs()
         if (m := re.fullmatch(r'driveline\.gear(\d+)_ratio', s.name))]
    return max(n) if n else 1


def _percentile(values: list[float], q: float) -> float:
    if not values:
        return 0.0
    s = sorted(values)
    k = min(int(math.ceil(q / 100.0 * len(s))) - 1, len(s) - 1)
    return s[max(k, 0)]


# ------------------------------------------------------------------------- shared core
class SimCore:
    """Vehicle + driver + feeds + the message set of one output instant (live and batch)."""

    def __init__(self, params: SimParams, initial: InitialConditions | None = None,
                 feed_params: FeedParams | None = None, imu_noise: ImuNoiseStream | None = None):
        self.params = params
        self.imu_noise = imu_noise     # None: imu/data carries the truth
        self.initial = initial or InitialConditions()
        self.vehicle = AmphibVehicle(params, self.initial)
        self.feeds = FeedState(feed_params)
        self.command = DriverCommand()
        self.steps = 0
        self.phases_reached: list[str] = [self.vehicle.phase.name]  # LAND, or AFLOAT

    @property
    def dt_s(self) -> float:
        return self.params.solver.dt_s

    def reset(self, params: SimParams | None = None,
              initial: InitialConditions | None = None) -> None:
        params = params if params is not None else self.params
        if params is not self.vehicle.params:
            self.params = params
            self.vehicle = AmphibVehicle(params, initial or self.initial)
        if initial is not None:
            self.initial = initial
        self.vehicle.reset(self.initial)
        self.feeds.reset()
        if self.imu_noise is not None:
            self.imu_noise.restart()      # a new record: new sensor biases
        self.steps = 0
        self.phases_reached = [self.vehicle.phase.name]

    def apply_live(self, params: SimParams) -> None:
        """Swap in parameters that do not need a reset, keeping the vehicle's state.

        Uses ``AmphibVehicle.set_params`` (keeps time, pose, velocities, phase); with an
        older vehicle without it, re-derives its constants through ``_setup()``.
        """
        self.params = params
        setup = getattr(self.vehicle, 'set_params', None)
        if callable(setup):
            setup(params)
        elif callable(getattr(self.vehicle, '_setup', None)):
            self.vehicle.params = params
            self.vehicle._setup()

    def advance(self, n: int, driver: Callable[[float], DriverCommand] | None = None) -> None:
        """``n`` fixed steps; ``driver(t_s)`` (a scenario profile) or the held command."""
        dt = self.dt_s
        veh = self.vehicle
        # Events exist only on the step they happen. A full snapshot per 1 kHz step costs ~3x
        # the step itself, so read the step's event tuple directly when the vehicle has it
        # (AmphibVehicle keeps it in ``_events``; contract C exposes events only through
        # snapshot(), which stays the fallback).
        fast = isinstance(getattr(veh, '_events', None), tuple)
        for _ in range(n):
            cmd = driver(veh.t_s) if driver is not None else self.command
            veh.step(dt, cmd)
            self.steps += 1
            if fast:
                events = veh._events
                if events:
                    self.feeds.observe_events(events)
            else:
                snap = veh.snapshot()
                if snap.events or snap.forces.slip:
                    self.feeds.observe(snap)
            name = veh.phase.name
            if name != self.phases_reached[-1]:
                self.phases_reached.append(name)

    def messages(self, run_state: int, with_feeds: bool,
                 only: set[str] | None = None) -> Iterator[tuple[str, Any]]:
        """(topic, message) of this instant, stamped with simulation time.

        ``only``: relative topic names to build (None = all); the others cost nothing.
        """
        snap = self.vehicle.snapshot()
        t = convert.stamp(snap.t_s)
        # engine overspeed (land.engine_overspeed), sampled once per output: latched for the
        # cockpit warning and the diagnostics status 'sim: vehicle'
        self.feeds.observe_engine(self.params.driveline, snap.engine_speed_rps)
        # imu/data first: it drives the motion platform (latency budget, docs/graph.md)
        builders: list[tuple[str, Callable[[], Any]]] = [
            ('imu/data', lambda: convert.imu(snap, t, self.imu_noise)),
            ('/clock', lambda: convert.clock(snap.t_s)),
            ('vehicle/odom', lambda: convert.odometry(snap, t)),
            ('vehicle/state', lambda: convert.vehicle_state(snap, t, run_state)),
            ('visual/pose', lambda: convert.pose_stamped(snap, t)),
        ]
        if with_feeds:
            builders += [
                ('sound/cue', lambda: convert.sound_cue(self.feeds.sound(snap), t)),
                ('cockpit/instruments', lambda: convert.cockpit(
                    self.feeds.cockpit(snap, self.command.mode), t)),
            ]
        for topic, build in builders:
            if only is None or topic in only:
                yield topic, build()


# ------------------------------------------------------------------------- batch mode
def batch_main(argv: list[str]) -> int:
    """``sim --batch SCENARIO.yaml --duration S --record OUT.mcap``; returns the exit code."""
    ap = argparse.ArgumentParser(
        prog='sim --batch', description='Run a scenario as fast as possible into an MCAP.')
    ap.add_argument('--batch', metavar='SCENARIO.yaml', required=True)
    ap.add_argument('--duration', type=float, default=None, metavar='S',
                    help='simulated seconds (default: the scenario\'s duration_s)')
    ap.add_argument('--record', metavar='OUT.mcap', required=True)
    ap.add_argument('--rate', type=float, default=100.0, metavar='HZ',
                    help='output rate of odom/imu/state/pose/clock (default 100)')
    ap.add_argument('--feeds-rate', type=float, default=None, metavar='HZ',
                    help=f'rate of sound/cue and cockpit/instruments (default '
                         f'{DEFAULT_FEEDS_RATE_HZ:g}, at most --rate)')
    ap.add_argument('--imu-seed', type=int, default=0, metavar='N',
                    help='seed of the MTi noise on imu/data (default 0), as the live sim')
    ap.add_argument('--no-imu-noise', action='store_true',
                    help='imu/data carries the truth (no MTi noise and biases)')
    args = ap.parse_args(argv)
    t_wall = time.perf_counter()
    try:
        text = read_scenario_text(args.batch)
        scen = parse_scenario(text, args.batch)
        duration = scen.duration_s if args.duration is None else args.duration
        if not (0.0 < duration <= 1e6) or not math.isfinite(duration):
            raise ScenarioError(f'--duration {args.duration}: must be in (0, 1e6] s')
        _check_rates(args)
        if not 0 <= args.imu_seed < 2**31:
            raise ScenarioError(f'--imu-seed {args.imu_seed}: must be 0 .. 2^31-1')
        check_new_file(args.record, '--record', noun='a recording')
        imu_noise = None if args.no_imu_noise else ImuNoiseStream(MtiNoise(), args.rate,
                                                                  args.imu_seed)
        core = SimCore(scen.params, scen.initial, imu_noise=imu_noise)
        steps_out = max(int(round(1.0 / (args.rate * core.dt_s))), 1)
        feed_every = max(int(round(args.rate / args.feeds_rate)), 1)
        try:
            wanted = _wanted_topics(scen) | {'/driver/input'}   # the inputs: always recorded
        except ScenarioError as err:
            raise ScenarioError(f'{args.batch}: {err}') from None
        wanted_rel = {t for t, _ in FAST_TOPICS + FEED_TOPICS if resolve_topic(t) in wanted}
        n_out = int(math.floor(duration / (steps_out * core.dt_s) + 1e-9))
        meta = {'amphib_run': _run_metadata(scen, duration),
                'amphib_scenario': {'path': args.batch, 'yaml': text}}
        # the driver profile as the inputs the run was driven with: one message at 0 and one
        # at each later breakpoint (held in between, as the sim holds driver/input)
        inputs = [(0.0, scen.driver.at(0.0))] + [
            (t_b, cmd) for t_b, cmd in scen.driver.breakpoints if 0.0 < t_b <= duration]
        with BagWriter(args.record, metadata=meta, chunk_time_s=BATCH_CHUNK_TIME_S) as bag:
            for topic, msg_type in FAST_TOPICS + FEED_TOPICS + INPUT_TOPICS:
                if resolve_topic(topic) in wanted:
                    bag.add_topic(resolve_topic(topic), msg_type)
            for k in range(n_out + 1):
                if k:
                    core.advance(steps_out, scen.driver.at)
                ns = convert.stamp_ns(core.vehicle.t_s)
                while inputs and '/driver/input' in wanted and \
                        convert.stamp_ns(inputs[0][0]) <= ns:
                    t_b, cmd = inputs.pop(0)
                    t_in = convert.stamp(t_b)
                    bag.write('/driver/input', serialize_message(convert.driver_input(
                        cmd, t_in)), convert.stamp_ns(t_b), convert.stamp_ns(t_b))
                for topic, msg in core.messages(RUN_RUNNING, k % feed_every == 0, wanted_rel):
                    bag.write(resolve_topic(topic), serialize_message(msg), ns, ns)
            counts = dict(bag.message_counts)
    except (ScenarioError, ParamError, BagError, OutputError, OSError) as err:
        print(f'sim --batch: {err}', file=sys.stderr)
        return 1
    wall = time.perf_counter() - t_wall
    sim_t = core.vehicle.t_s
    print(f'sim --batch: {scen.name}: {sim_t:.2f} s simulated in {wall:.2f} s '
          f'({sim_t / max(wall, 1e-9):.0f}x real time), phases '
          f'{" > ".join(core.phases_reached)}, {sum(counts.values())} messages on '
          f'{len(counts)} topics -> {args.record}')
    return 0


def _check_rates(args: argparse.Namespace) -> None:
    """``--rate`` in 1 .. 1000 Hz, ``--feeds-rate`` in 0.1 .. --rate (the default filled
    in); ScenarioError naming the one that is wrong (one message named both)."""
    if not 1.0 <= args.rate <= 1000.0:
        raise ScenarioError(f'--rate {args.rate:g}: must be in 1 .. 1000 Hz')
    default = args.feeds_rate is None
    if default:
        args.feeds_rate = DEFAULT_FEEDS_RATE_HZ
    if not 0.1 <= args.feeds_rate <= args.rate:
        given = ' (its default)' if default else ''
        raise ScenarioError(f'--feeds-rate {args.feeds_rate:g}{given}: must be in 0.1 .. '
                            f'{args.rate:g} Hz (not above --rate {args.rate:g})')


def _wanted_topics(scen: Scenario) -> set[str]:
    every = {resolve_topic(t) for t, _ in FAST_TOPICS + FEED_TOPICS + INPUT_TOPICS}
    if not scen.record_topics:
        return every
    wanted = {resolve_topic(t) for t in scen.record_topics}
    unknown = sorted(wanted - every)
    if unknown:
        raise ScenarioError(f'record.topics: {unknown[0]} is not a sim topic (sim topics: '
                            f'{", ".join(sorted(every))})')
    return wanted


def _run_metadata(scen: Scenario, duration: float) -> dict[str, str]:
    from amphib_dynamics.scenario import scenario_to_yaml  # noqa: PLC0415
    try:
        ver = importlib.metadata.version('amphib_dynamics')
    except importlib.metadata.PackageNotFoundError:
        ver = 'unknown'
    return {'scenario': scen.name, 'seed': str(scen.seed), 'duration_s': f'{duration:g}',
            'mode': 'batch', 'software': f'amphib_dynamics {ver}',
            'scenario_yaml': scenario_to_yaml(scen)}


# ------------------------------------------------------------------------- live node
_TYPES = {'/clock': Clock, 'vehicle/odom': Odometry, 'imu/data': Imu,
          'vehicle/state': VehicleState, 'visual/pose': PoseStamped, 'sound/cue': SoundCue,
          'cockpit/instruments': CockpitInstruments}


class StartupError(Exception):
    """Invalid start-up configuration (one line)."""


class _LatenessHistogram:
    """Lateness of every output of a run in 0.1 ms bins (the last bin: >= 200 ms)."""

    BIN_S, BINS = 1e-4, 2001

    def __init__(self) -> None:
        self.counts = [0] * self.BINS
        self.n = 0

    def add(self, late_s: float) -> None:
        self.counts[min(max(int(late_s / self.BIN_S), 0), self.BINS - 1)] += 1
        self.n += 1

    def percentile(self, q: float) -> float:
        """Upper edge of the bin holding the q-th percentile (s); 0 when empty."""
        if not self.n:
            return 0.0
        need, acc = q / 100.0 * self.n, 0
        for i, c in enumerate(self.counts):
            acc += c
            if acc >= need:
                return (i + 1) * self.BIN_S
        return self.BINS * self.BIN_S

    def count_over(self, late_s: float) -> int:
        return sum(self.counts[int(round(late_s / self.BIN_S)):])


@dataclass
class _Timing:
    """Timing counters of one diagnostics window (wall clock)."""

    t0_wall: float
    t0_cpu: float
    t0_sim: float
    lateness_s: list[float]
    substeps: list[int]
    wake_s: list[float] = field(default_factory=list)   # woke up after the due instant
    work_s: list[float] = field(default_factory=list)   # stepping + messages + publish
    running_wall_s: float = 0.0
    running_sim_s: float = 0.0


#: The run's start (:class:`~amphib_dynamics.vehicle.InitialConditions`) as the ROS
#: parameters ``initial.<field>``: unit and meaning (the ranges are InitialConditions' own
#: check, :func:`initial_specs`).
INITIAL_FIELDS = {
    'x_m': ('m', "start: CG odom X (afloat: over water deep enough, "
                 "vehicle.afloat_start_height)"),
    'y_m': ('m', 'start: CG odom Y'),
    'yaw_rad': ('rad', "start heading (REP-103; 0 = odom +X, the bank's fall line)"),
    'speed_mps': ('m/s', 'start speed along body x (on land the track speed, afloat the '
                         'surge)'),
    'afloat': ('', 'start floating in calm water, released at the calm float, instead of '
                   'on land'),
    'roll_rad': ('rad', 'heel at the release, afloat only (REP-103: positive = left side '
                        'up)'),
}


@functools.cache
def initial_specs() -> tuple[ParamSpec, ...]:
    """A :class:`ParamSpec` per InitialConditions field (``initial.x_m`` ...; needs a reset).

    The range of a number is the one ``InitialConditions`` checks
    (``vehicle.INITIAL_LIMITS``), so the two cannot differ.
    """
    default = InitialConditions()
    out = []
    for f in fields(InitialConditions):
        unit, text = INITIAL_FIELDS[f.name]
        value = getattr(default, f.name)
        lim = INITIAL_LIMITS.get(f.name)
        lo, hi = (None, None) if lim is None else (-lim, lim)
        out.append(ParamSpec(
            name=f'initial.{f.name}', default=value, unit=unit, lo=lo, hi=hi,
            description=text, source="vehicle.InitialConditions (a scenario's initial:)",
            needs_reset=True, type=type(value)))
    return tuple(out)


def _sim_descriptors(specs: Iterable[ParamSpec] | None = None
                     ) -> list[tuple[str, Any, ParameterDescriptor]]:
    """(name, default, descriptor) for every SimParams parameter (or of ``specs``)."""
    out = []
    for s in param_specs() if specs is None else specs:
        rng = ('any value' if s.lo is None and s.hi is None else
               f'{"-inf" if s.lo is None else f"{s.lo:g}"} .. '
               f'{"inf" if s.hi is None else f"{s.hi:g}"}')
        desc = (f'{s.description} [{s.unit}]; range {rng}; default {s.default!r} '
                f'(source: {s.source})' + ('; change applies at the next RESET'
                                           if s.needs_reset else ''))
        d = ParameterDescriptor(name=s.name, description=desc)
        if s.type is float:
            d.type = ParameterType.PARAMETER_DOUBLE   # an integer is taken (TypedNode)
            if s.lo is not None and s.hi is not None:
                d.floating_point_range = [FloatingPointRange(
                    from_value=float(s.lo), to_value=float(s.hi), step=0.0)]
        elif s.type is int:
            d.type = ParameterType.PARAMETER_INTEGER
            if s.lo is not None and s.hi is not None:
                d.integer_range = [IntegerRange(from_value=int(s.lo), to_value=int(s.hi),
                                                step=1)]
        elif s.type is bool:
            d.type = ParameterType.PARAMETER_BOOL
        else:
            d.type = ParameterType.PARAMETER_STRING
        out.append((s.name, s.default, d))
    return out


def _initial_values(initial: InitialConditions) -> dict[str, Any]:
    """``initial`` as the ``initial.<field>`` parameters' values."""
    return {f'initial.{k}': v for k, v in asdict(initial).items()}


def _replaced_overrides(given: dict[str, Any], scenario: dict[str, Any],
                        default: dict[str, Any]) -> list[str]:
    """``name (given -> scenario's)`` of every parameter given other than its default
    (an override of ``-p`` / ``--params-file``) that a scenario at start-up replaces with
    another value: rcl took it, the scenario drops it, and it used to go without a word."""
    return [f'{k} ({given[k]!r} -> {scenario.get(k)!r})' for k in given
            if given[k] != default.get(k) and scenario.get(k) != given[k]]


def _checked_initial(params: SimParams, initial: InitialConditions,
                     changes: dict[str, Any]) -> InitialConditions:
    """``initial`` with the ``initial.*`` ``changes`` (by field), checked as a whole on
    ``params`` (an afloat start over water deep enough); ValueError with
    InitialConditions' / afloat_start_height's one line, named ``initial.<field>``."""
    try:
        new = replace(initial, **changes)
        if new.afloat:
            afloat_start_height(params, new)
    except ValueError as err:
        raise ValueError(f'initial.{err}') from None
    return new


class SimNode(TypedNode):
    """The live simulator (contract G)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._lock = threading.RLock()
        self._specs = {s.name: s for s in param_specs()}
        try:
            self._init()
        except ParameterException as err:     # out of range / wrong type at start-up
            raise StartupError(f'{NODE_NAME}: ' + ' '.join(str(err).split())) from None

    def _init(self) -> None:
        # --- own parameters
        ro = {'read_only': True}
        self._out_rate = self._declare_float(
            'output_rate_hz', 100.0, 10.0, 1000.0,
            'rate of /clock, odom, imu, state, pose [Hz] (contract G: 100 Hz)', **ro)
        self._feeds_rate = self._declare_float(
            'feeds_rate_hz', 20.0, 1.0, 100.0,
            'rate of sound/cue and cockpit/instruments [Hz] (contract G: 20 Hz)', **ro)
        self._diag_rate = self._declare_float(
            'diagnostics_rate_hz', 1.0, 0.1, 10.0, 'rate of diagnostics [Hz]', **ro)
        self._realtime = bool(self.declare_parameter('realtime', True, ParameterDescriptor(
            description='true: paced to the wall clock; false: as fast as possible')).value)
        self._max_catchup = int(self.declare_parameter(
            'max_catchup_steps', 500, ParameterDescriptor(
                description='most substeps in one output period to catch up after a late '
                            'wake-up [steps] (beyond: dropped and counted); range 1 .. '
                            '100000',
                integer_range=[IntegerRange(from_value=1, to_value=100000, step=1)])).value)
        self.rt_priority = declare_rt_priority(self)
        try:
            self.executor_kind = declare_executor(self)
        except ValueError as err:
            raise StartupError(f'{NODE_NAME}: {err}') from None
        self._switch_interval_s = self._declare_float(
            'gil_switch_interval_s', 0.0005, 1e-5, 0.1,
            'CPython GIL switch interval of the sim process [s] (default of CPython 0.005: '
            'too coarse for a 10 ms output period)', read_only=True)
        self._use_scenario_driver = bool(self.declare_parameter(
            'use_scenario_driver', False, ParameterDescriptor(
                description='true: the loaded scenario\'s driver profile drives; false: '
                            'driver/input')).value)
        scenario_path = str(self.declare_parameter('scenario', '', ParameterDescriptor(
            description='scenario YAML loaded at start-up ("" = none)', read_only=True)).value)
        autostart = bool(self.declare_parameter('autostart', False, ParameterDescriptor(
            description='START right after start-up', read_only=True)).value)
        feed_values = {}
        for f in fields(FeedParams):
            lo, hi = f.metadata['range']
            feed_values[f.name] = self._declare_float(
                f'feeds.{f.name}', float(f.default), lo, hi,  # type: ignore[arg-type]
                f'{f.metadata["description"]} [{f.metadata["unit"]}] ({f.metadata["source"]})')
        imu_values = {}
        for f in fields(MtiNoise):
            lo, hi = f.metadata['range']
            imu_values[f.name] = self._declare_float(
                f'imu.{f.name}', float(f.default), lo, hi,  # type: ignore[arg-type]
                f'MTi model: {f.metadata["description"]} [{f.metadata["unit"]}]'
                + (f' ({f.metadata["source"]})' if f.metadata['source'] else ''),
                read_only=True)
        imu_on = bool(self.declare_parameter('imu.noise', True, ParameterDescriptor(
            description='true: imu/data as an MTi reads it (noise and biases of the imu.* '
                        'model, amphib_dynamics.sensors); false: the truth',
            read_only=True)).value)
        imu_seed = int(self.declare_parameter('imu.seed', 0, ParameterDescriptor(
            description='seed of the MTi noise (reproducible runs); range 0 .. 2^31-1',
            read_only=True, integer_range=[IntegerRange(from_value=0, to_value=2**31 - 1,
                                                        step=1)])).value)
        # --- vehicle parameters
        values: dict[str, Any] = {}
        for name, default, desc in _sim_descriptors():
            values[name] = self.declare_parameter(name, default, desc).value
        self._initial_specs = {s.name: s for s in initial_specs()}
        start = {name[len('initial.'):]: self.declare_parameter(name, default, desc).value
                 for name, default, desc in _sim_descriptors(self._initial_specs.values())}
        try:
            params = updated(SimParams(), values)
            feed_params = FeedParams(**feed_values)
            initial = _checked_initial(params, InitialConditions(), start)
        except (ParamError, ValueError) as err:
            raise StartupError(f'{NODE_NAME}: {err}') from None
        self._scenario: Scenario | None = None
        # a scenario replaces the parameters and the start given with -p / --params-file
        # (its file is the whole run); the parameters then show the scenario's values
        if scenario_path:
            try:
                self._scenario = load_scenario_file(scenario_path)
            except ScenarioError as err:   # 'scenario F: no such file', 'F: duration_s ...'
                raise StartupError(f'{NODE_NAME}: {err}') from None
            replaced = _replaced_overrides({**flatten(params), **_initial_values(initial)},
                                           {**flatten(self._scenario.params),
                                            **_initial_values(self._scenario.initial)},
                                           {**flatten(SimParams()),
                                            **_initial_values(InitialConditions())})
            if replaced:
                self.get_logger().warning(
                    f'scenario {self._scenario.name!r} replaces {len(replaced)} parameter '
                    f'override(s) given with -p / --params-file: {", ".join(replaced)} (the '
                    'scenario is the whole run; set them after start-up, or in the scenario)')
            params = self._scenario.params
            initial = self._scenario.initial
        self._core = SimCore(params, initial, feed_params, ImuNoiseStream(
            MtiNoise(**imu_values), self._out_rate, imu_seed) if imu_on else None)
        self._run_state = RUN_IDLE
        self._inputs = convert.InputCheck(max_gear())
        self._steps_per_output = max(int(round(1.0 / (self._out_rate * self._core.dt_s))), 1)
        self._feed_every = max(int(round(self._out_rate / self._feeds_rate)), 1)
        self._anchor_wall = time.monotonic()
        # the output grid: origin now, one period apart (the pacer keeps it; START anchors
        # the sim time on it)
        self._period = 1.0 / self._out_rate
        self._next_t = self._anchor_wall
        self._anchor_steps = 0
        self._dropped = 0
        self._skipped_outputs = 0
        self._exit_requested = False
        self._last_running_wake: float | None = None
        self._stop = threading.Event()
        self._run_hist = _LatenessHistogram()
        # --- interfaces
        self._pubs = {topic: self.create_publisher(_TYPES[topic], topic, 10)
                      for topic, _ in FAST_TOPICS + FEED_TOPICS}
        self._diag_pub = self.create_publisher(DiagnosticArray, convert.DIAGNOSTICS_TOPIC, 10)
        self._diag_names = {task: convert.diagnostic_name(self.get_fully_qualified_name(), task)
                            for task in ('timing', 'vehicle')}
        self.create_subscription(DriverInput, 'driver/input', self._on_driver, 10)
        self.create_service(SimCommand, 'sim/command', self._on_command)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._post_set)
        if self._scenario is not None:
            self._sync_ros_params(self._core.params, self._core.initial)
        if autostart:   # START as the command does it: sim time anchored on the output grid
            with self._lock:
                self._command(SimCommand.Request.START, '')
        self._thread = threading.Thread(target=self._loop, name='sim-pacer', daemon=True)
        self._thread.start()
        warn_undeclared_overrides(self)
        # /clock is absolute (every sim in every namespace publishes the one /clock): say so
        # once if another publisher is on the graph (checked while discovery settles)
        self._clock_checks = 0
        self.clock_warning: str | None = None
        self._clock_timer = self.create_timer(CLOCK_CHECK_PERIOD_S, self._check_clock,
                                              clock=steady_clock())
        self.get_logger().info(
            f'{RUN_NAMES[self._run_state]}; step {self._core.dt_s * 1e3:g} ms, output '
            f'{self._out_rate:g} Hz, feeds {self._feeds_rate:g} Hz, '
            f'{"real time" if self._realtime else "as fast as possible"}')

    @property
    def realtime(self) -> bool:
        """Paced to the wall clock (the ``realtime`` parameter, also when set live)."""
        return self._realtime

    def _declare_float(self, name: str, default: float, lo: float, hi: float, text: str,
                       read_only: bool = False) -> float:
        d = ParameterDescriptor(
            description=f'{text}; range {lo:g} .. {hi:g}; default {default:g}',
            read_only=read_only,
            floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi, step=0.0)])
        return float(self.declare_parameter(name, float(default), d).value)

    # ------------------------------------------------------------- pacing thread
    def _loop(self) -> None:
        """Output grid ``next_t`` (one period apart); each tick advances the sim to it.

        The sim time of an output is the grid instant it belongs to (the anchor is put on
        the grid at START/RESUME), so stamps are multiples of the output period and
        ``stamp + wall_minus_sim_s`` is the instant it was due; lateness = publication
        finished minus that instant. A wake-up later than a whole period skips the missed
        grid points and integrates up to the latest one with extra substeps (bounded by
        ``max_catchup_steps``; beyond: dropped and counted).
        """
        fifo = False
        # The executor thread may hold the GIL when the pacer wakes; by default CPython hands
        # it over only after 5 ms (sys.getswitchinterval), a full half output period.
        sys.setswitchinterval(self._switch_interval_s)
        period = self._period
        diag_period = 1.0 / self._diag_rate
        with self._lock:     # the grid set at start-up (START may have anchored on it)
            behind = int((time.monotonic() - self._next_t) / period)
            self._next_t += max(behind, 0) * period
        k = 0
        self._timing = _Timing(time.monotonic(), time.process_time(), 0.0, [], [])
        next_diag = self._next_t + diag_period
        while not self._stop.is_set():
            if (self.rt_priority > 0 and self._realtime) != fifo:
                # SCHED_FIFO only while paced: as fast as possible (realtime:=false, also set
                # live) it never sleeps, and a FIFO busy loop would starve the core
                if fifo:
                    set_normal_priority()
                    fifo = False
                else:
                    fifo = set_realtime_priority(self.rt_priority, self.get_logger())
                    if not fifo:
                        self.rt_priority = 0       # refused once: do not ask every tick
            if self._realtime:
                delay = self._next_t - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            wake = time.monotonic()
            with self._lock:
                if self._realtime:
                    behind = int((wake - self._next_t) / period)
                    if behind > 0:                    # late by whole periods: skip them
                        self._next_t += behind * period
                        self._skipped_outputs += behind
                due_at = self._next_t
                n = self._advance(due_at)
                state = self._run_state
                msgs = list(self._core.messages(state, k % self._feed_every == 0))
            try:
                for topic, msg in msgs:
                    self._pubs[topic].publish(msg)
            except RuntimeError:             # rclpy's RCLError once the context shut down
                if not self.context.ok():
                    break
                raise
            done = time.monotonic()
            tm = self._timing
            if self._realtime:
                tm.lateness_s.append(done - due_at)
                tm.wake_s.append(wake - due_at)
                if state == RUN_RUNNING:
                    self._run_hist.add(done - due_at)
            tm.work_s.append(done - wake)
            tm.substeps.append(n)
            k += 1
            self._outputs_total = k
            if done >= next_diag:
                self._publish_diagnostics(done)
                next_diag += diag_period
                if next_diag < done:
                    next_diag = done + diag_period
            with self._lock:
                if self._realtime:
                    self._next_t = due_at + period
                else:
                    self._next_t = done
            if not self._realtime:
                time.sleep(0)                # let the executor thread take the GIL

    def _advance(self, due_at: float) -> int:
        """Substeps that bring the sim to the grid instant ``due_at`` (bounded catch-up)."""
        if self._run_state != RUN_RUNNING:
            self._last_running_wake = None
            return 0
        core = self._core
        if self._realtime:
            due = int(round((due_at - self._anchor_wall) / core.dt_s)) + self._anchor_steps \
                - core.steps
        else:
            due = self._steps_per_output
        n = min(max(due, 0), self._max_catchup)
        if due > n:
            self._dropped += due - n
            self._anchor_wall += (due - n) * core.dt_s   # the sim falls behind for good
        driver = (self._scenario.driver.at
                  if self._use_scenario_driver and self._scenario is not None else None)
        t0 = core.vehicle.t_s
        core.advance(n, driver)
        tm = getattr(self, '_timing', None)
        if tm is not None:
            tm.running_sim_s += core.vehicle.t_s - t0
            if self._last_running_wake is not None:
                tm.running_wall_s += due_at - self._last_running_wake
        self._last_running_wake = due_at
        return n

    def _set_anchor(self) -> None:
        """Running from now on: sim time continues at the next output grid instant."""
        nxt = getattr(self, '_next_t', None)
        now = time.monotonic()
        if nxt is None or not self._realtime:
            nxt = now
        elif nxt < now:
            nxt += math.ceil((now - nxt) / self._period) * self._period
        self._anchor_wall = nxt
        self._anchor_steps = self._core.steps
        self._last_running_wake = None

    def _publish_diagnostics(self, now: float) -> None:
        with self._lock:
            tm = self._timing
            wall = max(now - tm.t0_wall, 1e-9)
            cpu = time.process_time() - tm.t0_cpu
            sim_dt = tm.running_sim_s
            running = self._run_state == RUN_RUNNING
            rtf = sim_dt / tm.running_wall_s if running and tm.running_wall_s > 0 else 0.0
            lat = tm.lateness_s
            p50, p99 = _percentile(lat, 50), _percentile(lat, 99)
            lmax = max(lat) if lat else 0.0
            subs = tm.substeps
            values = {
                'run_state': RUN_NAMES[self._run_state],
                'sim_time_s': f'{self._core.vehicle.t_s:.3f}',
                'phase': self._core.vehicle.snapshot().phase.name,
                'real_time_factor': f'{rtf:.4f}',
                'lateness_p50_ms': f'{p50 * 1e3:.3f}',
                'lateness_p99_ms': f'{p99 * 1e3:.3f}',
                'lateness_max_ms': f'{lmax * 1e3:.3f}',
                # over every output since the last START (not one window): the p99 of a run
                'lateness_p99_run_ms': f'{self._run_hist.percentile(99) * 1e3:.1f}',
                'lateness_over_5ms_run': str(self._run_hist.count_over(0.005)),
                'outputs_run': str(self._run_hist.n),
                'wake_late_p99_ms': f'{_percentile(tm.wake_s, 99) * 1e3:.3f}',
                'work_p50_ms': f'{_percentile(tm.work_s, 50) * 1e3:.3f}',
                'work_p99_ms': f'{_percentile(tm.work_s, 99) * 1e3:.3f}',
                'outputs': str(len(subs)),
                'outputs_total': str(getattr(self, '_outputs_total', 0)),
                'substeps_mean': f'{sum(subs) / max(len(subs), 1):.2f}',
                'substeps_max': str(max(subs) if subs else 0),
                'steps_total': str(self._core.steps),
                'dropped_steps_total': str(self._dropped),
                'skipped_outputs_total': str(self._skipped_outputs),
                'cpu_percent': f'{100.0 * cpu / wall:.1f}',
                'wall_minus_sim_s':   # CLOCK_MONOTONIC of the current running segment
                    f'{self._anchor_wall - self._anchor_steps * self._core.dt_s:.6f}',
                'driver_input_received': str(self._inputs.received),
                'driver_input_rejected': str(self._inputs.rejected),
                'driver_input_clamped': str(self._inputs.clamped),
                'driver_input_last_problem': self._inputs.last_problem,
                'step_s': f'{self._core.dt_s:g}',
                'output_rate_hz': f'{self._out_rate:g}',
                'realtime': str(self._realtime).lower(),
            }
            self._timing = _Timing(now, time.process_time(), 0.0, [], [])
        warn = []
        if running and self._realtime and abs(rtf - 1.0) > 0.01:
            warn.append(f'real-time factor {rtf:.3f}')
        if p99 > 0.005:
            warn.append(f'p99 lateness {p99 * 1e3:.1f} ms')
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN if warn else DiagnosticStatus.OK,
            name=self._diag_names['timing'], hardware_id='amphib_sim',
            message='; '.join(warn) if warn else f'{values["run_state"]}, timing ok',
            values=[KeyValue(key=k, value=v) for k, v in values.items()])
        arr = DiagnosticArray(status=[status, self._vehicle_status()])
        arr.header.stamp = convert.stamp(self._core.vehicle.t_s)
        try:
            self._diag_pub.publish(arr)
        except RuntimeError:                 # rclpy's RCLError once the context shut down
            if self.context.ok():
                raise

    def _vehicle_status(self) -> DiagnosticStatus:
        """Status '<node>: vehicle' ('sim: vehicle'): engine overspeed over this diagnostics
        window."""
        with self._lock:
            win = self._core.feeds.take_engine_window()
            frac = self._core.feeds.params.overspeed_warn_frac
            governed = self._core.params.driveline.engine_max_speed_rps
            out_s = 1.0 / self._out_rate
        over = win.overspeed_samples > 0
        rpm = 30.0 / math.pi
        values = {
            'engine_speed_peak_rpm': f'{win.peak_rps * rpm:.0f}',
            'engine_speed_peak_ratio': f'{win.peak_ratio:.3f}',
            'engine_governed_rpm': f'{governed * rpm:.0f}',
            'overspeed_warn_frac': f'{frac:g}',
            'overspeed_s': f'{win.overspeed_samples * out_s:.2f}',
        }
        return DiagnosticStatus(
            level=DiagnosticStatus.WARN if over else DiagnosticStatus.OK,
            name=self._diag_names['vehicle'], hardware_id='amphib_sim',
            message=(f'engine overspeed: {win.peak_rps * rpm:.0f} rpm = '
                     f'{100 * win.peak_ratio:.0f} % of governed (limit {100 * frac:.0f} %)'
                     if over else 'engine speed ok'),
            values=[KeyValue(key=k, value=v) for k, v in values.items()])

    # ------------------------------------------------------------- driver input
    def _on_driver(self, msg: DriverInput) -> None:
        with self._lock:
            res = self._inputs.check(msg.throttle, msg.brake, msg.steering,
                                     msg.propulsion_mode, msg.gear)
            if res is not None:
                th, br, st, mode, gear = res
                self._core.command = DriverCommand(throttle=th, brake=br, steering=st,
                                                   mode=mode, gear=gear)
                return
            problem = self._inputs.last_problem
        self.get_logger().warning(f'driver/input {problem}',
                                  throttle_duration_sec=2.0)

    # ------------------------------------------------------------- commands
    def _on_command(self, req: SimCommand.Request,
                    res: SimCommand.Response) -> SimCommand.Response:
        with self._lock:
            ok, reason = self._command(req.command, req.scenario_yaml)
            res.success = ok
            res.reason = reason
            res.run_state = self._run_state
        if ok:
            self.get_logger().info(reason)
        else:
            self.get_logger().warning(reason)
        return res

    def _command(self, cmd: int, text: str) -> tuple[bool, str]:
        state = RUN_NAMES[self._run_state]
        if cmd == SimCommand.Request.START:
            if self._run_state != RUN_IDLE:
                return False, f'start refused: sim is {state}, not IDLE (RESUME or RESET)'
            self._run_state = RUN_RUNNING
            self._set_anchor()
            self._run_hist = _LatenessHistogram()    # the run's lateness starts afresh
            return True, 'started: RUNNING'
        if cmd == SimCommand.Request.PAUSE:
            if self._run_state != RUN_RUNNING:
                return False, f'pause refused: sim is {state}, not RUNNING'
            self._run_state = RUN_PAUSED
            return True, f'paused at t = {self._core.vehicle.t_s:.3f} s'
        if cmd == SimCommand.Request.RESUME:
            if self._run_state != RUN_PAUSED:
                return False, f'resume refused: sim is {state}, not PAUSED'
            self._run_state = RUN_RUNNING
            self._set_anchor()
            return True, 'resumed: RUNNING'
        if cmd == SimCommand.Request.RESET:
            self._core.reset()
            self._run_state = RUN_IDLE
            return True, 'reset: IDLE at the initial conditions'
        if cmd == SimCommand.Request.EXIT:
            self._exit_requested = True
            self._run_state = RUN_IDLE
            # time for the reply to reach the client before the process ends (the console
            # also takes the sim leaving the graph as done); wall time: under use_sim_time a
            # timer on the node's clock waited for a /clock that stands still while IDLE
            self.create_timer(EXIT_DELAY_S, self._exit_now, clock=steady_clock())
            return True, 'exiting'
        if cmd == SimCommand.Request.LOAD_SCENARIO:
            # validate first, so a bad scenario is reported as such in any state
            if not text.strip():
                return False, 'load_scenario refused: scenario_yaml is empty'
            try:
                scen = parse_scenario(text)
            except (ScenarioError, OSError) as err:
                return False, f'load_scenario refused: {err}'
            if self._run_state == RUN_RUNNING:
                return False, (f'load_scenario refused: scenario {scen.name!r} is valid, but '
                               'the sim is RUNNING, not IDLE or PAUSED (PAUSE or RESET first)')
            changed = self._sync_ros_params(scen.params, scen.initial)
            self._scenario = scen
            self._core.reset(scen.params, scen.initial)
            self._run_state = RUN_IDLE
            return True, (f'loaded scenario {scen.name!r} ({changed} parameters changed); '
                          'reset: IDLE at its initial conditions')
        return False, f'unknown command {cmd} (START 0, PAUSE 1, RESUME 2, RESET 3, EXIT 4, ' \
                      'LOAD_SCENARIO 5)'

    def _exit_now(self) -> None:
        # shut the context: the spin loop ends and main returns, exit status 0 (a SystemExit
        # raised here was logged as "[FATAL] Exception in 'timers' callback")
        self.get_logger().info('exiting (EXIT command)')
        rclpy.try_shutdown(context=self.context)

    def _check_clock(self) -> None:
        """One WARN when another node publishes ``/clock`` too (a second sim, a replay)."""
        self._clock_checks += 1
        me = (self.get_namespace(), self.get_name())
        infos = self.get_publishers_info_by_topic('/clock')
        others = sorted({f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in infos
                         if (i.node_namespace, i.node_name) != me})
        if sum((i.node_namespace, i.node_name) == me for i in infos) > 1:   # one is ours
            others.insert(0, f'another {self.get_fully_qualified_name()}')
        if others:
            self.clock_warning = (
                f'/clock is also published by {", ".join(others)}: /clock is absolute, so '
                'nodes with use_sim_time:=true get two clocks; run one sim per ROS domain '
                '(ROS_DOMAIN_ID) or remap /clock (-r /clock:=...)')
            self.get_logger().warning(self.clock_warning)
        if others or self._clock_checks >= CLOCK_CHECKS:
            self._clock_timer.cancel()

    # ------------------------------------------------------------- parameters
    def _sync_ros_params(self, params: SimParams, initial: InitialConditions) -> int:
        """Make the ROS parameters show ``params`` and the start ``initial`` (bypassing the
        change policy)."""
        current = {p: self.get_parameter(p).value for p in [*self._specs, *self._initial_specs]}
        new = {**flatten(params), **_initial_values(initial)}
        changes = [Parameter(k, value=v) for k, v in new.items() if current.get(k) != v]
        if changes:
            self._syncing = True
            try:
                self.set_parameters(changes)
            finally:
                self._syncing = False
        return len(changes)

    def _split(self, params: list[Parameter]
               ) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any], list]:
        """(SimParams changes by ``group.field``, feeds.* and initial.* by field, others)."""
        sim, feeds, start, other = {}, {}, {}, []
        for p in params:
            if p.name in self._specs:
                sim[p.name] = p.value
            elif p.name.startswith('feeds.'):
                feeds[p.name[len('feeds.'):]] = p.value
            elif p.name in self._initial_specs:
                start[p.name[len('initial.'):]] = p.value
            else:
                other.append(p)
        return sim, feeds, start, other

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        """Validate the whole set (atomic); a needs-reset change is refused unless IDLE.

        rclpy drops the reason of a *successful* result, so "needs a reset" is said by
        refusing the change while RUNNING/PAUSED (the shown parameter then never differs
        from what the vehicle uses). That refusal comes first: a RESET is what the user must
        do before anything else about the set matters (``initial.roll_rad`` while RUNNING
        on land said "a start on land has no free heel", not that it needs a reset).
        """
        if getattr(self, '_syncing', False):
            return SetParametersResult(successful=True)
        sim, feeds, start, _ = self._split(params)
        reset_needed = sorted([k for k in sim if self._specs[k].needs_reset]
                              + [f'initial.{k}' for k in start])
        with self._lock:
            state = self._run_state
            if reset_needed and state != RUN_IDLE:
                return SetParametersResult(successful=False, reason=(
                    f'{", ".join(reset_needed)}: needs a reset; the sim is '
                    f'{RUN_NAMES[state]}: send RESET, then set it while IDLE'))
            try:
                new = updated(self._core.params, sim)
                # the start as a whole, on the new parameters: afloat and x_m in one set are
                # valid together; the next RESET must still find deep water
                _checked_initial(new, self._core.initial, start)
                replace(self._core.feeds.params, **feeds)
            except (ParamError, ValueError, TypeError) as err:
                return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _post_set(self, params: list[Parameter]) -> None:
        if getattr(self, '_syncing', False):
            return
        sim, feeds, start, other = self._split(params)
        derived = False
        with self._lock:
            if feeds:
                self._core.feeds.params = replace(self._core.feeds.params, **feeds)
            if sim or start:
                new = updated(self._core.params, sim)
                initial = replace(self._core.initial, **start)
                dt_changed = new.solver.dt_s != self._core.dt_s
                if self._run_state == RUN_IDLE:
                    self._core.reset(new, initial)
                else:     # a new start is refused unless IDLE; the next RESET uses it
                    self._core.apply_live(new)
                    self._core.initial = initial
                if dt_changed:   # the step count to wall-time mapping starts afresh
                    self._steps_per_output = max(
                        int(round(1.0 / (self._out_rate * self._core.dt_s))), 1)
                    self._set_anchor()
                derived = any(k.endswith('soil.name') for k in sim)
            for p in other:
                if p.name == 'realtime':
                    self._realtime = bool(p.value)
                    self._set_anchor()
                elif p.name == 'max_catchup_steps':
                    self._max_catchup = int(p.value)
                elif p.name == 'use_scenario_driver':
                    self._use_scenario_driver = bool(p.value)
        if derived:
            # a soil name loads that soil's whole entry: show its k_c, k_phi, ... as well
            self._sync_ros_params(self._core.params, self._core.initial)

    def stop(self) -> None:
        self._clock_timer.cancel()
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)


USAGE = """usage: sim [--ros-args -p NAME:=VALUE ... --params-file P.yaml]
       sim --batch SCENARIO.yaml [--duration S] --record OUT.mcap [--rate HZ] [--feeds-rate HZ]
                   [--imu-seed N] [--no-imu-noise]

Live: the amphibious vehicle paced to the wall clock; starts IDLE, commanded through the
sim/command service (START, PAUSE, RESUME, RESET, EXIT, LOAD_SCENARIO); publishes /clock,
vehicle/odom, imu/data, vehicle/state, visual/pose (100 Hz), sound/cue, cockpit/instruments
(20 Hz), /diagnostics (1 Hz); reads driver/input. Every vehicle/terrain/ramp/wave setting is
a ROS parameter (group.field), the start too (initial.x_m, initial.afloat, initial.roll_rad,
...). Batch: the same dynamics as fast as possible into an MCAP.
See docs/graph.md and docs/interfaces.md."""


def main(args: list[str] | None = None) -> None:
    argv = sys.argv[1:] if args is None else list(args)
    own = own_args(NODE_NAME, [NODE_NAME, *argv])[1:]    # outside --ros-args ... [--]
    if any(a == '--batch' or a.startswith('--batch=') for a in own):
        sys.exit(batch_main(own))
    if '-h' in own or '--help' in own:
        print_help(USAGE)
        sys.exit(0)
    refuse_own_args(NODE_NAME, own, SIM_OPTIONS,
                    'the live sim takes only ROS arguments, after --ros-args (see sim --help)')
    sigint_without_keyboard_interrupt()
    init_or_exit(NODE_NAME, args)
    try:
        node = SimNode()
    except StartupError as err:
        print(str(err), file=sys.stderr)
        rclpy.try_shutdown()
        sys.exit(1)
    # Everything built at start-up (rclpy, numpy, the vehicle) goes to the permanent GC
    # generation, so that full collections stay short on the 10 ms output grid (measured: p99
    # work per tick 23-27 ms -> 4-15 ms, docs/graph.md).
    gc.freeze()
    if node.rt_priority > 0 and node.realtime:
        # the executor and DDS threads too: a GIL held by a preempted normal thread would
        # otherwise stall the real-time pacer (priority inversion through the GIL)
        set_realtime_priority(node.rt_priority, node.get_logger(), all_threads=True)
    try:
        spin_until_shutdown(node, make_executor(node.executor_kind))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.stop()
        node.destroy_node()
        rclpy.try_shutdown()
