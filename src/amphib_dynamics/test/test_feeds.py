"""feeds.py: water-entry events delivered once each, latched slip, bow-down and heel."""

from __future__ import annotations

from dataclasses import replace
import math

import pytest

from amphib_dynamics.feeds import EVENT_CODES, EVENT_NONE, FeedParams, FeedState
from amphib_dynamics.scenario import default_scenario
from amphib_dynamics.vehicle import AmphibVehicle, ForceBreakdown, Phase, VehicleSnapshot


def snap(**kw: object) -> VehicleSnapshot:
    base = dict(t_s=0.0, phase=Phase.LAND, position_m=(0.0, 0.0, 0.0),
                rpy_rad=(0.0, 0.0, 0.0), quat_xyzw=(0.0, 0.0, 0.0, 1.0),
                velocity_body_mps=(0.0, 0.0, 0.0), angular_rate_body_rps=(0.0, 0.0, 0.0),
                specific_force_body_mps2=(0.0, 0.0, 9.81), forces=ForceBreakdown(),
                sinkage_m=0.0, draft_m=0.0, speed_mps=1.0, engine_speed_rps=100.0,
                engine_load=0.5, track_speed_mps=1.0, wetted_fraction=0.0, gear=1, events=())
    base.update(kw)
    return VehicleSnapshot(**base)  # type: ignore[arg-type]


def test_every_event_of_a_real_ramp_entry_is_delivered_once_in_order() -> None:
    """Events happen on single 1 kHz steps; the 20 Hz cues must carry each exactly once."""
    scen = default_scenario()
    veh = AmphibVehicle(scen.params, scen.initial)
    feeds = FeedState()
    truth: list[int] = []
    delivered: list[int] = []
    dt = scen.params.solver.dt_s
    for k in range(int(45.0 / dt)):
        veh.step(dt, scen.driver.at(veh.t_s))
        s = veh.snapshot()
        truth += [EVENT_CODES[e] for e in s.events if e in EVENT_CODES]
        feeds.observe(s)
        if k % 50 == 49:
            delivered.append(feeds.sound(s).event)
    got = [e for e in delivered if e != EVENT_NONE]
    assert truth, 'the ramp entry produced no events'
    assert got == truth
    assert EVENT_CODES['afloat'] in got


def test_events_in_one_window_are_not_lost() -> None:
    feeds = FeedState()
    feeds.observe(snap(events=('water_contact',)))
    feeds.observe(snap(events=('splash', 'afloat')))
    events = [feeds.sound(snap()).event for _ in range(4)]
    assert events == [1, 2, 3, EVENT_NONE]


def test_slip_is_latched_over_the_publish_interval() -> None:
    feeds = FeedState()
    feeds.observe(snap(forces=ForceBreakdown(slip=True)))
    feeds.observe(snap())
    c = feeds.cockpit(snap(), 'land')
    assert c.warn_slip and any('slip' in w for w in c.warnings)
    assert c.propulsion_mode == 1
    assert not feeds.cockpit(snap(), 'land').warn_slip   # cleared once reported


def test_bow_down_only_at_entry_and_heel_both_sides() -> None:
    p = FeedParams()
    steep = p.bow_down_warn_rad + 0.05
    feeds = FeedState(p)
    assert not feeds.cockpit(snap(rpy_rad=(0.0, steep, 0.0)), 'auto').warn_bow_down  # on land
    c = feeds.cockpit(snap(phase=Phase.RAMP_STAGE2, rpy_rad=(0.0, steep, 0.0)), 'auto')
    assert c.warn_bow_down and 'bow down' in c.warnings[0]
    assert not feeds.cockpit(snap(phase=Phase.RAMP_STAGE2, rpy_rad=(0.0, -steep, 0.0)),
                             'auto').warn_bow_down      # bow up is not bow down (REP-103)
    for sign in (1.0, -1.0):
        c = feeds.cockpit(snap(phase=Phase.AFLOAT, rpy_rad=(sign * (p.heel_warn_rad + 0.01),
                                                            0.0, 0.0)), 'water')
        assert c.warn_heel
    assert not feeds.cockpit(snap(rpy_rad=(p.heel_warn_rad - 0.01, 0.0, 0.0)), 'a').warn_heel


def test_feed_params_validated() -> None:
    with pytest.raises(ValueError, match='heel_warn_rad'):
        replace(FeedParams(), heel_warn_rad=-0.1)
    with pytest.raises(ValueError, match='bow_down_warn_rad'):
        FeedParams(bow_down_warn_rad=math.nan)


def test_cueing_and_feeds_do_not_import_rclpy() -> None:
    import subprocess
    import sys
    code = ('import sys, amphib_dynamics.cueing, amphib_dynamics.feeds\n'
            'assert "rclpy" not in sys.modules\nprint("ok")\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == 'ok', out.stderr
