"""Fixtures for amphib_console's tests: an isolated rclpy context and a spinning helper."""

from __future__ import annotations

from collections.abc import Callable, Iterator
import time
from typing import Any

import pytest


class Ros:
    """An rclpy context of its own with one executor spun on demand by the test."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes: list[Any] = []

    def node(self, name: str) -> Any:
        from rclpy.node import Node

        n = Node(name, context=self.context)
        self.add(n)
        return n

    def add(self, node: Any) -> Any:
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def spin_until(self, pred: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Spin until ``pred()`` or fail after ``timeout_s`` (never a fixed sleep)."""
        deadline = time.monotonic() + timeout_s
        while not pred():
            if time.monotonic() > deadline:
                pytest.fail(f'timed out after {timeout_s} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        for n in self.nodes:
            n.destroy_node()
        self.executor.shutdown()
        self.context.try_shutdown()


@pytest.fixture
def ros() -> Iterator[Ros]:
    r = Ros()
    yield r
    r.close()
