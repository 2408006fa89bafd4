"""Wait for a condition with a deadline (no rclpy: the library tests use it too)."""

import time
from typing import Callable, Optional


def wait_until(condition: Callable[[], object], timeout: float = 5.0,
               what: Optional[str] = None, step: Optional[Callable[[], None]] = None):
    """Return ``condition()`` once truthy; call ``step`` between tries; fail at the deadline.

    ``step`` defaults to a 2 ms sleep; the ROS harness passes one executor spin instead.
    """
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {timeout} s waiting for {what or condition}')
        if step is None:
            time.sleep(0.002)
        else:
            step()
