"""``console set`` against a live sim (in process): the closest name for an unknown one, the
unit of a value rclpy's range check refuses, and the units the sim's descriptors give."""

from __future__ import annotations

from collections.abc import Iterator
import math
import threading

import pytest

from amphib_console.errors import ConsoleError
from amphib_console.nodes.console import ConsoleNode


class SimAndConsole:
    """A SimNode and a ConsoleNode in a private context, spun by a background executor."""

    def __init__(self) -> None:
        import rclpy  # noqa: PLC0415
        from rclpy.context import Context  # noqa: PLC0415
        from rclpy.executors import MultiThreadedExecutor  # noqa: PLC0415

        from amphib_dynamics.nodes.sim import SimNode  # noqa: PLC0415

        self.context = Context()
        rclpy.init(context=self.context)
        self.sim = SimNode(context=self.context)
        self.console = ConsoleNode(context=self.context)
        self.executor = MultiThreadedExecutor(num_threads=2, context=self.context)
        self.executor.add_node(self.sim)
        self.executor.add_node(self.console)
        self._spinning = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while self._spinning and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        import rclpy  # noqa: PLC0415

        self.sim.stop()
        self._spinning = False
        self.thread.join(timeout=2.0)
        self.executor.shutdown(timeout_sec=2.0)
        self.sim.destroy_node()
        self.console.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def live() -> Iterator[SimAndConsole]:
    r = SimAndConsole()
    yield r
    r.close()


def _refusal(live: SimAndConsole, **values: str) -> str:
    with pytest.raises(ConsoleError) as err:
        live.console.set_sim_parameters({k.replace('__', '.'): v for k, v in values.items()},
                                        timeout_s=10.0)
    return str(err.value)


def test_unknown_parameter_names_the_closest_one_and_its_unit(live: SimAndConsole) -> None:
    """``initial.roll_deg=5`` said only "no such parameter": now the _rad name, its unit and
    the value converted; a unit-less name or a typo gets the declared name; nonsense gets
    nothing. Nothing is sent: the sim's heel stays."""
    before = live.sim.get_parameter('initial.roll_rad').value
    assert _refusal(live, initial__roll_deg='5') == (
        'console set: initial.roll_deg: the sim has no such parameter; did you mean '
        f'initial.roll_rad (rad)? 5 deg = {math.radians(5.0):.4g} rad')
    assert _refusal(live, initial__roll='0.05').endswith(
        'no such parameter; did you mean initial.roll_rad (rad)?')
    assert _refusal(live, vehicle__mass_t='24').endswith(
        'no such parameter; did you mean vehicle.mass_kg (kg)?')
    assert _refusal(live, vehicle__mas_kg='24000').endswith(
        'no such parameter; did you mean vehicle.mass_kg (kg)?')
    assert _refusal(live, zzz__qqq='1') == 'console set: zzz.qqq: the sim has no such parameter'
    assert live.sim.get_parameter('initial.roll_rad').value == before


def test_range_refusal_of_rclpy_gets_the_parameters_unit(live: SimAndConsole) -> None:
    """rclpy's own range check (``out of range Min: -0.5, Max: 0.5``) named no unit: the
    console appends the descriptor's."""
    ok, reason = live.console.set_sim_parameters({'initial.roll_rad': '5'}, timeout_s=10.0)
    assert not ok and reason.startswith('Parameter initial.roll_rad out of range Min: -0.5, '
                                        'Max: 0.5'), reason
    assert reason.endswith(' (rad)'), reason
    ok, reason = live.console.set_sim_parameters({'vehicle.mass_kg': '-5'}, timeout_s=10.0)
    assert not ok and reason.startswith('Parameter vehicle.mass_kg out of range') \
        and reason.endswith(' (kg)'), reason
    # the sim's own refusals say their unit already: passed on as they are
    from rclpy.parameter import Parameter  # noqa: PLC0415
    own = live.sim.set_parameters_atomically([Parameter('initial.afloat', value=True)])
    assert not own.successful and ' m: afloat' in own.reason, own.reason
    ok, reason = live.console.set_sim_parameters({'initial.afloat': 'true'}, timeout_s=10.0)
    assert (ok, reason) == (False, own.reason)


def test_descriptor_unit_is_the_unit_each_description_was_written_with(
        live: SimAndConsole) -> None:
    """For every parameter of ParamSpec, the unit read back from the sim's descriptor is the
    spec's (``V[km/h])`` inside a description is not taken for it)."""
    from amphib_console.nodes.console import descriptor_unit  # noqa: PLC0415
    from amphib_dynamics.nodes.sim import initial_specs  # noqa: PLC0415
    from amphib_dynamics.params import param_specs  # noqa: PLC0415

    specs = [*param_specs(), *initial_specs()]
    wrong = [(s.name, s.unit, d.description) for s in specs
             if descriptor_unit((d := live.sim.describe_parameter(s.name)).description)
             != s.unit]
    assert not wrong, wrong
    assert any('[km/h]' in live.sim.describe_parameter(s.name).description for s in specs)
    assert descriptor_unit(live.sim.describe_parameter('output_rate_hz').description) == 'Hz'
    assert descriptor_unit('true: paced to the wall clock') == ''


def test_closest_parameter_prefers_the_unit_then_the_spelling() -> None:
    from amphib_console.nodes.console import closest_parameter  # noqa: PLC0415

    known = ['initial.roll_rad', 'initial.yaw_rad', 'vehicle.mass_kg', 'wet_soil.name',
             'wet_soil.k_c', 'wet_soil.k_phi', 'realtime']
    assert closest_parameter('initial.yaw_deg', known) == 'initial.yaw_rad'
    assert closest_parameter('initial.roll', known) == 'initial.roll_rad'
    assert closest_parameter('vehicle.mass_g', known) == 'vehicle.mass_kg'
    assert closest_parameter('realtme', known) == 'realtime'
    assert closest_parameter('wet_soil.k', known) == 'wet_soil.k_c'
    assert closest_parameter('wet_soil.xyz', known) is None   # 'wet' is a group, not a stem
    assert closest_parameter('wet_soil.nme', known) == 'wet_soil.name'
    assert closest_parameter('vehicl.mass_kg', known) == 'vehicle.mass_kg'
    assert closest_parameter('zzz.qqq', known) is None
