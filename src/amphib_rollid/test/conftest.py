"""Fixtures shared by amphib_rollid's node tests."""

from collections.abc import Iterator

import pytest


@pytest.fixture
def ros() -> Iterator[None]:
    """rclpy initialised for the test (default context), shut down after it."""
    import rclpy  # noqa: PLC0415  (the pure tests never import rclpy)

    rclpy.init()
    try:
        yield
    finally:
        rclpy.try_shutdown()
