"""TF of the kinematics node: the measured configuration as frames on /tf and /tf_static.

The tree, every name with ``frame_prefix`` in front (``arm1/`` -> ``arm1/cdsm_base``)::

    base_frame -> section_1 -> ... -> section_N    /tf: once per cable_lengths message
    section_N -> tip_frame (identity)              /tf_static: transient local, latched

``section_k`` is the no-twist frame at the end of section k (z along the backbone tangent),
given relative to ``section_{k-1}`` (``base_frame`` for k = 1): tf2 chains them to the same
poses as ``tip_pose`` and the section ends of ``backbone``. The tip is a fixed child of the
last section, like a URDF fixed joint: the end of section N *is* the tip, so the one
measured transform is not sent twice under two names, ``tip_frame`` keeps one parent, and a
tool frame can hang off ``tip_frame`` whatever the section count. That fixed part is the
only constant one and goes on ``/tf_static``, published again when the frames or the section
count change (a static listener keeps the latest transform per child frame).

QoS as tf2_ros's broadcasters: /tf reliable, volatile, depth 100; /tf_static reliable,
transient local, depth 1 (every static transform of the node in one message).

tf2_msgs is not among the ROS 2 wheels on PyPI: ``make setup`` builds it from its
definition (tools/build_tf2_msgs.sh). Where it cannot be imported, :func:`load_tf_message`
returns None and the node runs without TF.
"""

from __future__ import annotations

from typing import Any, Callable, List, Mapping, NamedTuple, Optional, Sequence, Tuple, Type

from geometry_msgs.msg import TransformStamped
import numpy as np
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header

from cdsm_ros.kinematics.pcc import arc_transform, Configuration
from cdsm_ros.ros.conversions import transforms_stamped

TF_TOPIC = '/tf'
TF_STATIC_TOPIC = '/tf_static'

#: tf2_ros's DynamicBroadcasterQoS.
TF_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
#: tf2_ros's StaticBroadcasterQoS: late subscribers get the latest static message.
TF_STATIC_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Section frame names before the prefix: ``section_1`` ... ``section_N``.
SECTION_FRAME = 'section_{k}'

#: What to do where tf2_msgs is missing, in the one warning the node logs.
NO_TF_HINT = ('tf2_msgs cannot be imported, so no TF is broadcast (publish_tf ignored); '
              '`make setup` builds it into the venv, a ROS install has ros-jazzy-tf2-msgs')


def load_tf_message() -> Optional[Type]:
    """Return the ``tf2_msgs/msg/TFMessage`` class, or None where tf2_msgs is missing."""
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError:
        return None
    return TFMessage


def section_frames(prefix: str, n_sections: int) -> List[str]:
    """Names of the section end frames: ``[prefix + 'section_1', ...]``, length n_sections."""
    return [prefix + SECTION_FRAME.format(k=k + 1) for k in range(n_sections)]


class FrameNames(NamedTuple):
    """Every frame id the kinematics node publishes, prefix included.

    Attributes
    ----------
    base : str
        ``frame_prefix + base_frame``: the frame of every output.
    tip : str
        ``frame_prefix + tip_frame``.
    sections : tuple of str, length n_sections
        ``frame_prefix + 'section_<k>'``, k = 1..n_sections.
    """

    base: str
    tip: str
    sections: Tuple[str, ...]

    @classmethod
    def from_params(cls, params: Mapping[str, object], n_sections: int) -> 'FrameNames':
        """Build from ``base_frame``, ``tip_frame`` and ``frame_prefix`` (default '')."""
        prefix = str(params.get('frame_prefix', ''))
        return cls(prefix + str(params['base_frame']), prefix + str(params['tip_frame']),
                   tuple(section_frames(prefix, n_sections)))


def frame_problem(name: str, value: object) -> Optional[str]:
    """Say what is wrong with one frame parameter on its own (None: nothing).

    ``base_frame`` and ``tip_frame`` must be non-empty and not ``section_1`` (always a
    section frame); ``frame_prefix`` may be empty. None may hold whitespace or start with
    '/' (tf2 refuses frame ids with a leading slash).
    """
    if not isinstance(value, str):
        return f'{name} must be a string, got {value!r}'
    if name != 'frame_prefix' and not value.strip():
        return f'{name} must be a non-empty string'
    if any(c.isspace() for c in value):
        return f'{name} = {value!r} must not contain whitespace'
    if value.startswith('/'):
        return f'{name} = {value!r} must not start with "/" (tf2 frame ids do not)'
    if name != 'frame_prefix' and value == SECTION_FRAME.format(k=1):
        return f'{name} = {value!r} is taken: frame ids must be distinct from section_<k>'
    return None


def frames_problem(params: Mapping[str, object], n_sections: int) -> Optional[str]:
    """Say what is wrong with the frame parameters together (None: nothing).

    Each must pass :func:`frame_problem`, and the base, tip and section frames must be
    distinct (a TF tree has no loops).
    """
    for name in ('base_frame', 'tip_frame', 'frame_prefix'):
        problem = frame_problem(name, params.get(name, ''))
        if problem:
            return problem
    frames = FrameNames.from_params(params, n_sections)
    names = [frames.base, frames.tip, *frames.sections]
    if len(set(names)) != len(names):
        return (f'frame ids must be distinct: base {frames.base!r}, tip {frames.tip!r}, '
                f'sections {list(frames.sections)}')
    return None


def section_tf(config: Configuration, header: Header,
               frames: FrameNames) -> List[TransformStamped]:
    """Build the /tf transforms of one configuration: base -> section_1 -> ... -> section_N.

    Parameters
    ----------
    config : Configuration
        Arc parameters of one robot state, each of shape (n_sections,).
    header : std_msgs/Header
        Its stamp goes on every transform.
    frames : FrameNames
        Frame ids (``len(frames.sections) == n_sections``).

    Returns
    -------
    list of geometry_msgs/TransformStamped, length n_sections
        Transform k is section k's arc, in metres, relative to the end of section k - 1.
    """
    relative = arc_transform(config.curvature, config.bending_plane, config.arc_length)
    parents = (frames.base,) + frames.sections[:-1]
    return transforms_stamped(relative, header, parents, frames.sections)


def static_tf(header: Header, frames: FrameNames) -> List[TransformStamped]:
    """Build the /tf_static transforms: ``tip_frame`` at the last section's end (identity)."""
    return transforms_stamped(np.eye(4)[None], header, [frames.sections[-1]], [frames.tip])


class TfBroadcaster:
    """Publishers of /tf and /tf_static for one node (tf2_ros's two broadcasters in one).

    Parameters
    ----------
    node : rclpy.node.Node
        Owner of the publishers.
    message_type : type
        ``tf2_msgs.msg.TFMessage`` (see :func:`load_tf_message`).
    on_matched : callable, optional
        Called when a /tf subscriber comes or goes (rclpy's matched event).
    """

    def __init__(self, node: Node, message_type: Type,
                 on_matched: Optional[Callable[[Any], None]] = None) -> None:
        self._node = node
        self._type = message_type
        events = PublisherEventCallbacks(matched=on_matched) if on_matched else None
        self._pub = node.create_publisher(message_type, TF_TOPIC, TF_QOS,
                                          event_callbacks=events)
        self._pub_static = node.create_publisher(message_type, TF_STATIC_TOPIC, TF_STATIC_QOS)

    @property
    def subscribed(self) -> bool:
        """True while /tf has a subscriber (a listener, RViz, a recorder)."""
        return self._pub.get_subscription_count() > 0

    def send(self, transforms: Sequence[TransformStamped]) -> None:
        """Publish ``transforms`` on /tf in one message."""
        self._pub.publish(self._type(transforms=list(transforms)))

    def send_static(self, transforms: Sequence[TransformStamped]) -> None:
        """Publish the node's whole static set ``transforms`` on /tf_static in one message.

        The topic keeps only the latest message (depth 1), so each call carries them all.
        """
        self._pub_static.publish(self._type(transforms=list(transforms)))

    def destroy(self) -> None:
        """Destroy both publishers (the latched static message goes with them)."""
        self._node.destroy_publisher(self._pub)
        self._node.destroy_publisher(self._pub_static)
