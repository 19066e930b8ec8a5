"""In-process tests of the ``sim`` node: command state machine, parameters, driver input."""

from __future__ import annotations

from collections.abc import Callable, Iterator
import math
from pathlib import Path
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
import pytest
import rclpy
from rclpy.context import Context
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from amphib_dynamics.nodes import motion_cue
from amphib_dynamics.nodes.motion_cue import MotionCueNode
from amphib_dynamics.nodes.sim import RUN_IDLE, RUN_PAUSED, RUN_RUNNING, SimNode, StartupError
from amphib_dynamics.scenario import default_scenario_path, load_scenario_file
from amphib_msgs.msg import DriverInput, VehicleState
from amphib_msgs.srv import SimCommand

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'ramp_entry.yaml'
Req = SimCommand.Request


def wait_for(pred: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(0.01)
    pytest.fail(f'timed out after {timeout_s} s waiting for {what}')


class Rig:
    """A SimNode and a client node spun by a background executor in a private context."""

    def __init__(self, overrides: list[Parameter] | None = None,
                 domain_id: int | None = None, namespace: str | None = None,
                 watch_clock: bool = False):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.sim = SimNode(context=self.context, parameter_overrides=overrides or [],
                           namespace=namespace)
        self.client_node = Node('sim_test_client', context=self.context, namespace=namespace)
        self.cli = self.client_node.create_client(SimCommand, 'sim/command')
        self.driver = self.client_node.create_publisher(DriverInput, 'driver/input', 10)
        self.diags: list[DiagnosticArray] = []
        self.client_node.create_subscription(DiagnosticArray, '/diagnostics',
                                             self.diags.append, 10)
        self.clock_ns: list[int] = []          # /clock stamps (watch_clock)
        self.states: list[VehicleState] = []   # vehicle/state (watch_clock)
        if watch_clock:      # subscribed before the executor spins (it is not thread-safe)
            def on_clock(m: Clock) -> None:
                self.clock_ns.append(m.clock.sec * 10**9 + m.clock.nanosec)
            self.client_node.create_subscription(Clock, '/clock', on_clock, 100)
            self.client_node.create_subscription(VehicleState, 'vehicle/state',
                                                 self.states.append, 100)
        self.executor = MultiThreadedExecutor(num_threads=2, context=self.context)
        self.executor.add_node(self.sim)
        self.executor.add_node(self.client_node)
        self._spinning = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()
        assert self.cli.wait_for_service(timeout_sec=10.0), 'sim/command not available'

    def _spin(self) -> None:
        # spin_once in a loop that close() ends before the executor's shutdown (rclpy 7.1.5's
        # shutdown destroys its guard condition without waiting for the spin thread or the
        # callbacks in flight: "cannot use Destroyable" at teardown)
        while self._spinning and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def command(self, cmd: int, yaml_text: str = '') -> SimCommand.Response:
        res = self.cli.call(Req(command=cmd, scenario_yaml=yaml_text), timeout_sec=10.0)
        assert res is not None, 'no response from sim/command'
        return res

    def close(self) -> None:
        self.sim.stop()
        self._spinning = False
        self.thread.join(timeout=2.0)
        self.executor._executor.shutdown(wait=True)    # the callbacks in flight too
        self.executor.shutdown(timeout_sec=2.0)
        self.sim.destroy_node()
        self.client_node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig([Parameter('scenario', value=str(CONFIG)),
             Parameter('use_scenario_driver', value=True)])
    yield r
    r.close()


def test_command_state_machine_refuses_with_reasons_and_time_only_runs_when_running(
        rig: Rig) -> None:
    res = rig.command(Req.RESUME)
    assert not res.success and res.reason == 'resume refused: sim is IDLE, not PAUSED'
    assert res.run_state == RUN_IDLE
    assert not rig.command(Req.PAUSE).success
    t_idle = rig.sim._core.vehicle.t_s
    assert t_idle == 0.0
    res = rig.command(Req.START)
    assert res.success and res.run_state == RUN_RUNNING
    res = rig.command(Req.START)
    assert not res.success and 'RUNNING' in res.reason and res.run_state == RUN_RUNNING
    wait_for(lambda: rig.sim._core.vehicle.t_s > 0.3, 5.0, 'sim time to advance')
    res = rig.command(Req.LOAD_SCENARIO, CONFIG.read_text())
    assert not res.success and 'RUNNING' in res.reason and 'is valid' in res.reason
    res = rig.command(Req.LOAD_SCENARIO, 'name: x\nbogus_key: 3\n')
    assert not res.success and 'bogus_key' in res.reason and res.run_state == RUN_RUNNING
    res = rig.command(Req.PAUSE)
    assert res.success and res.run_state == RUN_PAUSED
    t_paused = rig.sim._core.vehicle.t_s
    time.sleep(0.2)    # time must NOT advance while paused (checking a negative needs a wait)
    assert rig.sim._core.vehicle.t_s == t_paused
    res = rig.command(Req.LOAD_SCENARIO, 'name: x\nbogus_key: 3\n')
    assert not res.success and 'bogus_key' in res.reason and res.run_state == RUN_PAUSED
    res = rig.command(Req.RESUME)
    assert res.success and res.run_state == RUN_RUNNING
    wait_for(lambda: rig.sim._core.vehicle.t_s > t_paused + 0.1, 5.0, 'time after resume')
    res = rig.command(Req.RESET)
    assert res.success and res.run_state == RUN_IDLE
    assert rig.sim._core.vehicle.t_s == 0.0
    assert rig.command(99).success is False


def test_load_scenario_applies_parameters_and_shows_them_as_ros_parameters(rig: Rig) -> None:
    text = CONFIG.read_text().replace('slope_rad: 0.2618', 'slope_rad: 0.3')
    assert 'slope_rad: 0.3,' in text
    res = rig.command(Req.LOAD_SCENARIO, text)
    assert res.success, res.reason
    assert rig.sim.get_parameter('ramp.slope_rad').value == pytest.approx(0.3)
    assert rig.sim._core.params.ramp.slope_rad == pytest.approx(0.3)


def test_afloat_start_runs_afloat_and_a_change_that_would_ground_it_is_refused(
        rig: Rig) -> None:
    # A scenario that starts afloat (x_m = 100 m, heeled): the run's phases start AFLOAT
    # (they said LAND > AFLOAT), and while IDLE a ramp change that would put the bank under
    # the hull at the start is refused with the reason; before, it was accepted and the
    # RESET it triggers raised inside the parameter callback.
    text = CONFIG.read_text().replace(
        'initial: {x_m: 0.0, y_m: 0.0, yaw_rad: 0.0, speed_mps: 0.0}',
        'initial: {x_m: 100.0, afloat: true, roll_rad: 0.05}')
    assert 'afloat: true' in text
    res = rig.command(Req.LOAD_SCENARIO, text)
    assert res.success, res.reason
    assert rig.sim._core.vehicle.phase.name == 'AFLOAT'
    assert rig.sim._core.phases_reached == ['AFLOAT']
    crest = rig.sim.get_parameter('ramp.crest_x_m').value
    res = rig.sim.set_parameters([Parameter('ramp.crest_x_m', value=crest + 60.0)])[0]
    assert not res.successful
    assert 'x_m = 100 m' in res.reason and 'valid range >=' in res.reason, res.reason
    assert rig.sim.get_parameter('ramp.crest_x_m').value == crest
    assert rig.sim._core.vehicle.phase.name == 'AFLOAT'
    assert rig.sim._core.vehicle.snapshot().position_m[0] == pytest.approx(100.0)


INITIAL = ('initial.x_m', 'initial.y_m', 'initial.yaw_rad', 'initial.speed_mps',
           'initial.afloat', 'initial.roll_rad')


def _initial_params(sim: SimNode) -> dict[str, object]:
    return {n: sim.get_parameter(n).value for n in INITIAL}


def _reason(call: Callable[[], object]) -> str:
    """The one-line ValueError of a vehicle API call (what the sim must pass on)."""
    with pytest.raises(ValueError) as err:
        call()
    return str(err.value)


def test_initial_parameters_are_described_with_the_range_initial_conditions_accepts(
        rig: Rig) -> None:
    """Each number's FloatingPointRange ends where InitialConditions stops accepting it
    (the next float beyond each end refused by it and by the sim), not read-only, unit in
    the description."""
    from amphib_dynamics.vehicle import InitialConditions  # noqa: PLC0415
    units = {'x_m': '[m]', 'y_m': '[m]', 'yaw_rad': '[rad]', 'speed_mps': '[m/s]',
             'roll_rad': '[rad]'}
    for name in INITIAL:
        d = rig.sim.describe_parameter(name)
        assert not d.read_only
        field = name.split('.', 1)[1]
        if field == 'afloat':
            assert d.type == Parameter.Type.BOOL.value and not d.floating_point_range
            continue
        assert units[field] in d.description, d.description
        (rng,) = d.floating_point_range
        for end, out in ((rng.from_value, -math.inf), (rng.to_value, math.inf)):
            InitialConditions(**{field: end, 'afloat': True})
            beyond = math.nextafter(end, out)
            with pytest.raises(ValueError):
                InitialConditions(**{field: beyond, 'afloat': True})
            assert not rig.sim.set_parameters([Parameter(name, value=beyond)])[0].successful


def test_initial_conditions_set_while_idle_start_the_vehicle_afloat_heeled_at_once(
        rig: Rig) -> None:
    """initial.afloat and initial.x_m together in one atomic set (each alone is refused:
    afloat at x_m = 0 touches the bank); IDLE: the vehicle is at the new start at once,
    where a vehicle built from the same InitialConditions starts, and RESET keeps it."""
    from amphib_dynamics.vehicle import AmphibVehicle, InitialConditions  # noqa: PLC0415
    assert not rig.sim.set_parameters([Parameter('initial.afloat', value=True)])[0].successful
    res = rig.sim.set_parameters_atomically([
        Parameter('initial.afloat', value=True), Parameter('initial.x_m', value=100),
        Parameter('initial.roll_rad', value=0.087)])
    assert res.successful, res.reason
    want = AmphibVehicle(rig.sim._core.params, InitialConditions(
        x_m=100.0, afloat=True, roll_rad=0.087)).snapshot()
    for _ in range(2):          # at once, and again after a RESET
        snap = rig.sim._core.vehicle.snapshot()
        assert snap.phase.name == 'AFLOAT'
        assert snap.position_m == pytest.approx(want.position_m, abs=1e-12)
        assert snap.rpy_rad == pytest.approx(want.rpy_rad, abs=1e-12)
        assert snap.rpy_rad[0] == pytest.approx(0.087) and snap.position_m[0] == 100.0
        assert rig.command(Req.RESET).success
    assert _initial_params(rig.sim) == {**dict.fromkeys(INITIAL, 0.0), 'initial.afloat': True,
                                        'initial.x_m': 100.0, 'initial.roll_rad': 0.087}
    assert rig.sim.get_parameter('initial.x_m').type_ == Parameter.Type.DOUBLE


def test_initial_conditions_refused_while_running_or_paused_with_the_reset_reason(
        rig: Rig) -> None:
    before = _initial_params(rig.sim)
    assert rig.command(Req.START).success
    for state in ('RUNNING', 'PAUSED'):
        if state == 'PAUSED':
            assert rig.command(Req.PAUSE).success
        res = rig.sim.set_parameters_atomically([Parameter('initial.x_m', value=5.0),
                                                 Parameter('initial.yaw_rad', value=0.3)])
        assert not res.successful
        assert res.reason == (f'initial.x_m, initial.yaw_rad: needs a reset; the sim is '
                              f'{state}: send RESET, then set it while IDLE'), res.reason
        assert _initial_params(rig.sim) == before
        assert rig.sim._core.initial.x_m == 0.0
    assert rig.command(Req.RESET).success
    assert rig.sim.set_parameters([Parameter('initial.x_m', value=5.0)])[0].successful
    assert rig.sim._core.vehicle.snapshot().position_m[0] == pytest.approx(5.0)


def test_needs_a_reset_is_said_first_while_running_whatever_else_is_wrong(rig: Rig) -> None:
    """A heel set while RUNNING on land: the refusal says it needs a reset (what the user
    must do first), not the land-heel line it gets once IDLE; with a live change in the
    same set, none of it is applied (atomic)."""
    from amphib_dynamics.vehicle import InitialConditions  # noqa: PLC0415
    heel = _reason(lambda: InitialConditions(roll_rad=0.05))
    live = next(s for s in rig.sim._specs.values()
                if not s.needs_reset and s.type is float and s.lo is not None
                and s.hi is not None and s.lo < s.hi and s.default != s.hi)
    before = {**_initial_params(rig.sim), live.name: rig.sim.get_parameter(live.name).value,
              'vehicle.mass_kg': rig.sim.get_parameter('vehicle.mass_kg').value}
    assert rig.command(Req.START).success
    res = rig.sim.set_parameters_atomically([Parameter('initial.roll_rad', value=0.05)])
    assert not res.successful
    assert res.reason == ('initial.roll_rad: needs a reset; the sim is RUNNING: send RESET, '
                          'then set it while IDLE'), res.reason
    res = rig.sim.set_parameters_atomically([Parameter('vehicle.mass_kg', value=24000.0),
                                             Parameter('initial.roll_rad', value=0.05),
                                             Parameter(live.name, value=float(live.hi))])
    assert not res.successful and res.reason.startswith(
        'initial.roll_rad, vehicle.mass_kg: needs a reset; the sim is RUNNING'), res.reason
    after = {**_initial_params(rig.sim), live.name: rig.sim.get_parameter(live.name).value,
             'vehicle.mass_kg': rig.sim.get_parameter('vehicle.mass_kg').value}
    assert after == before
    assert rig.command(Req.RESET).success     # IDLE: the heel itself is what is wrong
    res = rig.sim.set_parameters_atomically([Parameter('initial.roll_rad', value=0.05)])
    assert not res.successful and res.reason == f'initial.{heel}', res.reason


def test_initial_combination_refused_with_its_reason_and_nothing_changed(rig: Rig) -> None:
    """A heel on land, an afloat start over the bank (on the parameters of the same set):
    refused with InitialConditions' / afloat_start_height's line; nothing of the set
    applied (ROS parameters, the sim's parameters, its start, the vehicle)."""
    from amphib_dynamics.params import updated  # noqa: PLC0415
    from amphib_dynamics.vehicle import InitialConditions, afloat_start_height  # noqa: PLC0415
    sim = rig.sim
    before, params, veh = _initial_params(sim), sim._core.params, sim._core.vehicle
    mass = sim.get_parameter('vehicle.mass_kg').value
    heel = _reason(lambda: InitialConditions(roll_rad=0.087))
    res = sim.set_parameters_atomically([Parameter('initial.roll_rad', value=0.087),
                                         Parameter('vehicle.mass_kg', value=mass + 1000.0)])
    assert not res.successful and res.reason == f'initial.{heel}', res.reason
    new = updated(params, {'vehicle.mass_kg': mass + 1000.0})
    start = InitialConditions(x_m=35.0, afloat=True)
    bank = _reason(lambda: afloat_start_height(new, start))
    res = sim.set_parameters_atomically([Parameter('initial.afloat', value=True),
                                         Parameter('initial.x_m', value=35.0),
                                         Parameter('vehicle.mass_kg', value=mass + 1000.0)])
    assert not res.successful and res.reason == f'initial.{bank}', res.reason
    assert res.reason.startswith('initial.x_m = 35 m: afloat the hull or tracks would touch')
    assert _initial_params(sim) == before
    assert sim.get_parameter('vehicle.mass_kg').value == mass
    assert sim._core.params is params and sim._core.vehicle is veh
    assert sim._core.initial == InitialConditions()
    assert sim._core.vehicle.snapshot().phase.name == 'LAND'


def test_load_scenario_shows_its_initial_conditions_as_the_initial_parameters(
        rig: Rig) -> None:
    assert rig.sim.set_parameters([Parameter('initial.x_m', value=5.0)])[0].successful
    text = CONFIG.read_text().replace(
        'initial: {x_m: 0.0, y_m: 0.0, yaw_rad: 0.0, speed_mps: 0.0}',
        'initial: {x_m: 100.0, y_m: 2.0, afloat: true, roll_rad: 0.05}')
    assert 'afloat: true' in text
    res = rig.command(Req.LOAD_SCENARIO, text)
    assert res.success and '(4 parameters changed)' in res.reason, res.reason
    assert _initial_params(rig.sim) == {**dict.fromkeys(INITIAL, 0.0), 'initial.x_m': 100.0,
                                        'initial.y_m': 2.0, 'initial.afloat': True,
                                        'initial.roll_rad': 0.05}
    assert rig.sim._core.vehicle.snapshot().phase.name == 'AFLOAT'
    res = rig.command(Req.LOAD_SCENARIO, CONFIG.read_text())
    assert res.success, res.reason
    assert _initial_params(rig.sim) == {**dict.fromkeys(INITIAL, 0.0), 'initial.afloat': False}


def test_initial_conditions_at_start_up_from_overrides_or_a_params_file_and_a_scenario_wins(
        tmp_path: Path) -> None:
    """-p / --params-file give the start (an integer x_m is the double it means); a bad
    combination stops start-up in one line; with ``scenario`` its ``initial:`` replaces
    them, as it replaces the other parameters."""
    pfile = tmp_path / 'p.yaml'
    pfile.write_text('sim:\n  ros__parameters:\n    initial:\n      x_m: 100\n'
                     '      afloat: true\n      roll_rad: 0.087\n')
    ctx = Context()
    rclpy.init(context=ctx, args=['--ros-args', '--params-file', str(pfile)])
    try:
        node = SimNode(context=ctx)
        try:
            assert node._core.initial.x_m == 100.0 and node._core.initial.afloat
            snap = node._core.vehicle.snapshot()
            assert snap.phase.name == 'AFLOAT' and snap.rpy_rad[0] == pytest.approx(0.087)
            assert node.get_parameter('initial.x_m').value == 100.0
        finally:
            node.stop()
            node.destroy_node()
        node = SimNode(context=ctx, parameter_overrides=[
            Parameter('scenario', value=str(CONFIG)), Parameter('initial.y_m', value=7.0)])
        try:     # the file's afloat start and the override both replaced by the scenario's
            assert node._core.initial == load_scenario_file(str(CONFIG)).initial
            assert _initial_params(node) == {**dict.fromkeys(INITIAL, 0.0),
                                             'initial.afloat': False}
        finally:
            node.stop()
            node.destroy_node()
        # x_m over the bank with the file's afloat: true (the file applies to every node)
        with pytest.raises(StartupError, match=r'^sim: initial\.x_m = 5 m: afloat the hull'):
            SimNode(context=ctx, parameter_overrides=[Parameter('initial.x_m', value=5.0)])
    finally:
        rclpy.try_shutdown(context=ctx)


def test_invalid_parameters_rejected_atomically_with_reason(rig: Rig) -> None:
    mass = rig.sim.get_parameter('vehicle.mass_kg').value
    res = rig.sim.set_parameters_atomically([
        Parameter('vehicle.cg_height_m', value=1.3),
        Parameter('vehicle.mass_kg', value=-5.0)])
    assert not res.successful
    assert 'mass_kg' in res.reason
    assert rig.sim.get_parameter('vehicle.mass_kg').value == mass
    assert rig.sim.get_parameter('vehicle.cg_height_m').value != 1.3
    # a cross-field check: the ramp must reach the water
    length = rig.sim.get_parameter('ramp.length_m').value
    res = rig.sim.set_parameters([Parameter('ramp.waterline_distance_m', value=length + 1.0)])[0]
    assert not res.successful and 'waterline_distance_m' in res.reason
    # a unit-less / unknown name is not declared at all: rclpy refuses it
    with pytest.raises(ParameterNotDeclaredException):
        rig.sim.set_parameters([Parameter('vehicle.mass', value=1.0)])


def test_parameter_needing_reset_refused_while_running_others_apply_live(rig: Rig) -> None:
    # IDLE: applied at once
    assert rig.sim.set_parameters([Parameter('vehicle.mass_kg', value=24000.0)])[0].successful
    assert rig.sim._core.params.vehicle.mass_kg == 24000.0
    assert rig.sim._core.vehicle.params.vehicle.mass_kg == 24000.0
    rig.command(Req.START)
    res = rig.sim.set_parameters([Parameter('vehicle.mass_kg', value=26000.0)])[0]
    assert not res.successful and 'needs a reset' in res.reason and 'RUNNING' in res.reason
    assert rig.sim.get_parameter('vehicle.mass_kg').value == 24000.0
    live = next(s for s in rig.sim._specs.values()
                if not s.needs_reset and s.type is float and s.lo is not None
                and s.hi is not None and s.lo < s.hi and s.default != s.hi)
    wait_for(lambda: rig.sim._core.vehicle.t_s > 0.1, 5.0, 'running')
    t_before = rig.sim._core.vehicle.t_s
    res = rig.sim.set_parameters([Parameter(live.name, value=float(live.hi))])[0]
    assert res.successful, res.reason
    group, field = live.name.split('.')
    assert getattr(getattr(rig.sim._core.vehicle.params, group), field) == live.hi
    assert rig.sim._core.vehicle.t_s >= t_before      # state kept: no reset
    assert rig.command(Req.RESET).success
    assert rig.sim.set_parameters([Parameter('vehicle.mass_kg', value=26000.0)])[0].successful


def test_soil_name_change_shows_the_whole_soil_entry_as_parameters(rig: Rig) -> None:
    """soil.name loads the SOILS entry; its k_c, k_phi, n, ... become the ROS parameters too."""
    from amphib_dynamics.params import SOILS  # noqa: PLC0415
    before = rig.sim.get_parameter('soil.k_phi').value
    other = next(n for n, s in SOILS.items() if s.k_phi != before)
    assert rig.sim.set_parameters([Parameter('soil.name', value=other)])[0].successful
    want = SOILS[other]
    assert rig.sim._core.params.soil == want
    for name in ('k_c', 'k_phi', 'n'):
        assert rig.sim.get_parameter(f'soil.{name}').value == getattr(want, name), name
    assert rig.sim.get_parameter('soil.name').value == other


def test_driver_input_sanitised_and_counted_never_propagated(rig: Rig) -> None:
    wait_for(lambda: rig.client_node.count_subscribers('driver/input') > 0, 5.0, 'discovery')
    good = DriverInput(throttle=0.4, brake=0.0, steering=0.1, propulsion_mode=0, gear=1)
    bad = [DriverInput(throttle=math.nan, gear=1), DriverInput(steering=math.inf, gear=1),
           DriverInput(brake=-math.inf, gear=1), DriverInput(propulsion_mode=9, gear=1)]
    clamp = DriverInput(throttle=3.0, brake=0.0, steering=-7.0, gear=12)
    rig.driver.publish(good)
    wait_for(lambda: rig.sim._inputs.received >= 1, 5.0, 'first driver input')
    for m in bad:
        rig.driver.publish(m)
    rig.driver.publish(clamp)
    wait_for(lambda: rig.sim._inputs.received >= 6, 5.0, 'all driver inputs')
    # under the sim's lock: the callback counts an input, then sets the command, both
    # holding it (read without it, a CI run saw the count before the command)
    with rig.sim._lock:
        rejected, clamped = rig.sim._inputs.rejected, rig.sim._inputs.clamped
        cmd = rig.sim._core.command
    assert rejected == 4
    assert clamped == 1
    assert (cmd.throttle, cmd.steering, cmd.gear) == (1.0, -1.0, 5)
    assert all(math.isfinite(v) for v in (cmd.throttle, cmd.brake, cmd.steering))
    # run with the sanitised command: the state stays finite
    rig.sim.set_parameters([Parameter('use_scenario_driver', value=False)])
    rig.command(Req.START)
    wait_for(lambda: rig.sim._core.vehicle.t_s > 0.2, 5.0, 'sim to run')
    snap = rig.sim._core.vehicle.snapshot()
    assert all(math.isfinite(v) for v in snap.position_m + snap.velocity_body_mps)

    def reported() -> bool:
        for arr in rig.diags:
            values = {kv.key: kv.value for kv in arr.status[0].values}
            if values.get('driver_input_rejected') == '4' and \
                    values.get('driver_input_clamped') == '1':
                return True
        return False
    wait_for(reported, 5.0, 'diagnostics reporting the driver-input counters')


def test_default_scenario_path_exists() -> None:
    assert default_scenario_path().exists()


def test_params_file_loads_with_integer_values_and_bad_values_stop_startup(
        tmp_path: Path) -> None:
    good = tmp_path / 'p.yaml'
    good.write_text('sim:\n  ros__parameters:\n    vehicle:\n      mass_kg: 24000\n'
                    '    ramp:\n      slope_rad: 0.3\n')
    ctx = Context()
    rclpy.init(context=ctx, args=['--ros-args', '--params-file', str(good)])
    try:
        node = SimNode(context=ctx)
        assert node._core.params.vehicle.mass_kg == 24000.0
        assert node._core.params.ramp.slope_rad == 0.3
        # an integer is the double it means: stored and shown as a double (it read back
        # as an integer under dynamic typing)
        mass = node.get_parameter('vehicle.mass_kg')
        assert mass.type_ == Parameter.Type.DOUBLE and mass.value == 24000.0
        node.stop()
        node.destroy_node()
        for value, word in ((-1.0, 'mass_kg'),
                            ('heavy', "'vehicle.mass_kg' to 'heavy' of type 'STRING', "
                                      "expecting type 'DOUBLE'")):
            with pytest.raises(StartupError, match=word):
                SimNode(context=ctx, parameter_overrides=[Parameter('vehicle.mass_kg',
                                                                    value=value)])
    finally:
        rclpy.try_shutdown(context=ctx)


def test_motion_cue_parameters_validated_by_the_dataclass_and_swapped() -> None:
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node = MotionCueNode(context=ctx)
        res = node.set_parameters([Parameter('position_limit_m', value=[0.2, -0.1, 0.1])])[0]
        assert not res.successful and 'position_limit_m' in res.reason
        res = node.set_parameters([Parameter('tilt_max_rad', value=0.5)])[0]
        assert not res.successful and 'tilt_max_rad' in res.reason   # above the angle limit
        old = node._mc
        res = node.set_parameters([Parameter('position_limit_m', value=[0.2, 0.2, 0.1])])[0]
        assert res.successful
        assert node._mc is not old and node._mc.params.position_limit_m == (0.2, 0.2, 0.1)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_run_lateness_histogram_percentile_and_tail_count() -> None:
    """The run-long p99 of diagnostics: within one 0.1 ms bin of the exact percentile."""
    import numpy as np  # noqa: PLC0415

    from amphib_dynamics.nodes.sim import _LatenessHistogram  # noqa: PLC0415
    rng = np.random.default_rng(1)
    late = np.concatenate([rng.gamma(2.0, 0.0004, 5000), rng.uniform(0.004, 0.3, 80)])
    h = _LatenessHistogram()
    for v in late:
        h.add(float(v))
    assert h.n == late.size
    for q in (50, 90, 99):
        exact = float(np.percentile(late, q, method='inverted_cdf'))
        assert exact <= h.percentile(q) <= exact + 1e-4 + 1e-12, q
    assert h.count_over(0.005) == int(np.sum(np.floor(late / 1e-4 + 1e-9) >= 50))
    assert _LatenessHistogram().percentile(99) == 0.0


def _thread_policy(tid: int) -> int:
    fields = Path(f'/proc/self/task/{tid}/stat').read_text().rsplit(')', 1)[1].split()
    return int(fields[38])


def test_pacer_is_real_time_only_while_paced() -> None:
    """rt_priority 20 (default): SCHED_FIFO while paced; as fast as possible it never sleeps,
    so it must not keep SCHED_FIFO (a busy loop would starve the core) -- set live too."""
    import os  # noqa: PLC0415
    import subprocess  # noqa: PLC0415
    import sys  # noqa: PLC0415
    allowed = subprocess.run([sys.executable, '-c', 'import os; os.sched_setscheduler('
                              '0, os.SCHED_FIFO, os.sched_param(20))']).returncode == 0
    rig = Rig([Parameter('realtime', value=False)])
    try:
        tid = rig.sim._thread.native_id
        assert tid is not None
        wait_for(lambda: rig.sim._outputs_total > 10, 5.0, 'pacer running')
        assert _thread_policy(tid) == os.SCHED_OTHER
        assert rig.sim.set_parameters([Parameter('realtime', value=True)])[0].successful
        want = os.SCHED_FIFO if allowed else os.SCHED_OTHER
        wait_for(lambda: _thread_policy(tid) == want, 5.0, 'paced pacer under SCHED_FIFO')
        assert rig.sim.set_parameters([Parameter('realtime', value=False)])[0].successful
        wait_for(lambda: _thread_policy(tid) == os.SCHED_OTHER, 5.0, 'pacer back to normal')
    finally:
        rig.close()


def test_undeclared_parameter_overrides_are_named_in_one_warning(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    """``-p vehicle.mas_kg:=24000.0`` ran with the default mass without a word (ROS ignores
    undeclared overrides). Now one WARN line names them, with "did you mean"; a params
    file's ``/**`` section counts (it is given to this node), another node's does not."""
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    use_sim_time: false\n'
                      '    shared_knob: 1\n'
                      'other_node:\n  ros__parameters:\n    not_for_us: 2\n'
                      'sim:\n  ros__parameters:\n    realtme: false\n'
                      'motion_cue:\n  ros__parameters:\n    rate_hzz: 100.0\n')
    ctx = Context()
    rclpy.init(context=ctx, args=['--ros-args', '--params-file', str(params),
                                  '-p', 'vehicle.mas_kg:=24000.0'])
    try:
        capfd.readouterr()
        node = SimNode(context=ctx)
        err = capfd.readouterr().err
        warn = [line for line in err.splitlines() if 'not declared' in line]
        assert len(warn) == 1 and '[WARN]' in warn[0], err
        assert warn[0].endswith(
            '3 parameter overrides not declared by /sim, ignored: realtme (did you mean '
            'realtime?), shared_knob, vehicle.mas_kg (did you mean vehicle.mass_kg?)'), warn
        assert node._core.params.vehicle.mass_kg != 24000.0        # ignored, as ROS does
        node.stop()
        node.destroy_node()
        from amphib_dynamics.nodes.rt import (  # noqa: PLC0415
            undeclared_overrides,
            warn_undeclared_overrides,
        )
        cue = MotionCueNode(context=ctx)
        assert undeclared_overrides(cue) == ['rate_hzz', 'shared_knob', 'vehicle.mas_kg']
        line = warn_undeclared_overrides(cue)
        assert line is not None and 'rate_hzz (did you mean rate_hz?)' in line
        assert 'not_for_us' not in line and 'use_sim_time' not in line
        cue.destroy_node()
        clean = SimNode(context=ctx, cli_args=['--ros-args', '-p', 'realtime:=false'],
                        use_global_arguments=False)
        assert warn_undeclared_overrides(clean) is None
        clean.stop()
        clean.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('exe', ['sim', 'motion_cue'])
@pytest.mark.parametrize('argv, says', [
    (['--bacth', 'ramp_entry.yaml', '--record', 'x.mcap'],
     "unrecognized argument '--bacth' and 3 more (did you mean --batch?)"),
    (['--frob'], "unrecognized argument '--frob'"),
    (['--ros-args', '-p', 'realtime:=false', '--', 'stray'], "unrecognized argument 'stray'"),
])
def test_live_nodes_refuse_arguments_outside_ros_args(
        exe: str, argv: list[str], says: str, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """``sim --bacth S.yaml --record x.mcap`` started a live sim that never ended (every
    argument before --ros-args but --batch and --help was ignored)."""
    import importlib  # noqa: PLC0415

    module = importlib.import_module(f'amphib_dynamics.nodes.{exe}')

    def no_live_node(*_args: object) -> None:
        raise AssertionError('would have started the live node')

    monkeypatch.setattr(module, 'init_or_exit', no_live_node)
    with pytest.raises(SystemExit) as stop:
        module.main(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    if exe == 'motion_cue':
        says = says.replace(' (did you mean --batch?)', '')
    assert '\n' not in err and err.startswith(f'{exe}: {says}'), err


# ------------------------------------------------------------------- audit of the graph
def test_exit_under_use_sim_time_ends_the_process_in_wall_time() -> None:
    """``sim -p use_sim_time:=true``: EXIT replied ``exiting`` and the process lived on (the
    0.3 s exit delay was a timer on the node's clock, which follows the sim's own /clock:
    standing still while IDLE). It ends the context 0.3 s of wall time later."""
    rig = Rig([Parameter('use_sim_time', value=True)])
    try:
        assert rig.sim.get_clock().clock_type == rclpy.clock.ClockType.ROS_TIME
        t0 = time.monotonic()
        res = rig.command(Req.EXIT)
        assert res.success and res.reason == 'exiting'
        wait_for(lambda: not rig.context.ok(), 3.0, 'the EXIT command to end the context')
        assert time.monotonic() - t0 < 2.0
    finally:
        rig.close()


@pytest.mark.parametrize('attempt', [1, 2])   # the old offset was random: 1 in 10 on grid
def test_autostart_puts_the_stamps_on_the_output_grid(attempt: int) -> None:
    """``autostart:=true`` skipped START's grid anchoring (stamps 6.583, 14.001 s); it goes
    through START now: every stamp a multiple of 10 ms, as after ``console start``."""
    rig = Rig([Parameter('autostart', value=True)], watch_clock=True)
    try:
        wait_for(lambda: sum(s > 0 for s in rig.clock_ns) >= 30, 10.0, '30 advancing stamps')
        assert rig.states and rig.states[-1].run_state == RUN_RUNNING
        off = [s / 1e9 for s in rig.clock_ns if s % 10_000_000]
        assert not off, f'off the 10 ms grid: {off[:5]}'
    finally:
        rig.close()


def test_diagnostics_on_absolute_topic_and_a_second_clock_warned_once(
        ros_env: dict[str, str], capfd: pytest.CaptureFixture[str]) -> None:
    """``/diagnostics`` is absolute (it was ``/veh1/diagnostics`` in a namespace, where no
    aggregator listens), its statuses carry the node's fully qualified name (two namespaced
    sims told apart); ``/clock`` stays absolute and the second sim says once that another
    node publishes it (they published both, silently)."""
    domain = int(ros_env['ROS_DOMAIN_ID'])
    fast = [Parameter('diagnostics_rate_hz', value=10.0)]
    capfd.readouterr()
    one = Rig(fast, domain_id=domain, namespace='/veh1')
    two = None
    try:
        two = Rig(fast, domain_id=domain, namespace='/veh2')

        def names() -> set[str]:
            return {st.name for arr in list(one.diags) for st in arr.status}
        want = {'/veh1/sim: timing', '/veh1/sim: vehicle',
                '/veh2/sim: timing', '/veh2/sim: vehicle'}
        wait_for(lambda: want <= names(), 10.0, f'{want} on /diagnostics')
        err = ''

        def warned() -> list[str]:
            nonlocal err
            err += capfd.readouterr().err
            return [line for line in err.splitlines() if 'also published by' in line]
        wait_for(lambda: any('[veh2.sim]' in line for line in warned()), 12.0,
                 'the second sim to warn about /clock')
        wait_for(lambda: two.sim._clock_timer.is_canceled(), 1.0, 'its checks to end')
        time.sleep(1.5)     # a repeated warning would come within a check period
        warns = warned()
        mine = [line for line in warns if '[veh2.sim]' in line]
        assert len(mine) == 1 and '[WARN]' in mine[0], err
        assert '/veh1/sim' in mine[0] and 'use_sim_time' in mine[0]
        # the first sim may say it too (the second came within its first checks), once
        assert len(warns) - len(mine) <= 1, err
    finally:
        if two is not None:
            two.close()
        one.close()


def test_a_lone_sim_does_not_warn_about_clock_and_names_its_statuses_plainly(
        ros_env: dict[str, str]) -> None:
    rig = Rig([Parameter('diagnostics_rate_hz', value=10.0)],
              domain_id=int(ros_env['ROS_DOMAIN_ID']))
    try:
        wait_for(lambda: len(rig.diags) > 0, 5.0, 'diagnostics')
        assert [st.name for st in rig.diags[-1].status] == ['sim: timing', 'sim: vehicle']
        wait_for(lambda: rig.sim._clock_timer.is_canceled(), 12.0, 'the /clock checks to end')
        assert rig.sim.clock_warning is None
    finally:
        rig.close()


def test_integer_for_a_double_parameter_is_that_double_other_types_refused() -> None:
    """sim: ``set vehicle.mass_kg=24000`` was taken and read back as an integer (dynamic
    typing); motion_cue refused it (``Wrong parameter type``). Both now take an integer for
    a double, at start-up (``-p x:=1``: YAML types it an integer) and later, and store the
    double; another type is refused with the reason."""
    ctx = Context()
    rclpy.init(context=ctx, args=['--ros-args', '-p', 'vehicle.mass_kg:=24000',
                                  '-p', 'stale_timeout_s:=1', '-p', 'rate_hz:=100'])
    try:
        sim = SimNode(context=ctx)
        cue = MotionCueNode(context=ctx)
        for node, name, value in ((sim, 'vehicle.mass_kg', 24000.0),
                                  (cue, 'stale_timeout_s', 1.0), (cue, 'rate_hz', 100.0)):
            p = node.get_parameter(name)
            assert p.type_ == Parameter.Type.DOUBLE and p.value == value, (name, p.value)
        assert cue._params.stale_timeout_s == 1.0
        sets: list[tuple[Node, str, int]] = [(sim, 'vehicle.mass_kg', 25000),
                                             (sim, 'feeds.heel_warn_rad', 0),
                                             (cue, 'stale_timeout_s', 2)]
        for target, name, whole in sets:
            res = target.set_parameters_atomically([Parameter(name, value=whole)])
            assert res.successful, (name, res.reason)
            p = target.get_parameter(name)
            assert p.type_ == Parameter.Type.DOUBLE and p.value == float(whole), name
        assert sim._core.params.vehicle.mass_kg == 25000.0
        assert cue._params.stale_timeout_s == 2.0
        # an integer array for a double array
        res = cue.set_parameters([Parameter('acceleration_limit_mps2', value=[6, 6, 5])])[0]
        assert res.successful, res.reason
        p = cue.get_parameter('acceleration_limit_mps2')
        assert p.type_ == Parameter.Type.DOUBLE_ARRAY and list(p.value) == [6.0, 6.0, 5.0]
        assert cue._params.acceleration_limit_mps2 == (6.0, 6.0, 5.0)
        wrong: list[tuple[Node, str, object]] = [(sim, 'vehicle.mass_kg', 'heavy'),
                                                 (sim, 'vehicle.mass_kg', True),
                                                 (cue, 'stale_timeout_s', 'soon')]
        for target, name, bad in wrong:
            res = target.set_parameters([Parameter(name, value=bad)])[0]
            assert not res.successful and 'Wrong parameter type' in res.reason, res.reason
            assert target.get_parameter(name).type_ == Parameter.Type.DOUBLE
        assert sim.describe_parameter('vehicle.mass_kg').dynamic_typing is False
        sim.stop()
        sim.destroy_node()
        cue.destroy_node()
        with pytest.raises(motion_cue.StartupError, match="to 'x' of type 'STRING'"):
            MotionCueNode(context=ctx, parameter_overrides=[Parameter('stale_timeout_s',
                                                                      value='x')])
    finally:
        rclpy.try_shutdown(context=ctx)


def test_logs_name_the_node_once_whatever_it_is_called(
        capfd: pytest.CaptureFixture[str]) -> None:
    """After ``-r __node:=other`` the log read ``[other]: sim: IDLE ...``: the ROS logger
    names the node, the text no longer repeats a fixed name."""
    ctx = Context()
    rclpy.init(context=ctx, args=['--ros-args', '-r', '__node:=other',
                                  '-p', 'rt_priority:=0'])
    try:
        capfd.readouterr()
        sim = SimNode(context=ctx)
        res = sim._on_command(Req(command=Req.START), SimCommand.Response())
        assert res.success
        sim._on_command(Req(command=Req.RESUME), SimCommand.Response())     # refused
        sim.stop()
        sim.destroy_node()
        cue = MotionCueNode(context=ctx)
        cue.destroy_node()
        err = capfd.readouterr().err
        lines = [line for line in err.splitlines() if '[other]' in line]
        assert any(line.endswith('[other]: IDLE; step 1 ms, output 100 Hz, feeds 20 Hz, '
                                 'real time') for line in lines), err
        assert any(line.endswith('[other]: started: RUNNING') for line in lines), err
        assert any(line.endswith('[other]: resume refused: sim is RUNNING, not PAUSED')
                   for line in lines), err
        assert any('[other]: washout at 100 Hz' in line for line in lines), err
        assert not [line for line in lines if '[other]: sim:' in line
                    or '[other]: motion_cue:' in line], err
    finally:
        rclpy.try_shutdown(context=ctx)


def test_overrides_a_scenario_replaces_are_named_in_one_warning(
        capfd: pytest.CaptureFixture[str]) -> None:
    """With ``scenario:=F`` the scenario is the whole run: ``-p vehicle.mass_kg:=24000.0``
    and ``-p initial.x_m:=5.0`` were dropped without a word. One WARN line names each
    override the scenario replaces, with both values; one equal to the scenario's, or to
    its default, is not named."""
    ctx = Context()
    rclpy.init(context=ctx, args=['--ros-args', '-p', 'vehicle.mass_kg:=24000.0',
                                  '-p', 'initial.x_m:=5.0', '-p', 'ramp.slope_rad:=0.2618'])
    try:
        capfd.readouterr()
        node = SimNode(context=ctx, parameter_overrides=[Parameter('scenario',
                                                                   value=str(CONFIG))])
        err = capfd.readouterr().err
        warn = [line for line in err.splitlines() if 'replaces' in line]
        assert len(warn) == 1 and '[WARN]' in warn[0], err
        assert warn[0].endswith(
            "scenario 'ramp_entry' replaces 2 parameter override(s) given with -p / "
            "--params-file: vehicle.mass_kg (24000.0 -> 25000.0), initial.x_m (5.0 -> 0.0) "
            "(the scenario is the whole run; set them after start-up, or in the scenario)"), warn
        assert node._core.params.vehicle.mass_kg == 25000.0 and node._core.initial.x_m == 0.0
        node.stop()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
