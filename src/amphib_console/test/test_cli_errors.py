"""Every executable of amphib_console reports bad input alike: one line ``<exe>: <message>``
(``console <verb>: ...`` for a verb) on stderr, exit 1, never a traceback."""

from __future__ import annotations

from pathlib import Path
import re
import subprocess

import pytest

from amphib_console.errors import ConsoleError, error_line

ROOT = Path(__file__).resolve().parents[3]
BIN = ROOT / 'install' / 'amphib_console' / 'lib' / 'amphib_console'
SCENARIO = ROOT / 'src' / 'amphib_dynamics' / 'config' / 'ramp_entry.yaml'


def test_error_line_prefixes_once() -> None:
    assert error_line('record', ConsoleError('--depth 0: bad')) == 'record: --depth 0: bad'
    assert error_line('record', 'record: --depth 0: bad') == 'record: --depth 0: bad'
    assert error_line('console run', 'console run: x: bad') == 'console run: x: bad'
    assert error_line('console start', 'sim/command: no sim') == \
        'console start: sim/command: no sim'
    assert error_line('console', 'console.yaml: bad') == 'console: console.yaml: bad'
    assert error_line('recover', OSError(2, 'No such file or directory', 'a.mcap')) == \
        'recover: a.mcap: No such file or directory'
    assert error_line('recover', OSError(28, 'No space left on device')) == \
        'recover: No space left on device'
    assert error_line('replay', 'two\nlines') == 'replay: two lines'


def test_every_console_executable_refuses_bad_input_in_one_uniform_line(
        ros_env: dict[str, str], tmp_path: Path) -> None:
    """No sim runs in this test's ROS domain: a one-shot console verb fails waiting for it
    (it said ``sim/command: ...`` and ``get_parameters: ...``, without the executable)."""
    not_mcap = tmp_path / 'not.mcap'
    not_mcap.write_text('nope')
    existing = tmp_path / 'existing.mcap'
    existing.write_bytes(b'keep')
    cases = [
        ('console', ['--timeout', '0', 'status']),
        ('console', ['--timeout', '1', 'start']),
        ('console', ['--timeout', '1', 'pause']),
        ('console', ['--timeout', '1', 'load', str(SCENARIO)]),
        ('console', ['--timeout', '1', 'set', 'vehicle.mass_kg=1']),
        ('console', ['--timeout', '1', 'status']),
        ('console', ['load', str(tmp_path / 'missing.yaml')]),
        ('console', ['--sim-node', 'bad name!', 'status']),
        ('record', ['-o', str(tmp_path / 'r.mcap'), '--duration', '0']),
        ('record', ['-o', str(existing), '--duration', '1']),
        ('record', ['-o', str(tmp_path / 'm.mcap'), '--meta', 'no_equals', '--duration', '1']),
        ('replay', [str(tmp_path / 'missing.mcap')]),
        ('replay', [str(not_mcap)]),
        ('replay', [str(not_mcap), '--rate', '0']),
        ('recover', [str(tmp_path / 'missing.mcap'), str(tmp_path / 'o.mcap')]),
        ('recover', [str(not_mcap), str(tmp_path / 'o.mcap')]),
        ('recover', [str(not_mcap), str(existing)]),
    ]
    wrong = []
    for exe, args in cases:
        r = subprocess.run([str(BIN / exe), *args], capture_output=True, text=True,
                           timeout=60, env=ros_env, check=False)
        lines = r.stderr.strip().splitlines()
        if (r.returncode != 1 or 'Traceback' in r.stderr or len(lines) != 1
                or not re.match(rf'{exe}( [a-z]+)?: ', lines[0])):
            wrong.append((exe, args, r.returncode, r.stderr))
    assert not wrong, '\n'.join(map(repr, wrong))


@pytest.mark.parametrize('verb', ['start', 'set'])
def test_console_verb_without_a_sim_names_the_verb(ros_env: dict[str, str], verb: str) -> None:
    args = ['vehicle.mass_kg=1'] if verb == 'set' else []
    r = subprocess.run([str(BIN / 'console'), '--timeout', '1', verb, *args],
                       capture_output=True, text=True, timeout=60, env=ros_env, check=False)
    assert r.returncode == 1
    assert r.stderr.startswith(f'console {verb}: '), r.stderr
    assert 'no sim answering within 1 s' in r.stderr, r.stderr
