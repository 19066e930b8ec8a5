"""When the ``motion_cue`` node steps its washout and how it stamps the command (pure).

The washout (:class:`amphib_dynamics.cueing.MotionCueing`) integrates a fixed step ``dt``
per call, so the node must call it once per ``dt`` of the time the command renders, whatever
the IMU rate and however the samples arrive. :class:`CueClock` decides that from the IMU
stamps (the simulation time) and receive times (the steady clock), and nothing else:

* **samples** (:meth:`CueClock.on_sample`): the platform state has reached a stamp time
  ``stepped_ns``; a sample advances it by whole periods ``n = floor((stamp - stepped_ns) /
  dt + 1/4)`` (n >= 1: step n times, publish once, stamped with the sample's stamp), so a
  faster IMU is decimated to one command per period and a slower one is stepped per period
  of its stamps (the timer fills in between, below);
* **stamps standing still** (sim IDLE/PAUSED: the same stamp again): one step per period of
  *arrival* time, stamped with the last command's stamp;
* **out of order** (a stamp behind ``stepped_ns`` by less than :data:`RESET_BACK_S`, not near
  zero): the sample's values are used (the caller feeds them) but it is neither stepped nor
  used as a stamp, so the command stamps never go back and no step is added;
* **reset** (a stamp more than :data:`RESET_BACK_S` behind, or back to within
  :data:`NEAR_ZERO_S` of zero: the sim restarted): the time base restarts at the sample;
* **hold** (:meth:`CueClock.on_tick`, called by a timer every period): when no sample was
  *received* for 1.5 periods (or none yet), every tick steps once (more if ticks were missed:
  as many steps as periods elapsed), each advancing ``stepped_ns`` and the stamp by exactly
  ``dt``. After a hold, a sample whose stamp is behind the held stamps by a period or more
  (the sim's time fell behind the steady clock) restarts the time base at the sample: the
  only case besides a reset in which command stamps go back.
"""

from __future__ import annotations

import math

RESET_BACK_S = 1.0
"""A stamp this far behind the platform's stamp time is a sim reset, not reordering."""
NEAR_ZERO_S = 0.1
"""A stamp going back to within this of zero is a sim reset (sim time restarts at 0)."""
MAX_STEPS = 10
"""Most washout steps for one sample or tick (catching up); beyond it the base resyncs."""


class CueClock:
    """Step counts and command stamps for the ``motion_cue`` node (see the module docstring).

    Parameters
    ----------
    dt_s : float, s
        Output period (``1 / rate_hz``), the washout's fixed step.

    :meth:`on_sample` and :meth:`on_tick` return ``(steps, stamp_ns)``: how many washout
    steps to run now (0: none, publish nothing) and the stamp of the one command to publish
    (ns in the IMU's time base; ``None``: no sample yet, the caller stamps with its clock).
    """

    def __init__(self, dt_s: float):
        if not dt_s > 0.0:
            raise ValueError(f'cue clock: dt_s = {dt_s} s must be > 0')
        self.dt_s = float(dt_s)
        self.dt_ns = int(round(dt_s * 1e9))
        self.stepped_ns: int | None = None      # stamp time the platform state has reached
        self.last_cue_ns: int | None = None     # stamp of the last command (IMU time base)
        self.last_sample_ns: int | None = None
        self.last_rx_s = -math.inf              # steady receive time of the last sample
        self._rx_acc_s = -math.inf              # steady time counted in steps (ticks, pause)
        self.holding = True                     # the timer is stepping (no recent sample)
        self.out_of_order = 0                   # samples older than the previous one
        self.resets = 0                         # time-base restarts (sim reset, or after hold)

    def _periods_ns(self, d_ns: int) -> int:
        """floor(d / dt + 1/4) in exact integer arithmetic."""
        return (4 * d_ns + self.dt_ns) // (4 * self.dt_ns)

    def _periods_s(self, d_s: float) -> int:
        return math.floor(d_s / self.dt_s + 0.25)

    def _restart(self, stamp_ns: int, now_s: float) -> tuple[int, int | None]:
        self.stepped_ns = stamp_ns
        self._rx_acc_s = now_s
        self.last_cue_ns = stamp_ns
        return 1, stamp_ns

    def on_sample(self, stamp_ns: int, now_s: float) -> tuple[int, int | None]:
        """A finite IMU sample stamped ``stamp_ns`` (ns) received at ``now_s`` (steady, s)."""
        prev = self.last_sample_ns
        was_holding = self.holding
        self.last_sample_ns = stamp_ns
        self.last_rx_s = now_s
        self.holding = False
        if prev is not None and stamp_ns < prev:
            self.out_of_order += 1
        if self.stepped_ns is None:                      # first sample
            return self._restart(stamp_ns, now_s)
        d = stamp_ns - self.stepped_ns
        if d < 0 and (d < -RESET_BACK_S * 1e9 or stamp_ns < NEAR_ZERO_S * 1e9):
            self.resets += 1                             # the sim reset: new time base
            return self._restart(stamp_ns, now_s)
        if was_holding and 4 * d <= -3 * self.dt_ns:     # the hold ran ahead of sim time
            self.resets += 1
            return self._restart(stamp_ns, now_s)
        n = self._periods_ns(d)
        if n >= 1:                                       # sample time advanced n periods
            if n > MAX_STEPS:
                n = MAX_STEPS
                self.stepped_ns = stamp_ns
            else:
                self.stepped_ns += n * self.dt_ns
            self._rx_acc_s = now_s
            self.last_cue_ns = stamp_ns
            return n, stamp_ns
        if stamp_ns == prev:                             # stamps stand still: arrival time
            m = self._periods_s(now_s - self._rx_acc_s)
            if m < 1:
                return 0, None
            if m > MAX_STEPS:
                m = 1
                self._rx_acc_s = now_s
            else:
                self._rx_acc_s += m * self.dt_s
            stamp = stamp_ns if self.last_cue_ns is None else max(stamp_ns, self.last_cue_ns)
            self.last_cue_ns = stamp
            return m, stamp
        return 0, None                                   # within this period, or reordered

    def on_tick(self, now_s: float) -> tuple[int, int | None]:
        """The output timer fired at ``now_s`` (steady, s): hold steps if no recent sample."""
        if now_s - self.last_rx_s < 1.5 * self.dt_s:
            return 0, None
        if not self.holding or self._rx_acc_s == -math.inf:   # hold starts
            self.holding = True
            # one step (more only if ticks were missed): the period after the last step
            n = max(1, math.floor((now_s - self._rx_acc_s) / self.dt_s - 0.75)) \
                if self._rx_acc_s > -math.inf else 1
            self._rx_acc_s = now_s - 0.25 * self.dt_s        # centre: tick jitter +/- dt/2
            n = min(n, MAX_STEPS)
        else:
            n = self._periods_s(now_s - self._rx_acc_s)
            if n < 1:
                return 0, None
            if n > MAX_STEPS:
                n = MAX_STEPS
                self._rx_acc_s = now_s - 0.25 * self.dt_s
            else:
                self._rx_acc_s += n * self.dt_s
        if self.stepped_ns is None:                       # no sample yet: caller's clock
            return n, None
        self.stepped_ns += n * self.dt_ns
        self.last_cue_ns = self.stepped_ns
        return n, self.stepped_ns
