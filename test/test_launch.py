"""launch/cdsm.launch.py under launch_testing: the nodes come up, publish, the tip is right.

Needs ``launch_testing`` and ``launch_ros`` (a ROS 2 install); the PyPI venv has neither, so
there the module is skipped. The launch test itself is :func:`generate_test_description`
with the test cases below it, run by launch_testing's runner in either of two ways:

- ``pytest test/test_launch.py``: :func:`test_the_launch_file` runs it. launch_testing's
  own pytest plugin is switched off in setup.cfg (launch_testing 3.4 of Jazzy declares a
  hook argument that pytest 9 no longer has, so with it loaded pytest stops at start-up);
- ``PYTHONPATH=test launch_test test/test_launch.py``: launch_testing's command line.

The nodes get the environment of the test: conftest.py's private ``ROS_DOMAIN_ID`` and
loopback-only discovery under pytest.
"""

from pathlib import Path
import sys
import unittest

from geometry_msgs.msg import PoseStamped
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from waits import wait_until

from cdsm_ros.topics import SUITE_TOPICS

# Not in the PyPI venv: the whole module is skipped there.
pytest.importorskip('launch_ros')
launch = pytest.importorskip('launch')
sources = pytest.importorskip('launch.launch_description_sources')
launch_testing = pytest.importorskip('launch_testing')
testing_actions = pytest.importorskip('launch_testing.actions')
testing_asserts = pytest.importorskip('launch_testing.asserts')
testing_loader = pytest.importorskip('launch_testing.loader')
testing_runner = pytest.importorskip('launch_testing.test_runner')

LAUNCH_FILE = Path(__file__).resolve().parent.parent / 'launch' / 'cdsm.launch.py'
NODES = {'/actuator_node', '/kinematics_node', '/workspace_node', '/tip_controller'}
# What the three nodes publish (the command and trial topics are only subscribed to here).
PUBLISHED = {'/' + t.lstrip('/'): SUITE_TOPICS[t] for t in (
    'motor_states', 'cable_lengths', 'tip_pose', 'backbone', 'configuration', 'markers',
    'workspace/points', 'workspace/markers', '/diagnostics', 'tip_target_error')}
SUBSCRIBED = {'/motor_commands', '/cable_length_commands', '/tip_target', '/tip_pose_target'}
#: Start-up of four processes (imports, DDS discovery) on a loaded 2-core machine [s].
TIMEOUT = 120.0
#: config/cdsm.yaml: every motor starts at its zero angle, every cable at its rest length [m].
REST_LENGTH = 0.085


def generate_test_description():
    """Launch the suite as ``ros2 launch cdsm_ros cdsm.launch.py`` does, defaults only."""
    return launch.LaunchDescription([
        launch.actions.IncludeLaunchDescription(
            sources.PythonLaunchDescriptionSource(str(LAUNCH_FILE))),
        testing_actions.ReadyToTest(),
    ]), {}


class TestTheSuiteRuns(unittest.TestCase):
    """While the launch runs: a probe node in a context of its own looks at the graph."""

    __test__ = False    # pytest: only through launch_testing's runner

    @classmethod
    def setUpClass(cls):
        cls.context = Context()
        rclpy.init(context=cls.context)
        cls.node = rclpy.create_node('launch_test_probe', context=cls.context)
        cls.executor = SingleThreadedExecutor(context=cls.context)
        cls.executor.add_node(cls.node)

    @classmethod
    def tearDownClass(cls):
        cls.executor.remove_node(cls.node)
        cls.node.destroy_node()
        cls.executor.shutdown()
        rclpy.try_shutdown(context=cls.context)

    def spin_until(self, condition, what):
        return wait_until(condition, TIMEOUT, what,
                          step=lambda: self.executor.spin_once(timeout_sec=0.05))

    def test_the_nodes_are_up(self):
        def names():
            return {ns.rstrip('/') + '/' + name
                    for name, ns in self.node.get_node_names_and_namespaces()}
        self.spin_until(lambda: NODES <= names(), f'the nodes {sorted(NODES)}')

    def test_the_topics_are_published_and_subscribed(self):
        def missing():
            types = dict(self.node.get_topic_names_and_types())
            wrong = {t for t, ty in PUBLISHED.items()
                     if ty not in types.get(t, []) or not self.node.count_publishers(t)}
            return wrong | {t for t in SUBSCRIBED if not self.node.count_subscribers(t)}
        self.spin_until(lambda: not missing(), 'every topic of the suite')

    def test_one_tip_pose_is_the_straight_robot(self):
        poses, lengths = [], []
        self.node.create_subscription(PoseStamped, '/tip_pose', poses.append, 10)
        self.node.create_subscription(JointState, '/cable_lengths', lengths.append, 10)
        self.spin_until(lambda: poses and lengths, 'a tip pose and the cable lengths')
        self.assertEqual(list(lengths[-1].position), [REST_LENGTH] * 3)
        pose = poses[-1]
        self.assertEqual(pose.header.frame_id, 'cdsm_base')
        p, q = pose.pose.position, pose.pose.orientation
        # Equal cables: a straight backbone, the tip at (0, 0, L), not rotated.
        for got, want in ((p.x, 0.0), (p.y, 0.0), (p.z, REST_LENGTH), (q.x, 0.0), (q.y, 0.0),
                          (q.z, 0.0), (abs(q.w), 1.0)):
            self.assertAlmostEqual(got, want, delta=1e-12)


@launch_testing.post_shutdown_test()
class TestTheSuiteStops(unittest.TestCase):
    """After the launch is shut down (SIGINT to every node)."""

    __test__ = False

    def test_every_node_exits_cleanly(self, proc_info):
        testing_asserts.assertExitCodes(proc_info)


def test_the_launch_file():
    """Run this module's launch test with launch_testing's runner (under plain pytest)."""
    tests = testing_loader.LoadTestsFromPythonModule(sys.modules[__name__], name=__name__)
    runner = testing_runner.LaunchTestRunner(tests, launch_file_arguments=[])
    runner.validate()
    results = runner.run()
    failures = [f'{case.id()}:\n{text}' for result in results.values()
                for case, text in result.errors + result.failures]
    assert failures == [] and all(r.wasSuccessful() for r in results.values()), \
        '\n'.join(failures) or 'the launch ended before its tests (see the output above)'
