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

Every use of rosbags' private internals is in :mod:`cdsm_ros.recording.rosbags_internals`,
which refuses a rosbags release it does not know (:class:`BagWriter` checks on creation).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Dict, Final, Optional, Sequence, TYPE_CHECKING, Union

from rosbags.interfaces import Connection, Qos, QosDurability, QosHistory, QosLiveliness
from rosbags.interfaces import QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.typesys import get_typestore, Stores

from cdsm_ros.recording.rosbags_internals import check_version, fix_distro, RosbagsStorage

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

_log = logging.getLogger(__name__)

#: rosbag2 metadata version of ROS 2 Jazzy.
VERSION: Final = 9
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
EXTENSIONS = {'mcap': '.mcap', 'sqlite3': '.db3'}

_TYPESTORE: Optional[Typestore] = None


def jazzy_typestore() -> Typestore:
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
    cdsm_ros.recording.rosbags_internals.RosbagsVersionError
        The installed rosbags is not a supported release.

    Examples
    --------
    >>> with BagWriter('trial', 'mcap') as bag:            # doctest: +SKIP
    ...     bag.add_topic('/tip_pose', 'geometry_msgs/msg/PoseStamped', [make_qos()])
    ...     bag.write('/tip_pose', stamp_ns, cdr_bytes)
    """

    def __init__(self, path: Union[str, Path], storage: str = 'mcap'):
        if storage not in STORAGES:
            raise ValueError(f'storage {storage!r} is not one of {sorted(STORAGES)}')
        check_version()     # before anything is created on disk
        self.path = Path(path)
        self.storage = storage
        if self.path.exists():
            raise ValueError(f'bag directory {self.path} exists already; rosbag2 bags are '
                             'never overwritten: choose another --output')
        self._writer = Writer(self.path, version=VERSION, storage_plugin=STORAGES[storage])
        self._connections: Dict[str, Connection] = {}
        self.counts: Dict[str, int] = {}
        self._storage: Optional[RosbagsStorage] = None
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
        self._storage = RosbagsStorage(self._writer, self.storage)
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
        if self._storage is not None and self._open:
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


def _set_ros_distro(metadata_yaml: Path) -> None:
    text = metadata_yaml.read_text(encoding='utf-8')
    fixed = fix_distro(text)
    if fixed != text:
        tmp = metadata_yaml.with_suffix('.yaml.tmp')
        tmp.write_text(fixed, encoding='utf-8')
        tmp.replace(metadata_yaml)
