"""The paper table's runner: its subscriptions are dropped safely while its executor spins."""

import sys
import threading
import time

from geometry_msgs.msg import PoseStamped
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from waits import wait_until

from cdsm_ros import topics
from cdsm_ros.ros.paper_run import PaperTableRunner

ROUNDS = 30


def test_finish_from_the_table_thread_never_breaks_the_runners_executor():
    """`cdsm run` ended with "cannot use Destroyable because destruction was requested".

    The table's thread dropped the runner's subscriptions while the runner's executor (its
    own thread) was adding their event handlers to its wait set: rclpy raised in that thread
    and the suite stopped (1 run in about 18 here).
    """
    context = Context()
    rclpy.init(context=context)
    switch = sys.getswitchinterval()
    sys.setswitchinterval(0.0001)   # threads interleave often (an actuation stack shortens it)
    stop = threading.Event()
    feeding = threading.Thread(target=lambda: None)
    try:
        feeder = rclpy.create_node('feeder', context=context)
        lengths = feeder.create_publisher(JointState, topics.CABLE_LENGTHS, 10)
        tips = feeder.create_publisher(PoseStamped, topics.TIP_POSE, 10)

        def feed():
            while not stop.is_set():
                lengths.publish(JointState())
                tips.publish(PoseStamped())
                time.sleep(0.0005)
        feeding = threading.Thread(target=feed, daemon=True)
        feeding.start()
        failures = []
        for _ in range(ROUNDS):
            runner = PaperTableRunner(['cable_1', 'cable_2', 'cable_3'], context=context)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(runner)
            done = threading.Event()

            def spin(executor=executor, done=done):
                try:
                    while not done.is_set():
                        executor.spin_once(timeout_sec=0.01)
                except Exception as exc:  # noqa: B902 - what the suite's thread would raise
                    failures.append(repr(exc))
            thread = threading.Thread(target=spin)
            thread.start()
            try:
                wait_until(lambda r=runner: r.count_publishers(topics.TIP_POSE) > 0, 10.0,
                           'the feeder discovered')
                runner.finish()                         # from this thread, as the table's
                wait_until(lambda r=runner: not r.get_subscriptions_info_by_topic(
                    topics.CABLE_LENGTHS) or failures, 10.0, 'the subscriptions dropped')
            finally:                # a wait that timed out must not leave the spin running
                done.set()
                thread.join()
                executor.shutdown()
                runner.destroy_node()
            if failures:
                break
        assert failures == []
    finally:
        stop.set()
        if feeding.is_alive():
            feeding.join()                  # no publish after the context's shutdown
        sys.setswitchinterval(switch)
        rclpy.shutdown(context=context)
