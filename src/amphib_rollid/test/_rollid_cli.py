"""The one way the tests run the ``rollid`` CLI: the installed executable (what ``ros2 run``
execs), output captured as text. Imported as ``from _rollid_cli import rollid`` (conftest.py
puts this folder on sys.path: --import-mode=importlib puts no test folder there)."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
import signal
import subprocess

import pytest

ROOT = Path(__file__).resolve().parents[3]
ROLLID = ROOT / 'install' / 'amphib_rollid' / 'lib' / 'amphib_rollid' / 'rollid'


def rollid(*args: str | Path, timeout: float = 180.0) -> subprocess.CompletedProcess[str]:
    """``rollid ARGS...`` as ``subprocess.run(..., capture_output=True, text=True)``;
    ``timeout`` (s) is the guard against a run that never ends (a diagnosis on the shared
    2-core machine takes up to a minute or two). The run has a process group of its own,
    killed whole when the guard (or Ctrl-C) ends it: diagnose's forked workers would
    otherwise be left running (``subprocess.run`` kills the direct child only)."""
    if not ROLLID.exists():
        pytest.fail(f'{ROLLID} not found: run scripts/setup.sh (colcon build)')
    env = dict(os.environ, MPLBACKEND='Agg', PYTHONUNBUFFERED='1')
    proc = subprocess.Popen([str(ROLLID), *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except BaseException:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
