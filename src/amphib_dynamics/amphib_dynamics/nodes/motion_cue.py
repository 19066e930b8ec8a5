"""``motion_cue`` node: classical washout from ``imu/data`` to ``motion/cue`` (thin adapter).

Subscribes ``imu/data`` (sensor_msgs/Imu: ``linear_acceleration`` = specific force, body,
REP-103; ``angular_velocity``) and publishes ``motion/cue`` (amphib_msgs/MotionCue) at
``rate_hz``. The washout itself is :class:`amphib_dynamics.cueing.MotionCueing`.

Timing (:class:`amphib_dynamics.cue_clock.CueClock`): a fresh IMU sample is processed as it
arrives (washout stepped, published at once), so the command lags the vehicle only by
transport and processing, not by a timer's phase. Steps follow the *sample* time, counted
from the accumulated stamps: one step per output period of IMU stamps (samples that arrive
bunched are each stepped; a faster IMU is decimated to one command per period; a sample
``n`` periods on is stepped ``n`` times, at most ``cue_clock.MAX_STEPS``), and while the
stamps stand still (sim IDLE/PAUSED) one per output period of arrival time. A sample stamped
behind the platform's time (out of order) only updates the input; a jump back by more than 1
s or to near zero (sim reset) restarts the time base. A timer at ``rate_hz`` holds when no
sample was *received* for 1.5 periods (or none yet): then it steps on every tick (holding
the last input, then, after ``stale_timeout_s``, driving the platform to neutral).
Staleness is judged by *receive* time on the steady clock, and the timer runs on the steady
clock too (:func:`~amphib_dynamics.nodes.rt.steady_clock`): with ``use_sim_time`` the node's
clock follows ``/clock``, which stops with the sim, and a timer on it went silent just when
the platform had to go to neutral. ``header.stamp`` of a command is
the stamp of the IMU sample it renders, so latency can be measured end to end from stamps;
a timer step (hold or stale) is stamped one output period after the previous step, so the
topic keeps one time base (the sample's: simulation time). Only before the first sample is
this node's clock used.

Parameters: one per :class:`~amphib_dynamics.cueing.CueingParams` field (description with
unit and source; range enforced by constructing the dataclass in the on-set callback, which
also refuses ``tracker_omega_rps / rate_hz > 0.5`` and limits the platform could not stop
inside from its current state; the post-set callback swaps the filter in, continuing from
the current platform pose), plus ``rate_hz`` (read-only). An integer given for a double
(array) is taken as that double (:class:`~amphib_dynamics.nodes.rt.TypedNode`).
"""

from __future__ import annotations

from dataclasses import fields, replace
import gc
import sys
import time
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu

from amphib_dynamics.cue_clock import CueClock
from amphib_dynamics.cueing import CueingParams, CueOutput, MotionCueing
from amphib_dynamics.nodes.convert import PLATFORM_BASE_FRAME
from amphib_dynamics.nodes.rt import (
    TypedNode,
    declare_executor,
    declare_rt_priority,
    init_or_exit,
    make_executor,
    own_args,
    print_help,
    refuse_own_args,
    set_realtime_priority,
    sigint_without_keyboard_interrupt,
    spin_until_shutdown,
    steady_clock,
    warn_undeclared_overrides,
)
from amphib_msgs.msg import MotionCue

NODE_NAME = 'motion_cue'


def cueing_descriptors() -> dict[str, tuple[Any, ParameterDescriptor]]:
    """ROS parameter (default, descriptor) for every CueingParams field."""
    out: dict[str, tuple[Any, ParameterDescriptor]] = {}
    defaults = CueingParams()
    for f in fields(CueingParams):
        meta = f.metadata
        lo, hi = meta['range']
        value = getattr(defaults, f.name)
        desc = (f'{meta["description"]} [{meta["unit"]}], range [{lo}, {hi}]'
                f'{" per element" if isinstance(value, tuple) else ""}; '
                f'source: {meta["source"]}')
        if isinstance(value, tuple):
            d = ParameterDescriptor(name=f.name, type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                    description=desc)
            out[f.name] = ([float(x) for x in value], d)
        else:
            d = ParameterDescriptor(
                name=f.name, type=ParameterType.PARAMETER_DOUBLE, description=desc,
                floating_point_range=[FloatingPointRange(from_value=float(lo),
                                                         to_value=float(hi), step=0.0)])
            out[f.name] = (float(value), d)
    return out


def _v3(vec: Any, xyz: tuple[float, float, float]) -> None:
    vec.x, vec.y, vec.z = xyz


def fill_cue(msg: MotionCue, out: CueOutput) -> MotionCue:
    """Copy a :class:`CueOutput` into a MotionCue message (header left to the caller)."""
    _v3(msg.pose.position, out.position_m)
    q = msg.pose.orientation
    q.x, q.y, q.z, q.w = out.quat_xyzw
    _v3(msg.velocity.linear, out.velocity_mps)
    _v3(msg.velocity.angular, out.rpy_rate_rps)
    _v3(msg.acceleration, out.acceleration_mps2)
    _v3(msg.specific_force_in, out.specific_force_in)
    _v3(msg.angular_rate_in, out.angular_rate_in)
    _v3(msg.specific_force_cued, out.specific_force_cued)
    msg.stale = out.stale
    msg.limited = out.limited
    msg.workspace_usage = out.workspace_usage
    return msg


class StartupError(Exception):
    """Invalid start-up configuration (one line)."""


class MotionCueNode(TypedNode):
    """Washout from the vehicle IMU to the motion platform command."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        try:
            self._init()
        except ParameterException as err:     # out of range / wrong type at start-up
            raise StartupError(f'{NODE_NAME}: ' + ' '.join(str(err).split())) from None

    def _init(self) -> None:
        self.declare_parameter('rate_hz', 100.0, ParameterDescriptor(
            description='output rate [Hz] (read-only; the filters are discretised for it); '
                        'range [10, 1000], and tracker_omega_rps / rate_hz <= 0.5; '
                        'default 100 Hz = the sim\'s output rate',
            read_only=True,
            floating_point_range=[FloatingPointRange(from_value=10.0, to_value=1000.0)]))
        self._rate_hz = float(self.get_parameter('rate_hz').value)
        self.rt_priority = declare_rt_priority(self)
        try:
            self.executor_kind = declare_executor(self)
        except ValueError as err:
            raise StartupError(f'{NODE_NAME}: {err}') from None
        values: dict[str, Any] = {}
        for name, (default, desc) in cueing_descriptors().items():
            values[name] = self.declare_parameter(name, default, desc).value
        try:
            self._params = CueingParams.from_flat(values)
        except ValueError as err:
            raise StartupError(f'{NODE_NAME}: {err}') from None
        self._dt = 1.0 / self._rate_hz
        try:
            self._mc = MotionCueing(self._params, self._dt)   # cross-checks rate_hz
        except ValueError as err:
            raise StartupError(f'{NODE_NAME}: {err}') from None
        self._cue_clock = CueClock(self._dt)
        self._was_stale = True
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._post_set)
        self._pub = self.create_publisher(MotionCue, 'motion/cue', 10)
        self._sub = self.create_subscription(Imu, 'imu/data', self._on_imu, 10)
        # the hold/stale watchdog: wall time, also under use_sim_time (the sim may be dead)
        self._timer = self.create_timer(self._dt, self._on_timer, clock=steady_clock())
        warn_undeclared_overrides(self)
        self.get_logger().info(f'washout at {self._rate_hz:g} Hz, stale after '
                               f'{self._params.stale_timeout_s:g} s')

    # ------------------------------------------------------------ parameters (style 3.5)
    def _changes(self, params: list[Parameter]) -> dict[str, Any]:
        return {p.name: (tuple(float(x) for x in p.value)
                         if isinstance(p.value, (list, tuple)) or hasattr(p.value, 'tolist')
                         else p.value) for p in params if p.name != 'rate_hz'}

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        try:
            new = replace(self._params, **self._changes(params))
            MotionCueing.check_rate(new, self._dt)
        except (TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        reason = self._mc.workspace_violation(new)   # would the pose have to jump?
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _post_set(self, params: list[Parameter]) -> None:
        changes = self._changes(params)
        if not changes:
            return
        self._params = replace(self._params, **changes)
        new = MotionCueing(self._params, self._dt)
        new.transfer_state_from(self._mc)
        self._mc = new

    # ------------------------------------------------------------ callbacks
    def _on_imu(self, msg: Imu) -> None:
        now = time.monotonic()
        a, w = msg.linear_acceleration, msg.angular_velocity
        if not self._mc.feed(now, (a.x, a.y, a.z), (w.x, w.y, w.z)):
            self.get_logger().warning(
                f'non-finite IMU sample ignored ({self._mc.rejected_inputs} so far)',
                throttle_duration_sec=5.0)
            return
        st = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        steps, stamp_ns = self._cue_clock.on_sample(st, now)   # values fed in any case
        if steps:
            self._step(now, steps, stamp_ns)

    def _on_timer(self) -> None:
        now = time.monotonic()
        steps, stamp_ns = self._cue_clock.on_tick(now)   # no sample for 1.5 periods: hold/stale
        if steps:
            self._step(now, steps, stamp_ns)

    def _step(self, now: float, steps: int, stamp_ns: int | None) -> None:
        for _ in range(steps):
            out = self._mc.step(now)
        msg = fill_cue(MotionCue(), out)
        if stamp_ns is not None:                # the sample's time base (simulation time)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        else:                                   # before the first sample
            msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = PLATFORM_BASE_FRAME
        try:
            self._pub.publish(msg)
        except RuntimeError:                 # rclpy's RCLError once the context shut down
            if self.context.ok():
                raise
            return                           # SIGINT/SIGTERM under this callback: the end
        if out.stale != self._was_stale:
            self._was_stale = out.stale
            if out.stale:
                self.get_logger().warning(f'imu/data stale (> '
                                          f'{self._params.stale_timeout_s:g} s): platform to '
                                          'neutral')
            else:
                self.get_logger().info('imu/data fresh: washout engaged')


USAGE = """usage: motion_cue [--ros-args -p NAME:=VALUE ... --params-file P.yaml]

Classical washout for a 6-DOF motion platform: subscribes imu/data (sensor_msgs/Imu,
specific force and angular rates), publishes motion/cue (amphib_msgs/MotionCue) at rate_hz
inside the platform workspace (parameters position_limit_m, angle_limit_rad, ...); stale
input drives the platform to neutral. See docs/graph.md."""


def main(args: list[str] | None = None) -> None:
    argv = sys.argv[1:] if args is None else list(args)
    own = own_args(NODE_NAME, [NODE_NAME, *argv])[1:]    # outside --ros-args ... [--]
    if '-h' in own or '--help' in own:
        print_help(USAGE)
        sys.exit(0)
    refuse_own_args(NODE_NAME, own, ('--help', '--ros-args'),
                    'motion_cue takes only ROS arguments, after --ros-args '
                    '(see motion_cue --help)')
    sigint_without_keyboard_interrupt()
    init_or_exit(NODE_NAME, args)
    try:
        node = MotionCueNode()
    except StartupError as err:
        print(str(err), file=sys.stderr)
        rclpy.try_shutdown()
        sys.exit(1)
    gc.freeze()   # as in sim: start-up objects out of the collector's full passes
    if node.rt_priority > 0:
        set_realtime_priority(node.rt_priority, node.get_logger(), all_threads=True)
    try:
        spin_until_shutdown(node, make_executor(node.executor_kind))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
