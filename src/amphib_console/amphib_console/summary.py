"""Summary of a scripted training run, built from the messages the console receives. Pure.

It takes attribute objects (rclpy messages or decoded MCAP messages alike): phases reached
with the simulation time of first entry, peak forces (N) and peak |roll|, |pitch| (deg, with
their times) over the running part, top speed, platform usage from ``motion/cue`` and
per-topic message counts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any

#: VehicleState force fields, N (amphib_msgs/VehicleState).
FORCE_FIELDS: tuple[str, ...] = (
    'traction', 'traction_demand', 'adhesion_limit', 'bulldozing_resistance',
    'compaction_resistance', 'air_drag', 'grade_force', 'buoyancy', 'ground_support',
    'wave_force', 'water_resistance', 'thrust',
)
#: VehicleState attitude fields, rad (REP-103: roll + = left side up, pitch + = bow down).
ANGLE_FIELDS: tuple[str, ...] = ('roll', 'pitch')
RUN_RUNNING = 1


@dataclass
class RunSummary:
    """Accumulates what a run did; :meth:`lines` formats it.

    Attributes
    ----------
    phases : dict[str, float]
        Phase name -> simulation time of first entry while running, s.
    peak_forces_n : dict[str, float]
        Largest magnitude of each force while running, N.
    peak_angles_deg, peak_angle_times_s : dict[str, float]
        Largest |roll| and |pitch| while running, deg (shown in deg: an instructor reads a
        heel of 5 deg, not 0.087 rad), and the simulation time it was reached, s.
    max_speed_mps : float
    last_sim_time_s : float
    cue_max_usage : float
        Largest ``workspace_usage`` of ``motion/cue`` (0..1).
    cue_limited, cue_stale, cue_count : int
        ``motion/cue`` messages with ``limited`` / ``stale`` set, and all of them.
    """

    phases: dict[str, float] = field(default_factory=dict)
    peak_forces_n: dict[str, float] = field(default_factory=dict)
    peak_angles_deg: dict[str, float] = field(default_factory=dict)
    peak_angle_times_s: dict[str, float] = field(default_factory=dict)
    max_speed_mps: float = 0.0
    last_sim_time_s: float = 0.0
    running_states: int = 0
    cue_max_usage: float = 0.0
    cue_limited: int = 0
    cue_stale: int = 0
    cue_count: int = 0

    def add_state(self, msg: Any) -> None:
        """One ``vehicle/state`` message; only RUNNING ones count."""
        if int(msg.run_state) != RUN_RUNNING:
            return
        self.running_states += 1
        t = float(msg.sim_time)
        self.last_sim_time_s = max(self.last_sim_time_s, t)
        self.phases.setdefault(str(msg.phase_name), t)
        self.max_speed_mps = max(self.max_speed_mps, abs(float(msg.speed)))
        for name in FORCE_FIELDS:
            v = abs(float(getattr(msg, name)))
            if v > self.peak_forces_n.get(name, -1.0):
                self.peak_forces_n[name] = v
        for name in ANGLE_FIELDS:
            deg = abs(math.degrees(float(getattr(msg, name))))
            if deg > self.peak_angles_deg.get(name, -1.0):
                self.peak_angles_deg[name] = deg
                self.peak_angle_times_s[name] = t

    def add_cue(self, msg: Any) -> None:
        """One ``motion/cue`` message."""
        self.cue_count += 1
        self.cue_max_usage = max(self.cue_max_usage, float(msg.workspace_usage))
        self.cue_limited += bool(msg.limited)
        self.cue_stale += bool(msg.stale)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            'phases': dict(self.phases), 'peak_forces_n': dict(self.peak_forces_n),
            'peak_angles_deg': dict(self.peak_angles_deg),
            'peak_angle_times_s': dict(self.peak_angle_times_s),
            'max_speed_mps': self.max_speed_mps, 'last_sim_time_s': self.last_sim_time_s,
            'running_states': self.running_states,
            'motion_cue': {'messages': self.cue_count, 'max_workspace_usage': self.cue_max_usage,
                           'limited': self.cue_limited, 'stale': self.cue_stale},
        }

    def lines(self) -> list[str]:
        """Human-readable summary lines."""
        out = [f'run: {self.last_sim_time_s:.2f} s simulated, top speed '
               f'{self.max_speed_mps:.2f} m/s']
        phases = ', '.join(f'{p} at {t:.2f} s' for p, t in
                           sorted(self.phases.items(), key=lambda kv: kv[1]))
        out.append(f'phases reached: {phases or "none (the sim never ran)"}')
        if self.peak_forces_n:
            out.append('peak forces (N): ' + ', '.join(
                f'{k} {v:.0f}' for k, v in self.peak_forces_n.items() if v > 0))
        if self.peak_angles_deg:
            out.append('peak angles (deg): ' + ', '.join(
                f'|{k}| {v:.2f} at {self.peak_angle_times_s[k]:.2f} s'
                for k, v in self.peak_angles_deg.items()))
        if self.cue_count:
            out.append(f'motion platform: max workspace usage {100 * self.cue_max_usage:.1f} %,'
                       f' limited in {self.cue_limited} of {self.cue_count} commands, '
                       f'stale in {self.cue_stale}')
        else:
            out.append('motion platform: no motion/cue received (motion_cue not running?)')
        return out
