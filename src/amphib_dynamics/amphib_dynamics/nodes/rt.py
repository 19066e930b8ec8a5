"""Real-time scheduling for the nodes' time-critical thread (opt-in, Linux)."""

from __future__ import annotations

import os
from typing import Any


def set_realtime_priority(priority: int, logger: Any) -> bool:
    """SCHED_FIFO at ``priority`` (1..99) for the calling thread; False + a warning if refused.

    Needs CAP_SYS_NICE (or an rtprio rlimit). The threads this is used for sleep most of the
    time (a few percent of a core), so they cannot starve the machine.
    """
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as err:
        logger.warning(f'SCHED_FIFO priority {priority} refused ({err}); normal scheduling')
        return False
    logger.info(f'SCHED_FIFO priority {priority}')
    return True
