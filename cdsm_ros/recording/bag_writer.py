"""Write rosbag2 bags (metadata version 9, Jazzy) from serialized CDR messages, without ROS.

:class:`BagWriter` wraps ``rosbags.rosbag2.Writer`` and adds what a recorder needs:

- the storage file is ``<name>_0.mcap`` / ``<name>_0.db3``, the name ``ros2 bag record``
  uses and the only one ``ros2 bag reindex`` finds (rosbags itself writes ``<name>.mcap``);
- :meth:`BagWriter.flush` makes everything written so far durable (MCAP: the pending chunk
  goes to disk; sqlite3: the transaction is committed), so a crash loses at most one flush
  period and leaves a storage file that :func:`~cdsm_ros.recording.recover.recover_bag` or
  ``ros2 bag reindex`` can turn back into a bag;
- message definitions come from rosbags' typestore for ROS 2 Jazzy (every standard message).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Dict, Optional, Sequence, Union

from rosbags.interfaces import Connection, Qos, QosDurability, QosHistory, QosLiveliness
from rosbags.interfaces import QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.errors import WriterError
from rosbags.typesys import get_typestore, Stores

_log = logging.getLogger(__name__)

#: rosbag2 metadata version of ROS 2 Jazzy.
VERSION = 9
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
EXTENSIONS = {'mcap': '.mcap', 'sqlite3': '.db3'}

_TYPESTORE = None


def jazzy_typestore():
    """Return rosbags' typestore of ROS 2 Jazzy (built once)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def _time(ns: int) -> QosTime:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return QosTime(sec, nsec)


def make_qos(history: int = 1, depth: int = 10, reliability: int = 1, durability: int = 2,
             deadline_ns: int = 2 ** 63 - 1, lifespan_ns: int = 2 ** 63 - 1,
             liveliness: int = 1, liveliness_lease_duration_ns: int = 2 ** 63 - 1,
             avoid_ros_namespace_conventions: bool = False) -> Qos:
    """Build a rosbags QoS profile from rmw enum values and durations in nanoseconds.

    The enum values are rmw's (``rmw_qos_*_policy_t``), which rosbags' enums share. An
    infinite duration is ``2**63 - 1`` ns, written as ``{sec: 9223372036, nsec: 854775807}``
    as rosbag2 does.
    """
    return Qos(QosHistory(int(history)), int(depth), QosReliability(int(reliability)),
               QosDurability(int(durability)), _time(deadline_ns), _time(lifespan_ns),
               QosLiveliness(int(liveliness)), _time(liveliness_lease_duration_ns),
               bool(avoid_ros_namespace_conventions))


class BagWriter:
    """A rosbag2 bag being written from serialized messages.

    Parameters
    ----------
    path : str or pathlib.Path
        Bag directory; must not exist (rosbag2 and rosbags never overwrite).
    storage : str
        ``'mcap'`` (Jazzy's default) or ``'sqlite3'``.

    Raises
    ------
    ValueError
        Unknown storage, or the directory exists already.

    Examples
    --------
    >>> with BagWriter('trial', 'mcap') as bag:            # doctest: +SKIP
    ...     bag.add_topic('/tip_pose', 'geometry_msgs/msg/PoseStamped', [make_qos()])
    ...     bag.write('/tip_pose', stamp_ns, cdr_bytes)
    """

    def __init__(self, path: Union[str, Path], storage: str = 'mcap'):
        if storage not in STORAGES:
            raise ValueError(f'storage {storage!r} is not one of {sorted(STORAGES)}')
        self.path = Path(path)
        self.storage = storage
        if self.path.exists():
            raise ValueError(f'bag directory {self.path} exists already; rosbag2 bags are '
                             'never overwritten: choose another --output')
        self._writer = Writer(self.path, version=VERSION, storage_plugin=STORAGES[storage])
        self._connections: Dict[str, Connection] = {}
        self.counts: Dict[str, int] = {}
        self._open = False

    @property
    def storage_file(self) -> Path:
        """Path of the storage file, ``<dir>/<name>_0.mcap`` or ``.db3``."""
        return self.path / f'{self.path.name}_0{EXTENSIONS[self.storage]}'

    def open(self) -> 'BagWriter':  # noqa: A003  (the file-like verb, as in rosbags)
        """Create the bag directory and its storage file."""
        try:
            self._writer.open()
        except WriterError as exc:
            raise ValueError(f'cannot create bag {self.path}: {exc}') from None
        self._rename_storage()
        self._open = True
        return self

    def _rename_storage(self) -> None:
        # rosbags names the file '<name>.<ext>'; ros2 bag reindex only finds '<name>_<N>.<ext>'.
        # Rename right after creation (nothing but the header written yet) and point the
        # storage at the new name, which is what close() then writes into metadata.yaml.
        storage = self._writer.storage
        old, new = Path(storage.path), self.storage_file
        if self.storage == 'mcap':
            os.rename(old, new)          # the open file handle follows the rename (POSIX)
            storage.path = new
        else:
            # sqlite keeps its journal next to the file name: reopen under the new name.
            storage.conn.commit()
            storage.conn.close()
            os.rename(old, new)
            import sqlite3
            # A URI, percent-encoded: a path with ?, # or % stays one path.
            storage.conn = sqlite3.connect(Path(new).resolve().as_uri(), uri=True)
            storage.cursor = storage.conn.cursor()
            storage.path = new

    def __enter__(self) -> 'BagWriter':
        return self.open()

    def __exit__(self, *exc_info) -> None:
        self.close()

    @property
    def topics(self) -> Dict[str, str]:
        """Topic -> type of every registered topic."""
        return {t: c.msgtype for t, c in self._connections.items()}

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = ()) -> None:
        """Register a topic (before writing to it).

        Parameters
        ----------
        topic : str
            Fully qualified topic name (``/tip_pose``).
        msgtype : str
            ``pkg/msg/Type``; must be in the Jazzy typestore (standard interfaces).
        offered_qos : sequence of Qos
            QoS profiles of the publishers (``offered_qos_profiles`` in metadata.yaml).

        Raises
        ------
        ValueError
            Bag not open, topic registered twice or a type the typestore does not know.
        """
        if not self._open:
            raise ValueError(f'bag {self.path} is not open')
        if topic in self._connections:
            raise ValueError(f'topic {topic} is registered already in bag {self.path}')
        store = jazzy_typestore()
        if msgtype not in store.fielddefs:
            raise ValueError(f'topic {topic}: type {msgtype!r} is not a ROS 2 Jazzy standard '
                             'message known to rosbags; it cannot be recorded')
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=store, serialization_format='cdr',
            offered_qos_profiles=list(offered_qos))
        self.counts[topic] = 0

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Write one serialized (CDR) message with its bag timestamp [ns since the epoch]."""
        self._writer.write(self._connections[topic], int(timestamp_ns), data)
        self.counts[topic] += 1

    def flush(self) -> None:
        """Make every message written so far durable in the storage file."""
        if not self._open:
            return
        storage = self._writer.storage
        if self.storage == 'mcap':
            if storage.chunk.bio.tell():
                storage.close_chunk()
            storage.bio.flush()
            os.fsync(storage.bio.fileno())
        else:
            storage.conn.commit()

    def close(self) -> Optional[Path]:
        """Finish the storage file and write metadata.yaml; return the bag path (idempotent)."""
        if not self._open:
            return None
        self._open = False
        self._writer.close()
        _log.info('bag %s closed: %d messages on %d topics', self.path,
                  sum(self.counts.values()), len(self.counts))
        return self.path

    @property
    def is_open(self) -> bool:
        """True between :meth:`open` and :meth:`close`."""
        return self._open
