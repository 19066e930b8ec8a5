"""Options and output shared by ``rollid vehicle-diagnose`` and ``rollid vehicle-ladder``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
from typing import Any

from amphib_rollid.errors import RollIdError

__all__ = ['add_vehicle_arguments', 'effect_list', 'write_json']


def add_vehicle_arguments(parser: argparse.ArgumentParser) -> None:
    """RUN.mcap, --scenario, --fit-dt, --json, --report."""
    parser.add_argument('run', metavar='RUN.mcap',
                        help='recorded run: MCAP file or bag folder with vehicle/odom, '
                        'imu/data and driver/input')
    parser.add_argument('--scenario', metavar='S.yaml', default=None,
                        help='model under test (parameters, start state); default: the test '
                        'plan stored in the run, else the shipped ramp_entry scenario')
    parser.add_argument('--fit-dt', metavar='S', type=float, default=0.005,
                        help='simulator step while fitting, s (defect-corrected against the '
                        '1 ms reference run; default 0.005)')
    parser.add_argument('--json', metavar='OUT', default=None,
                        help='write the result as JSON to OUT (- for stdout)')
    parser.add_argument('--report', metavar='DIR', default=None,
                        help='write index.html and PNG plots into DIR')


def effect_list(text: str | None) -> list[str] | None:
    """Comma list of effect names -> list (None stays None); checked against the library."""
    if text is None:
        return None
    from amphib_rollid.vehicle.effects import EFFECTS
    names = [t.strip() for t in text.split(',') if t.strip()]
    for n in names:
        if n not in EFFECTS:
            raise RollIdError(f'unknown effect {n!r} (library: {", ".join(EFFECTS)})')
    if not names:
        raise RollIdError('empty effect list')
    return names


def write_json(data: Any, dest: str) -> None:
    """JSON to a file or stdout ('-'); NaN/inf become null."""
    def clean(x: Any) -> Any:
        if isinstance(x, float):
            return x if x == x and abs(x) != float('inf') else None
        if isinstance(x, dict):
            return {str(k): clean(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [clean(v) for v in x]
        return x
    text = json.dumps(clean(data), indent=2, ensure_ascii=False)
    if dest == '-':
        sys.stdout.write(text + '\n')
    else:
        Path(dest).write_text(text + '\n', encoding='utf-8')

