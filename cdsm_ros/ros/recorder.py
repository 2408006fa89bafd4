"""The recorder node: raw (CDR) subscriptions to the suite's topics, written to a rosbag2 bag.

``ros2 bag record`` without rosbag2. Publishers of the requested topics are found through the
ROS graph (type, offered QoS and type hash of each). Each topic is subscribed as soon as its
first publisher is discovered: the graph is rescanned every ``fast_discovery_period`` during
the first ``fast_discovery_time`` seconds, then every ``discovery_period``. The bag
timestamp of a message is its receive time on the node's clock (as rosbag2 does), so
``use_sim_time`` is honoured. The bag is flushed every
``flush_period`` seconds, so a crash loses at most that much (see
:mod:`cdsm_ros.recording.recover`).

Parameters: ``output`` (bag directory), ``storage`` (mcap | sqlite3), ``topics`` (names,
relative ones resolved in the node's namespace), ``discovery_period`` [s],
``fast_discovery_period`` [s], ``fast_discovery_time`` [s], ``flush_period`` [s].
"""

from __future__ import annotations

import importlib
import time
from typing import Dict, List, Optional, Sequence

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from cdsm_ros.params import RECORDER
from cdsm_ros.recording import BagWriter, make_qos
from cdsm_ros.ros.node_support import spec_parameter_docs
from cdsm_ros.ros.parameters import declare_spec
from cdsm_ros.ros.runtime import run


def message_class(type_name: str):
    """Import the Python class of ``pkg/msg/Type``."""
    pkg, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def bag_qos(profile: QoSProfile):
    """Convert an rclpy QoS profile (from the graph) to the bag's QoS record."""
    return make_qos(
        profile.history.value, profile.depth, profile.reliability.value,
        profile.durability.value, profile.deadline.nanoseconds, profile.lifespan.nanoseconds,
        profile.liveliness.value, profile.liveliness_lease_duration.nanoseconds,
        profile.avoid_ros_namespace_conventions)


def type_hash(infos) -> Optional[str]:
    """Return the RIHS01 type hash the publishers announce, or None if absent or disagreeing.

    rosbag2 writes it as the channel's ``topic_type_hash`` (``RIHS01_<64 hex>``).
    """
    hashes = {str(i.topic_type_hash) for i in infos} - {'INVALID'}
    return hashes.pop() if len(hashes) == 1 else None


def subscription_qos(offered: Sequence[QoSProfile], depth: int = 100) -> QoSProfile:
    """Return a QoS compatible with every offered profile (as ``ros2 bag record`` does).

    Reliable only if every publisher is reliable (a reliable reader never matches a
    best-effort writer); transient-local only if every publisher offers it (to get latched
    messages without refusing volatile writers).
    """
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    latched = bool(offered) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                    for p in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class Recorder(Node):
    """Record topics to a bag (see the module docstring).

    Parameters
    ----------
    output : str
        Bag directory (must not exist). Also the ``output`` parameter's default.
    topics : sequence of str, optional
        Topics to record (default: :data:`cdsm_ros.topics.SUITE_TOPICS`).
    storage : str
        ``'mcap'`` or ``'sqlite3'``.
    node_name : str
        ROS node name.
    **kwargs
        Passed to ``rclpy.node.Node`` (``context=``, ``parameter_overrides=``...).

    Raises
    ------
    ValueError
        Bad parameters or an existing output directory.
    """

    def __init__(self, output: str = 'cdsm_bag', topics: Optional[Sequence[str]] = None,
                 storage: str = 'mcap', node_name: str = 'recorder', **kwargs):
        super().__init__(node_name, **kwargs)
        self._bag: Optional[BagWriter] = None
        self._final_counts: Dict[str, int] = {}
        try:
            self._setup(output, topics, storage)
        except Exception:
            # Nothing half-open stays behind a failed start.
            if self._bag is not None:
                self._bag.close()
                self._bag = None
            super().destroy_node()
            raise

    def _setup(self, output: str, topics: Optional[Sequence[str]], storage: str) -> None:
        # The constructor's arguments are this node's defaults of the first three.
        given = {'output': str(output), 'storage': storage}
        if topics:
            given['topics'] = list(topics)
        own = declare_spec(self, RECORDER, defaults=given)
        output, storage, names = own['output'], own['storage'], own['topics']
        discovery, fast = own['discovery_period'], own['fast_discovery_period']
        self._fast_until = time.monotonic() + own['fast_discovery_time']
        self._discovery_period = discovery
        flush = own['flush_period']
        self.topics: List[str] = [self.resolve_topic_name(t) for t in names]
        self._bag = BagWriter(output, storage).open()
        self._subs: Dict[str, object] = {}
        self._refused: Dict[str, str] = {}
        #: ``time.monotonic()`` when the first message was written (None: none yet).
        self.first_message_time: Optional[float] = None
        self._discover_timer = self.create_timer(min(fast, discovery), self._on_discovery)
        self._flush_timer = self.create_timer(flush, self._bag.flush)
        self.discover()
        self.get_logger().info(f'recording {len(self.topics)} topic(s) to {output} ({storage})')

    @property
    def bag(self) -> Optional[BagWriter]:
        """The bag being written (None after :meth:`close`)."""
        return self._bag

    @property
    def counts(self) -> Dict[str, int]:
        """Messages written per subscribed topic (kept after :meth:`close`)."""
        return dict(self._bag.counts) if self._bag else dict(self._final_counts)

    @property
    def subscribed(self) -> List[str]:
        """Topics with a subscription (their publishers were found)."""
        return list(self._subs)

    def missing(self) -> List[str]:
        """List the requested topics that have publishers but no subscription yet."""
        return [t for t in self.topics if t not in self._subs and t not in self._refused
                and self.get_publishers_info_by_topic(t)]

    def _on_discovery(self) -> None:
        self.discover()
        if self._fast_until is not None and time.monotonic() >= self._fast_until:
            self._fast_until = None         # the start is over: the steady period from now on
            self.destroy_timer(self._discover_timer)
            self._discover_timer = self.create_timer(self._discovery_period, self.discover)

    def discover(self) -> None:
        """Subscribe to every requested topic that has publishers now (idempotent)."""
        if self._bag is None:
            return
        wanted = [t for t in self.topics if t not in self._subs and t not in self._refused]
        if not wanted:
            return
        present = {name for name, _ in self.get_topic_names_and_types()}
        for topic in wanted:
            if topic not in present:
                continue
            infos = list(self.get_publishers_info_by_topic(topic))
            if not infos:
                continue
            types = sorted({i.topic_type for i in infos})
            if len(types) != 1:
                self._refuse(topic, f'publishers disagree on the type: {types}')
                continue
            try:
                msg_class = message_class(types[0])
                self._bag.add_topic(topic, types[0], [bag_qos(i.qos_profile) for i in infos],
                                    type_hash=type_hash(infos))
            except (ImportError, AttributeError, ValueError) as exc:
                self._refuse(topic, str(exc))
                continue
            qos = subscription_qos([i.qos_profile for i in infos])
            self._subs[topic] = self.create_subscription(
                msg_class, topic, lambda data, t=topic: self._on_message(t, data), qos,
                raw=True)
            self.get_logger().debug(f'recording {topic} [{types[0]}]')

    def _refuse(self, topic: str, reason: str) -> None:
        self._refused[topic] = reason
        self.get_logger().warning(f'not recording {topic}: {reason}')

    def _on_message(self, topic: str, data: bytes) -> None:
        if self._bag is not None:
            self._bag.write(topic, self.get_clock().now().nanoseconds, data)
            if self.first_message_time is None:
                self.first_message_time = time.monotonic()

    def close(self):
        """Stop recording and close the bag (metadata.yaml written); return its path."""
        bag, self._bag = self._bag, None
        if bag is not None:
            self._final_counts = dict(bag.counts)
        for sub in self._subs.values():
            self.destroy_subscription(sub)
        self._subs.clear()
        for timer in (self._discover_timer, self._flush_timer):
            self.destroy_timer(timer)
        return bag.close() if bag is not None else None

    def destroy_node(self):
        """Close the bag, then destroy the node."""
        if getattr(self, '_bag', None) is not None:
            self.close()
        return super().destroy_node()


#: The parameters as the node declares them by default, for ``recorder --help``.
HELP_PARAMETERS = {'recorder': spec_parameter_docs(RECORDER)}


def main(args: Optional[List[str]] = None) -> int:
    """Run the recorder node (``--ros-args -p output:=DIR``)."""
    return run([Recorder], args)
