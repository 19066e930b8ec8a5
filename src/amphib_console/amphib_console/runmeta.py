"""Run metadata for recordings: software version, scenario, parameters, seed. Pure."""

from __future__ import annotations

from datetime import UTC, datetime
import importlib
from importlib import metadata as importlib_metadata
from pathlib import Path
import platform
import subprocess


def software_version() -> str:
    """``git describe --always --dirty --tags`` of the source tree, else the package version."""
    src = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ['git', '-C', str(src), 'describe', '--always', '--dirty', '--tags'],
            capture_output=True, text=True, timeout=5, check=False)
        if out.returncode == 0 and out.stdout.strip():
            return out.stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        pass
    try:
        return f'amphib_console {importlib_metadata.version("amphib_console")}'
    except importlib_metadata.PackageNotFoundError:
        return 'unknown'


def run_metadata(*, scenario_path: str | None = None, scenario_text: str | None = None,
                 extra: dict[str, str] | None = None) -> dict[str, dict[str, str]]:
    """MCAP metadata records describing a run.

    Parameters
    ----------
    scenario_path : str, optional
        Scenario file the run used.
    scenario_text : str, optional
        Its YAML text (stored verbatim so the run can be repeated).
    extra : dict, optional
        More ``amphib_run`` entries (e.g. ``seed``, ``scenario``) given on the command line.

    Returns
    -------
    dict of dict
        ``{'amphib_run': {...}, 'amphib_scenario': {...}, 'amphib_parameters': {...}}``
        (the last two only when a scenario is given). ``amphib_parameters`` holds the
        flattened ``group.field`` values when ``amphib_dynamics.scenario`` can parse it.
    """
    run = {
        'software_version': software_version(),
        'recorder': 'amphib_console record',
        'started_utc': datetime.now(UTC).isoformat(timespec='milliseconds'),
        'host': platform.node(),
    }
    out: dict[str, dict[str, str]] = {'amphib_run': run}
    if scenario_text is not None:
        out['amphib_scenario'] = {'path': scenario_path or '', 'yaml': scenario_text}
        parsed = _parse_scenario(scenario_text)
        if parsed is not None:
            run.setdefault('scenario', parsed[0])
            run.setdefault('seed', parsed[1])
            out['amphib_parameters'] = parsed[2]
    run.update(extra or {})
    return out


def _parse_scenario(text: str) -> tuple[str, str, dict[str, str]] | None:
    """(name, seed, flattened parameters) via amphib_dynamics.scenario, None if unavailable."""
    try:  # dyn-vehicle's modules (contracts B, D); absent in a partial checkout
        dyn_params = importlib.import_module('amphib_dynamics.params')
        dyn_scenario = importlib.import_module('amphib_dynamics.scenario')
    except ImportError:
        return None
    try:
        sc = dyn_scenario.parse_scenario(text)
    except ValueError:
        return None
    flat = {k: str(v) for k, v in dyn_params.flatten(sc.params).items()}
    return sc.name, str(sc.seed), flat
