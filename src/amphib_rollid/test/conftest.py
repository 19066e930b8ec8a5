"""Fixtures shared by amphib_rollid's node tests; this folder on sys.path for the test
helper modules beside it (``from _rollid_cli import rollid``): --import-mode=importlib
(pyproject.toml) puts no test folder there."""

from collections.abc import Iterator
from pathlib import Path
import sys

import pytest

if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture
def ros() -> Iterator[None]:
    """rclpy initialised for the test (default context), shut down after it."""
    import rclpy  # noqa: PLC0415  (the pure tests never import rclpy)

    rclpy.init()
    try:
        yield
    finally:
        rclpy.try_shutdown()
