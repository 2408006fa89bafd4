"""Test session set-up: an isolated ROS 2 domain on loopback, and the venv's ament index."""

import os
from pathlib import Path
import random
import sys

# Before rclpy is imported anywhere: each pytest run gets its own domain so that runs on one
# machine never see each other, and discovery stays on loopback.
os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 101))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('AMENT_PREFIX_PATH', str(Path(sys.prefix)))
os.environ.setdefault('MPLBACKEND', 'Agg')

REPO = Path(__file__).resolve().parent.parent
DEFAULT_PARAMS = REPO / 'config' / 'cdsm.yaml'


import pytest  # noqa: E402  (after the environment above is set)


@pytest.fixture
def ros():
    """Give the test a fresh rclpy context with an executor; tear it down after."""
    from ros_harness import RosHarness
    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()
