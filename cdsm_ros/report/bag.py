"""Read a rosbag2 bag (``cdsm record`` or ``ros2 bag record``) into memory, refusing bad ones."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Optional, Union

from rosbags.highlevel import AnyReader
import yaml

from cdsm_ros.recording import jazzy_typestore
from cdsm_ros.topics import SUITE_TOPICS


@dataclass
class TopicMessages:
    """Every message of one topic.

    Attributes
    ----------
    topic, msgtype : str
        Fully qualified name and ``pkg/msg/Type``.
    times : list of int
        Bag (receive) timestamps [ns since the epoch], in order.
    messages : list
        Deserialized messages (rosbags dataclasses, same fields as the ROS messages).
    """

    topic: str
    msgtype: str
    times: List[int]
    messages: List[Any]


@dataclass
class BagData:
    """A whole bag: its path, storage, time range and messages per topic."""

    path: Path
    storage: str
    start_ns: int
    end_ns: int
    topics: Dict[str, TopicMessages]

    @property
    def duration(self) -> float:
        """Seconds from the first to the last message."""
        return max(0, self.end_ns - self.start_ns) * 1e-9

    def find(self, name: str) -> Optional[TopicMessages]:
        """Return the topic whose name is ``name`` relative to any namespace, or None.

        ``'motor_states'`` matches ``/motor_states`` and ``/robot_1/motor_states``; the
        shortest match wins. A topic that is another, longer suite topic in a namespace is no
        match: ``'markers'`` does not match ``/workspace/markers`` (that is
        ``workspace/markers``). An absolute ``name`` must match exactly.
        """
        if name.startswith('/'):
            return self.topics.get(name)
        longer = [t for t in SUITE_TOPICS
                  if not t.startswith('/') and t != name and t.endswith('/' + name)]
        hits = [t for t in self.topics
                if (t == '/' + name or t.endswith('/' + name))
                and not any(t == '/' + other or t.endswith('/' + other) for other in longer)]
        return self.topics[min(hits, key=len)] if hits else None


def read_bag(path: Union[str, Path]) -> BagData:
    """Read every message of a bag.

    Parameters
    ----------
    path : str or pathlib.Path
        The bag directory (with metadata.yaml).

    Raises
    ------
    ValueError
        Naming the path and the problem: missing, not a directory, no metadata.yaml (with how
        to recover a crashed recording), unreadable or corrupt.
    """
    path = Path(path)
    if not path.exists():
        raise ValueError(f'bag {path} does not exist')
    if not path.is_dir():
        raise ValueError(f'bag {path} is not a directory (a rosbag2 bag is a directory with '
                         'metadata.yaml and its storage files)')
    if not (path / 'metadata.yaml').is_file():
        storage = sorted(p.name for p in path.iterdir() if p.suffix in ('.mcap', '.db3'))
        hint = (f' but has storage file(s) {storage}: a recording that did not close; '
                f'recover it with "cdsm record --recover {path}" or "ros2 bag reindex {path}"'
                if storage else '')
        raise ValueError(f'bag {path} has no metadata.yaml{hint}')
    try:
        info = yaml.safe_load((path / 'metadata.yaml').read_text(encoding='utf-8'))
        storage = str(info['rosbag2_bagfile_information']['storage_identifier'])
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise ValueError(f'bag {path}: metadata.yaml is not rosbag2 metadata: '
                         f'{type(exc).__name__}: {exc}') from None
    topics: Dict[str, TopicMessages] = {}
    try:
        with AnyReader([path], default_typestore=jazzy_typestore()) as reader:
            for conn in reader.connections:
                topics.setdefault(conn.topic, TopicMessages(conn.topic, conn.msgtype, [], []))
            for conn, stamp, raw in reader.messages():
                entry = topics[conn.topic]
                entry.times.append(int(stamp))
                entry.messages.append(reader.deserialize(raw, conn.msgtype))
            start, end = reader.start_time, reader.end_time
    except Exception as exc:   # noqa: B902  rosbags raises many kinds on a corrupt bag
        raise ValueError(f'bag {path} cannot be read: {type(exc).__name__}: {exc}') from None
    count = sum(len(t.times) for t in topics.values())
    if count == 0:
        start = end = 0
    return BagData(path, storage, int(start), int(end), topics)


def header_stamp(msg: Any) -> Optional[int]:
    """Header stamp [ns] of a message that has one, else None."""
    header = getattr(msg, 'header', None)
    if header is None:
        return None
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
