"""Write rosbag2 bags (metadata version 9, Jazzy) from serialized CDR messages, without ROS.

:class:`BagWriter` wraps ``rosbags.rosbag2.Writer`` and adds what a recorder needs:

- the storage file is ``<name>_0.mcap`` / ``<name>_0.db3``, the name ``ros2 bag record``
  uses and the only one ``ros2 bag reindex`` finds (rosbags itself writes ``<name>.mcap``);
- :meth:`BagWriter.flush` makes everything written so far durable (MCAP: the pending chunk
  goes to disk; sqlite3: the transaction is committed), so a crash loses at most one flush
  period and leaves a storage file that :func:`~cdsm_ros.recording.recover.recover_bag` or
  ``ros2 bag reindex`` can turn back into a bag;
- :meth:`BagWriter.flush` never closes an MCAP chunk without a message: rosbag2's MCAP
  reader (Jazzy) refuses a whole file whose first chunk has no message index (``cannot read
  MCAP in time order with no message indexes``). Schema and channel records of topics that
  have no message yet go into the data section outside any chunk instead (valid MCAP);
- MCAP channels carry ``offered_qos_profiles`` and ``topic_type_hash`` (RIHS01) metadata and
  metadata.yaml says ``ros_distro: jazzy``, as rosbag2 writes them;
- message definitions come from rosbags' typestore for ROS 2 Jazzy (every standard message),
  or are given (a recovered bag keeps the definitions of its source).

Every use of rosbags' private writer internals (rosbags 0.11) is in :class:`_RosbagsStorage`.
"""

from __future__ import annotations

from io import BytesIO
import logging
import os
from pathlib import Path
import sqlite3
from typing import Dict, Optional, Sequence, Union

from rosbags.interfaces import Connection, Qos, QosDurability, QosHistory, QosLiveliness
from rosbags.interfaces import QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.errors import WriterError
from rosbags.typesys import get_typestore, Stores

_log = logging.getLogger(__name__)

#: rosbag2 metadata version of ROS 2 Jazzy.
VERSION = 9
#: What rosbag2 writes as ``ros_distro`` (rosbags writes ``rosbags``).
ROS_DISTRO = 'jazzy'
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
        self._storage: Optional[_RosbagsStorage] = None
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
        self._storage = _RosbagsStorage(self._writer, self.storage)
        self._storage.rename(self.storage_file)
        self._open = True
        return self

    def __enter__(self) -> 'BagWriter':
        return self.open()

    def __exit__(self, *exc_info) -> None:
        self.close()

    @property
    def topics(self) -> Dict[str, str]:
        """Topic -> type of every registered topic."""
        return {t: c.msgtype for t, c in self._connections.items()}

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = (),
                  type_hash: Optional[str] = None, msgdef: Optional[str] = None) -> None:
        """Register a topic (before writing to it).

        Parameters
        ----------
        topic : str
            Fully qualified topic name (``/tip_pose``).
        msgtype : str
            ``pkg/msg/Type``; must be in the Jazzy typestore (standard interfaces) unless
            ``msgdef`` and ``type_hash`` are given.
        offered_qos : sequence of Qos
            QoS profiles of the publishers (``offered_qos_profiles`` in metadata.yaml).
        type_hash : str, optional
            RIHS01 type hash (``RIHS01_<64 hex>``, what the publishers announce); default the
            typestore's hash of ``msgtype`` (the same for every standard Jazzy message).
        msgdef : str, optional
            Message definition as rosbag2 stores it (``ros2msg`` text with its dependencies,
            or ``ros2idl``); default the typestore's.

        Raises
        ------
        ValueError
            Bag not open, topic registered twice or a type the typestore does not know (and
            no definition with a hash given).
        """
        if not self._open:
            raise ValueError(f'bag {self.path} is not open')
        if topic in self._connections:
            raise ValueError(f'topic {topic} is registered already in bag {self.path}')
        store = jazzy_typestore()
        known = msgtype in store.fielddefs
        if not known and not (msgdef and type_hash):
            raise ValueError(f'topic {topic}: type {msgtype!r} is not a ROS 2 Jazzy standard '
                             'message known to rosbags; it cannot be recorded')
        if not msgdef:
            msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
        if not type_hash:
            type_hash = store.hash_rihs01(msgtype)
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, msgdef=msgdef, rihs01=type_hash, serialization_format='cdr',
            offered_qos_profiles=list(offered_qos))
        self.counts[topic] = 0

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Write one serialized (CDR) message with its bag timestamp [ns since the epoch]."""
        self._writer.write(self._connections[topic], int(timestamp_ns), data)
        self.counts[topic] += 1

    def flush(self) -> None:
        """Make every message written so far durable in the storage file.

        MCAP: the pending chunk is closed only when it holds a message (a chunk without one
        would have no message index); the records of topics without messages yet are
        written outside any chunk. sqlite3: the transaction is committed.
        """
        if self._open:
            self._storage.flush()

    def close(self) -> Optional[Path]:
        """Finish the storage file and write metadata.yaml; return the bag path (idempotent)."""
        if not self._open:
            return None
        self._open = False
        self._writer.close()
        _set_ros_distro(self.path / 'metadata.yaml')
        _log.info('bag %s closed: %d messages on %d topics', self.path,
                  sum(self.counts.values()), len(self.counts))
        return self.path

    @property
    def is_open(self) -> bool:
        """True between :meth:`open` and :meth:`close`."""
        return self._open


def _fix_distro(text: str) -> str:
    return text.replace('ros_distro: rosbags', f'ros_distro: {ROS_DISTRO}')


def _set_ros_distro(metadata_yaml: Path) -> None:
    text = metadata_yaml.read_text(encoding='utf-8')
    fixed = _fix_distro(text)
    if fixed != text:
        tmp = metadata_yaml.with_suffix('.yaml.tmp')
        tmp.write_text(fixed, encoding='utf-8')
        tmp.replace(metadata_yaml)


class _RosbagsStorage:
    """Every use of the private internals of rosbags' storage writers (rosbags 0.11.x).

    - the storage file is renamed right after creation;
    - MCAP: :meth:`flush` closes the pending chunk only when it holds a message, and moves
      the records of a message-less pending chunk (schemas, channels) into the data section
      outside any chunk, also at close; channels get rosbag2's ``topic_type_hash`` metadata;
    - both: the ``ros_distro`` stored inside the file is rosbag2's, not ``rosbags``.
    """

    def __init__(self, writer: Writer, kind: str):
        self.kind = kind
        self.storage = writer.storage
        original_close = self.storage.close

        def close(version: int, metadata: str) -> None:
            if self.kind == 'mcap':
                self._move_message_less_chunk()
            original_close(version, _fix_distro(metadata))

        self.storage.close = close
        if kind == 'mcap':
            self.storage.add_connection = self._add_mcap_connection
        else:
            self.storage.cursor.execute('UPDATE schema SET ros_distro = ?', (ROS_DISTRO,))

    def rename(self, new: Path) -> None:
        # rosbags names the file '<name>.<ext>'; ros2 bag reindex only finds
        # '<name>_<N>.<ext>'. Renamed right after creation (nothing but the header written
        # yet); the storage's path is what close() then writes into metadata.yaml.
        storage = self.storage
        old = Path(storage.path)
        if self.kind == 'mcap':
            os.rename(old, new)          # the open file handle follows the rename (POSIX)
        else:
            # sqlite keeps its journal next to the file name: reopen under the new name.
            storage.conn.commit()
            storage.conn.close()
            os.rename(old, new)
            # A URI, percent-encoded: a path with ?, # or % stays one path.
            storage.conn = sqlite3.connect(Path(new).resolve().as_uri(), uri=True)
            storage.cursor = storage.conn.cursor()
        storage.path = new

    def flush(self) -> None:
        storage = self.storage
        if self.kind != 'mcap':
            storage.conn.commit()
            return
        if storage.chunk.msgs:
            storage.close_chunk()
        else:
            self._move_message_less_chunk()
        storage.bio.flush()
        os.fsync(storage.bio.fileno())

    def _move_message_less_chunk(self) -> None:
        # Only schema and channel records are in a pending chunk without messages: they are
        # valid records of the data section outside chunks.
        chunk = self.storage.chunk
        if chunk.bio.tell() and not chunk.msgs:
            self.storage.bio.write(chunk.bio.getvalue())
            chunk.bio.seek(0)
            chunk.bio.truncate()

    def _add_mcap_connection(self, connection, offered_qos_profiles: str) -> None:
        # rosbags' McapWriter.add_connection, with rosbag2's second channel metadata key.
        from rosbags.rosbag2.storage_mcap import Channel, write_channel, write_string
        storage = self.storage
        metadata = BytesIO()
        for key, value in (('offered_qos_profiles', offered_qos_profiles),
                           ('topic_type_hash', connection.digest or '')):
            write_string(metadata, key)
            write_string(metadata, value)
        storage.channels.append(Channel(
            connection.id, connection.msgtype, connection.topic,
            connection.ext.serialization_format, metadata.getvalue()))
        storage.channel_stats[connection.id] = 0
        write_channel(storage.chunk.bio, storage.channels[-1], storage.schemas)
