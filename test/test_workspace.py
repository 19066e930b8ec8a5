"""The workspace as a new user gets it: set-up's refusals, installed executables, messages."""

import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXECUTABLES = {
    'amphib_dynamics': ['sim', 'tank_test', 'motion_cue', 'ramp_figure'],
    'amphib_console': ['console', 'record', 'recover', 'replay'],
    'amphib_rollid': ['rollid', 'identify'],
}


def _setup_copy(tmp_path: Path) -> Path:
    """A throw-away copy of the set-up inputs, so refusals can be provoked safely."""
    repo = tmp_path / 'repo'
    (repo / 'scripts').mkdir(parents=True)
    shutil.copy(ROOT / 'scripts' / 'setup.sh', repo / 'scripts' / 'setup.sh')
    shutil.copy(ROOT / 'requirements.txt', repo / 'requirements.txt')
    (repo / 'src').mkdir()
    return repo


def _run_setup(repo: Path, env_extra: dict[str, str], path: str | None = None):
    env = {'HOME': str(repo), 'PATH': path or '/usr/bin:/bin', **env_extra}
    return subprocess.run(['bash', str(repo / 'scripts' / 'setup.sh')], env=env,
                          capture_output=True, text=True, timeout=300)


def _fake_python(tmp_path: Path, version: str) -> Path:
    fake = tmp_path / f'python{version}'
    fake.write_text(f'#!/bin/sh\necho {version}\n')
    fake.chmod(0o755)
    return fake


def test_setup_refuses_wrong_python_in_one_line(tmp_path: Path):
    repo = _setup_copy(tmp_path)
    res = _run_setup(repo, {'AMPHIB_PYTHON': str(_fake_python(tmp_path, '3.10'))})
    assert res.returncode == 1
    assert res.stderr.strip().count('\n') == 0
    assert 'Python 3.11 is required' in res.stderr and '3.10' in res.stderr
    assert 'Traceback' not in res.stderr and not (repo / '.venv').exists()


def test_setup_refuses_missing_compiler_in_one_line(tmp_path: Path):
    repo = _setup_copy(tmp_path)
    bin_dir = tmp_path / 'bin'
    bin_dir.mkdir()
    for tool in ('bash', 'sh', 'dirname', 'cat', 'mkdir'):
        found = shutil.which(tool)
        assert found
        (bin_dir / tool).symlink_to(found)
    res = _run_setup(repo, {'AMPHIB_PYTHON': sys.executable}, path=str(bin_dir))
    assert res.returncode == 1
    assert res.stderr.strip().count('\n') == 0
    assert "'cmake' not found" in res.stderr and 'apt-get install' in res.stderr


@pytest.mark.slow
def test_setup_reports_failed_download_in_one_line(tmp_path: Path):
    repo = _setup_copy(tmp_path)
    (repo / 'requirements.txt').write_text('amphib-no-such-distribution==0.0.1\n')
    base = shutil.which('python3.11') or sys.executable
    res = _run_setup(repo, {'AMPHIB_PYTHON': base, 'PIP_NO_INDEX': '1'},
                     path=f'{Path(base).parent}:/usr/bin:/bin')
    assert res.returncode == 1
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith('setup: pip install of requirements.txt failed')
    assert (repo / 'log' / 'setup' / 'pip.log').exists()


def test_setup_second_run_only_checks():
    res = subprocess.run(['bash', str(ROOT / 'scripts' / 'setup.sh')], capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().splitlines() == [f'setup: ready ({ROOT}/install)']


@pytest.mark.parametrize('pkg,exe', [(p, e) for p, es in EXECUTABLES.items() for e in es])
def test_executable_is_where_ros2_run_looks(pkg: str, exe: str):
    path = ROOT / 'install' / pkg / 'lib' / pkg / exe
    assert path.is_file() and path.stat().st_mode & 0o111
    res = subprocess.run([str(path), '--help'], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr[-2000:]
    assert 'usage' in (res.stdout + res.stderr).lower()


def test_custom_messages_round_trip_through_rclpy_serialization():
    from rclpy.serialization import deserialize_message, serialize_message

    from amphib_msgs.msg import MotionCue, RollIdResult, RollTerm, VehicleState
    from amphib_msgs.srv import SimCommand

    state = VehicleState(phase=VehicleState.RAMP_STAGE2, phase_name='RAMP_STAGE2',
                         buoyancy=1.25e5, slip=True, pitch=-0.1)
    back = deserialize_message(serialize_message(state), VehicleState)
    assert back == state and back.phase == 2
    result = RollIdResult(terms=['linear_damping', 'linear_restoring'],
                          params=[RollTerm(name='N/Ix', value=0.12, ci_low=0.1, ci_high=0.14)])
    assert deserialize_message(serialize_message(result), RollIdResult) == result
    cue = MotionCue(stale=True, workspace_usage=0.5)
    assert deserialize_message(serialize_message(cue), MotionCue) == cue
    req = SimCommand.Request(command=SimCommand.Request.LOAD_SCENARIO, scenario_yaml='name: x')
    assert deserialize_message(serialize_message(req), SimCommand.Request) == req


@pytest.mark.parametrize('pkg', ['amphib_dynamics', 'amphib_rollid', 'amphib_console'])
def test_pure_modules_do_not_import_rclpy(pkg: str):
    """Every module outside nodes/ imports without pulling in rclpy or amphib_msgs."""
    code = (
        'import importlib, pkgutil, sys\n'
        f'import {pkg}\n'
        f'for m in pkgutil.walk_packages({pkg}.__path__, "{pkg}."):\n'
        '    if ".nodes" not in m.name and not m.name.endswith("__main__"):\n'
        '        importlib.import_module(m.name)\n'
        'bad = [m for m in ("rclpy", "amphib_msgs") if m in sys.modules]\n'
        'print(",".join(bad))\n')
    res = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip() == ''


@pytest.mark.parametrize('script, args', [
    ('bench_hidden_effects.py', ['--seeds', '-1']),
    ('bench_hidden_effects.py', ['--noise', '0.1,abc']),
    ('bench_hidden_effects.py', ['--effects', 'bogus']),
    ('bench_hidden_effects.py', ['--workers', '0']),
])
def test_a_bad_benchmark_argument_keeps_the_earlier_results(tmp_path: Path, script: str,
                                                             args: list[str]) -> None:
    """A bad value is refused in one error line (argparse's, exit 2) before the script
    opens its outputs: the results of an earlier run are left as they were."""
    out, jl = tmp_path / 'prev.md', tmp_path / 'prev.jsonl'
    out.write_text('earlier table\n')
    jl.write_text('{"effect": null}\n')
    r = subprocess.run([sys.executable, str(ROOT / 'scripts' / script), *args,
                        '--out', str(out), '--jsonl', str(jl)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    errors = [x for x in r.stderr.splitlines() if 'error:' in x]
    assert len(errors) == 1 and 'Traceback' not in r.stderr, r.stderr
    assert out.read_text() == 'earlier table\n'
    assert jl.read_text() == '{"effect": null}\n'


@pytest.mark.parametrize('script, args, says', [
    ('bench_tank.py', ['--repeat', '0'], '--repeat'),
    ('bench_vehicle_effects.py', ['--seeds', '-1'], '--seeds'),
    ('bench_sim.py', ['--duration', 'nan'], '--duration'),
    ('bench_recorder.py', ['--rate', '-1'], '--rate'),
    ('diagnose_kvlcc2.py', ['--workers', '0'], '--workers'),
    # bench_rollid took these as plain ints: --seeds 0/-1 ended in a traceback after the
    # KVLCC2 trial (min() of no timings), --workers 0 in DiagnoseConfig's ValueError
    ('bench_rollid.py', ['--diagnose', '--seeds', '0', '--kvlcc2', '/nonexistent'],
     '--seeds'),
    ('bench_rollid.py', ['--diagnose', '--seeds', '-1', '--kvlcc2', '/nonexistent'],
     '--seeds'),
    ('bench_rollid.py', ['--diagnose', '--workers', '0', '--effects', 'none',
                         '--ladder-every', '0', '--kvlcc2', '/nonexistent'], '--workers'),
    ('bench_rollid.py', ['--de-maxiter', '0', '--skip-de', '--skip-ga'], '--de-maxiter'),
    ('bench_hidden_effects.py', ['--seed0', '-1'], '--seed0'),
])
def test_scripts_refuse_out_of_range_arguments_in_one_line(script: str, args: list[str],
                                                           says: str) -> None:
    r = subprocess.run([sys.executable, str(ROOT / 'scripts' / script), *args],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and 'Traceback' not in r.stderr, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert says in last and 'valid range' in last, last


def test_an_open_ended_range_takes_its_values(tmp_path: Path) -> None:
    """``--seed0`` (>= 0, no upper end) took no value at all: formatting the open end of
    its range raised, and argparse said "invalid int value: '30'"."""
    r = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'bench_hidden_effects.py'),
                        '--seed0', '30', '--table-only', '--jsonl', str(tmp_path / 'none.jsonl'),
                        '--out', str(tmp_path / 'x.md')], capture_output=True, text=True,
                       timeout=120)
    last = r.stderr.strip().splitlines()[-1]
    assert r.returncode == 2 and 'cannot read the results' in last, r.stderr


@pytest.mark.parametrize('pkg, exe', [
    ('amphib_dynamics', 'sim'), ('amphib_rollid', 'identify'), ('amphib_console', 'record')])
def test_nodes_refuse_a_params_file_that_gives_a_key_twice(pkg: str, exe: str,
                                                           tmp_path: Path) -> None:
    """rcl keeps the last of two equal keys of a params file without a word (a typo that
    ran, e.g. a second ``mass_kg`` further down); every node refuses it in one line naming
    the key and both lines, exit 1, before any DDS traffic."""
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    vehicle:\n      mass_kg: 24000.0\n'
                      '      cg_height_m: 1.1\n      mass_kg: 22000.0\n')
    r = subprocess.run([str(ROOT / 'install' / pkg / 'lib' / pkg / exe), '--ros-args',
                        '--params-file', str(params)], capture_output=True, text=True,
                       timeout=60,
                       env={**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    assert r.returncode == 1, (r.returncode, r.stderr)
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1, r.stderr
    assert lines[0] == (f"{exe}: invalid ROS arguments: params file {params}: line 6: "
                        "duplicate key 'mass_kg' (first at line 4)"), r.stderr


@pytest.mark.parametrize('pkg, exe, ros_args', [
    ('amphib_dynamics', 'sim', ['--params-file', '/nonexistent/params.yaml']),
    ('amphib_dynamics', 'motion_cue', ['-p', 'output_rate_hz']),
    ('amphib_rollid', 'identify', ['-p', 'model:=']),
    ('amphib_rollid', 'identify', ['-p', 'trigger_deg:=-1.0']),
    ('amphib_console', 'console', ['-p', 'x']),
    ('amphib_console', 'record', ['--params-file', '/nonexistent/params.yaml']),
    ('amphib_console', 'replay', ['-r']),
])
def test_nodes_refuse_bad_ros_arguments_in_one_line(pkg: str, exe: str,
                                                    ros_args: list[str]) -> None:
    """A params file that is not there, an override without ``:=``, an out-of-range value:
    one line on stderr and exit 1, never rclpy's traceback (no DDS traffic is needed)."""
    r = subprocess.run([str(ROOT / 'install' / pkg / 'lib' / pkg / exe), '--ros-args',
                        *ros_args], capture_output=True, text=True, timeout=60,
                       env={**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    assert r.returncode == 1, (r.returncode, r.stderr)
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith(f'{exe}: '), r.stderr
