"""Every use of rosbags' private internals, in one module, for the rosbags releases it knows.

:class:`~cdsm_ros.recording.bag_writer.BagWriter` writes through rosbags' public ``Writer``;
to write bags as rosbag2 does (see that module) it also reaches into the storage writers
behind it (MCAP and sqlite3) and uses the QoS parser of rosbags' metadata module. None of
that is rosbags' API and it changes between releases, so it is used only with the releases
it was checked against (:data:`SUPPORTED`; requirements.txt pins one): :func:`check_version`
refuses any other with a message that names them.
"""

from __future__ import annotations

import importlib.metadata
from io import BytesIO
import os
from pathlib import Path
import re
import sqlite3
from typing import Any, cast, List, Optional, Tuple

from rosbags.interfaces import Connection, ConnectionExtRosbag2, Qos
from rosbags.rosbag2 import Writer

#: The rosbags releases whose internals this module knows: ``[FIRST, BELOW)``.
FIRST: Tuple[int, ...] = (0, 11, 9)
BELOW: Tuple[int, ...] = (0, 12)
SUPPORTED = 'rosbags >= 0.11.9, < 0.12'
#: What rosbag2 writes as ``ros_distro`` (rosbags writes ``rosbags``).
ROS_DISTRO = 'jazzy'

_checked: Optional[str] = None


class RosbagsVersionError(RuntimeError):
    """The installed rosbags is not a release whose internals :mod:`rosbags_internals` knows."""


def installed_version() -> str:
    """Return the version of the installed rosbags distribution (``'0.11.9'``)."""
    return importlib.metadata.version('rosbags')


def check_version(version: Optional[str] = None) -> str:
    """Refuse a rosbags release other than :data:`SUPPORTED`; return the version checked.

    Parameters
    ----------
    version : str, optional
        A rosbags version string; default the installed one (checked once, then cached).

    Raises
    ------
    RosbagsVersionError
        ``version`` is outside :data:`SUPPORTED` or not a release number.
    """
    global _checked
    if version is not None:
        return _check(version)
    if _checked is None:
        _checked = _check(installed_version())
    return _checked


def _check(version: str) -> str:
    match = re.match(r'(\d+)\.(\d+)(?:\.(\d+))?', version)
    release = tuple(int(n) for n in match.groups('0')) if match else None
    if release is None or not FIRST <= release < BELOW:
        raise RosbagsVersionError(
            f'rosbags {version} is not supported: cdsm_ros writes bags through rosbags '
            f'internals known only for {SUPPORTED} (requirements.txt pins one); install a '
            'supported release, e.g. pip install "rosbags==0.11.9"')
    return version


def fix_distro(text: str) -> str:
    """Put rosbag2's ``ros_distro`` into metadata YAML that rosbags wrote."""
    return text.replace('ros_distro: rosbags', f'ros_distro: {ROS_DISTRO}')


def parse_qos(text: str) -> List[Qos]:
    """Parse ``offered_qos_profiles`` YAML (of metadata.yaml or a storage file) into Qos.

    Raises
    ------
    RosbagsVersionError
        An unsupported rosbags is installed.
    Exception
        Whatever rosbags raises on YAML it cannot read.
    """
    check_version()
    from rosbags.rosbag2.metadata import parse_qos as rosbags_parse_qos
    return rosbags_parse_qos(text)


class RosbagsStorage:
    """The storage writer of an open rosbags ``Writer``, changed to write as rosbag2 does.

    - :meth:`rename` renames the storage file right after creation;
    - MCAP: :meth:`flush` closes the pending chunk only when it holds a message, and moves
      the records of a message-less pending chunk (schemas, channels) into the data section
      outside any chunk, also at close; channels get rosbag2's ``topic_type_hash`` metadata;
    - both: the ``ros_distro`` stored inside the file is rosbag2's, not ``rosbags``.

    Parameters
    ----------
    writer : rosbags.rosbag2.Writer
        An open writer (before its first connection).
    kind : str
        ``'mcap'`` or ``'sqlite3'``, the writer's storage plugin.

    Raises
    ------
    RosbagsVersionError
        An unsupported rosbags is installed.
    """

    def __init__(self, writer: Writer, kind: str):
        check_version()
        self.kind = kind
        # Any: the attributes used below belong to rosbags' McapWriter / Sqlite3Writer, not
        # to the StorageWriter protocol that types Writer.storage.
        self.storage = cast(Any, writer.storage)
        original_close = self.storage.close

        def close(version: int, metadata: str) -> None:
            if self.kind == 'mcap':
                self._move_message_less_chunk()
            original_close(version, fix_distro(metadata))

        self.storage.close = close
        if kind == 'mcap':
            self.storage.add_connection = self._add_mcap_connection
        else:
            self.storage.cursor.execute('UPDATE schema SET ros_distro = ?', (ROS_DISTRO,))

    def rename(self, new: Path) -> None:
        """Rename the storage file (nothing but its header written yet) to ``new``."""
        # rosbags names the file '<name>.<ext>'; ros2 bag reindex only finds
        # '<name>_<N>.<ext>'. The storage's path is what close() then writes into
        # metadata.yaml.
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
        """Make everything written so far durable (see ``BagWriter.flush``)."""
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

    def _add_mcap_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        # rosbags' McapWriter.add_connection, with rosbag2's second channel metadata key.
        from rosbags.rosbag2.storage_mcap import Channel, write_channel, write_string
        storage = self.storage
        ext = connection.ext
        fmt = ext.serialization_format if isinstance(ext, ConnectionExtRosbag2) else 'cdr'
        meta = BytesIO()
        for key, value in (('offered_qos_profiles', offered_qos_profiles),
                           ('topic_type_hash', connection.digest or '')):
            write_string(meta, key)
            write_string(meta, value)
        storage.channels.append(Channel(
            connection.id, connection.msgtype, connection.topic, fmt, meta.getvalue()))
        storage.channel_stats[connection.id] = 0
        write_channel(storage.chunk.bio, storage.channels[-1], storage.schemas)
