"""The identification core is pure: importing it must not pull in rclpy."""

import importlib
import subprocess
import sys

MODULES = ['amphib_rollid.terms', 'amphib_rollid.simulate', 'amphib_rollid.model',
           'amphib_rollid.fast', 'amphib_rollid.ga', 'amphib_rollid.stats',
           'amphib_rollid.segments']


def test_core_modules_do_not_import_rclpy() -> None:
    code = ('import importlib, sys\n'
            f'for m in {MODULES!r}:\n'
            '    importlib.import_module(m)\n'
            "print('rclpy' in sys.modules)\n")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120, check=True)
    assert out.stdout.strip() == 'False'


def test_modules_import_in_process() -> None:
    for m in MODULES:
        assert importlib.import_module(m) is not None
