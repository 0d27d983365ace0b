"""Fixtures for the in-process integration tests: a private rclpy Context per test."""
from __future__ import annotations

import pytest


@pytest.fixture
def ros_context():
    """An initialised rclpy Context of the test's own, shut down afterwards.

    A private context (as in rclpy's own test_executor.py) keeps tests from sharing nodes
    or the global default context.
    """
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        if context.ok():
            rclpy.shutdown(context=context)
