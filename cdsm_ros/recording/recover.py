"""Recover a bag whose recorder died: the storage file is there, metadata.yaml is not.

On a ROS install ``ros2 bag reindex DIR`` rebuilds metadata.yaml in place (it finds the
``<name>_0.mcap`` / ``<name>_0.db3`` files that :class:`~cdsm_ros.recording.BagWriter` writes)
but leaves a cut MCAP file as it is (no summary, no footer: most readers refuse it).
Without rosbag2, :func:`recover_bag` copies every complete message that reached the disk into
a new, complete bag (the broken one is left untouched), keeping each topic's type, message
definition, offered QoS and type hash. It reads what ``cdsm record`` and a killed
``ros2 bag record`` leave: a file cut at any byte. :func:`recover` does the same and also
says what it kept and where the file ends: a file cut before its first complete chunk holds
no message, which is a failed recovery (logged as a warning; ``cdsm record --recover`` exits
with status 1).
"""

from __future__ import annotations

import logging
from pathlib import Path
import sqlite3
from typing import Dict, Iterator, List, NamedTuple, Optional, Tuple, Union

from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from cdsm_ros.recording.bag_writer import BagWriter
from cdsm_ros.recording.rosbags_internals import parse_qos

_log = logging.getLogger(__name__)

MAGIC = b'\x89MCAP0\r\n'

# (topic, timestamp ns, data)
_Msg = Tuple[str, int, bytes]


class TopicInfo(NamedTuple):
    """A topic as its storage file describes it.

    Attributes
    ----------
    topic, msgtype : str
        Name and ``pkg/msg/Type``.
    qos : str
        ``offered_qos_profiles`` as serialized YAML ('' when absent).
    type_hash : str
        RIHS01 type hash ('' when absent).
    msgdef : str
        Message definition ('' when absent).
    """

    topic: str
    msgtype: str
    qos: str = ''
    type_hash: str = ''
    msgdef: str = ''


class Scan(NamedTuple):
    """Everything complete that a storage file holds.

    Attributes
    ----------
    topics : list of TopicInfo
        In the order of the file.
    messages : list of (topic, timestamp_ns, data)
        Complete messages, in file order.
    stopped : str or None
        Why the scan ended before the end of a complete file (a cut record, named), or None.
    """

    topics: List[TopicInfo]
    messages: List[_Msg]
    stopped: Optional[str]


def scan_mcap(path: Path) -> Scan:
    """Read every complete record of an MCAP file, however it was cut (never raises on data).

    Raises
    ------
    ValueError
        The file cannot be opened, or does not start with the MCAP magic.
    """
    schemas: Dict[int, Schema] = {}
    channels: Dict[int, str] = {}
    topics: List[TopicInfo] = []
    messages: List[_Msg] = []
    stopped = None
    try:
        f = path.open('rb')
    except OSError as exc:
        raise ValueError(f'{path} cannot be read: {exc}') from None
    with f:
        magic = f.read(len(MAGIC))
        if magic != MAGIC[:len(magic)]:
            raise ValueError(f'{path} is not an MCAP file (no MCAP magic at its start)')
        if len(magic) < len(MAGIC):         # the recorder died right after creating it
            return Scan([], [], f'the file ends inside its magic ({len(magic)} bytes)')
        f.seek(0)
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas.setdefault(record.id, record)
                elif isinstance(record, Channel) and record.id not in channels:
                    channels[record.id] = record.topic
                    schema = schemas.get(record.schema_id)
                    meta = record.metadata
                    topics.append(TopicInfo(
                        record.topic, schema.name if schema else '',
                        meta.get('offered_qos_profiles', ''), meta.get('topic_type_hash', ''),
                        schema.data.decode('utf-8', 'replace') if schema else ''))
                elif isinstance(record, Message) and record.channel_id in channels:
                    messages.append((channels[record.channel_id], record.log_time,
                                     bytes(record.data)))
        except Exception as exc:   # noqa: B902  a cut file ends in any record, in any field
            # Everything before the cut record counts; nothing of it is yielded half-read.
            stopped = f'cut record at the end ({type(exc).__name__}: {exc})'
    if stopped:
        _log.info('%s: %s: keeping %d complete messages', path, stopped, len(messages))
    return Scan(topics, messages, stopped)


def _mcap_records(path: Path) -> Tuple[List[TopicInfo], Iterator[_Msg]]:
    scan = scan_mcap(path)
    return scan.topics, iter(scan.messages)


def _columns(conn: sqlite3.Connection, table: str) -> List[str]:
    return [r[1] for r in conn.execute(f'PRAGMA table_info({table})')]


def scan_sqlite(path: Path) -> Scan:
    """Read every topic and committed message of a rosbag2 sqlite3 file.

    Raises
    ------
    ValueError
        Not a readable rosbag2 sqlite3 file.
    """
    # A percent-encoded URI: a path with ?, # or % stays one path.
    conn = sqlite3.connect(path.resolve().as_uri() + '?mode=ro', uri=True)
    try:
        cols = _columns(conn, 'topics')
        extra = [c if c in cols else "''" for c in ('offered_qos_profiles',
                                                    'type_description_hash')]
        rows = conn.execute(f'SELECT id, name, type, {", ".join(extra)} FROM topics '
                            'ORDER BY id').fetchall()
        defs = {}
        if 'encoded_message_definition' in _columns(conn, 'message_definitions'):
            defs = dict(conn.execute('SELECT topic_type, encoded_message_definition '
                                     'FROM message_definitions').fetchall())
        names = {r[0]: r[1] for r in rows}
        messages = [(names[t], ts, bytes(d)) for t, ts, d in conn.execute(
            'SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp')
            if t in names]
    except sqlite3.DatabaseError as exc:
        raise ValueError(f'{path} is not a readable rosbag2 sqlite3 file: {exc}') from None
    finally:
        conn.close()
    topics = [TopicInfo(r[1], r[2], r[3] or '', r[4] or '', defs.get(r[2]) or '')
              for r in rows]
    return Scan(topics, messages, None)


class Recovery(NamedTuple):
    """What a recovery wrote.

    Attributes
    ----------
    path : pathlib.Path
        The recovered bag directory.
    counts : dict of str to int
        Messages copied per topic, 0 for a recovered topic without messages.
    stopped : str or None
        Where and why the source file ends early (a cut record), or None.
    skipped : dict of str to str
        Topics that could not be copied, with the reason.
    """

    path: Path
    counts: Dict[str, int]
    stopped: Optional[str] = None
    skipped: Dict[str, str] = {}

    @property
    def messages(self) -> int:
        """Total number of messages copied (0: nothing was recovered)."""
        return sum(self.counts.values())


def recover_bag(path: Union[str, Path], output: Optional[Union[str, Path]] = None) -> Path:
    """Copy what a crashed recording left into a complete bag.

    Parameters
    ----------
    path : str or pathlib.Path
        The broken bag directory (one ``.mcap`` or ``.db3`` storage file).
    output : str or pathlib.Path, optional
        New bag directory (default ``<path>_recovered``); must not exist.

    Returns
    -------
    pathlib.Path
        The recovered bag (see :func:`recover` for the message counts).

    Raises
    ------
    ValueError
        No storage file, several, or one that cannot be read.
    """
    return recover(path, output).path


def storage_file(path: Path) -> Path:
    """Return the one storage file of a bag directory.

    Raises
    ------
    ValueError
        Not a directory, or not exactly one ``.mcap`` / ``.db3`` file in it.
    """
    files = sorted(path.glob('*.mcap')) + sorted(path.glob('*.db3')) if path.is_dir() else []
    if len(files) != 1:
        raise ValueError(f'{path}: expected a bag directory with one .mcap or .db3 storage '
                         f'file, found {[f.name for f in files]}')
    return files[0]


def recover(path: Union[str, Path], output: Optional[Union[str, Path]] = None) -> Recovery:
    """Copy what a crashed recording left into a complete bag; say how much that was.

    Parameters
    ----------
    path : str or pathlib.Path
        The broken bag directory (one ``.mcap`` or ``.db3`` storage file).
    output : str or pathlib.Path, optional
        New bag directory (default ``<path>_recovered``); must not exist.

    Returns
    -------
    Recovery
        The recovered bag, its message counts per topic, where the source was cut and the
        topics that could not be copied. When no complete message was found the bag is
        still written (with the topics found, if any) and a warning is logged: the caller
        decides whether that is a failure.

    Raises
    ------
    ValueError
        No storage file, several, or one that cannot be read at all (not MCAP / sqlite3).
    """
    path = Path(path)
    source = storage_file(path)
    storage = 'mcap' if source.suffix == '.mcap' else 'sqlite3'
    scan = (scan_mcap if storage == 'mcap' else scan_sqlite)(source)
    output = Path(output) if output else path.with_name(path.name + '_recovered')
    skipped: Dict[str, str] = {}
    with BagWriter(output, storage) as bag:
        for info in scan.topics:
            try:
                qos = parse_qos(info.qos) if info.qos else []
            except Exception:   # noqa: B902  QoS YAML of another writer: keep the messages
                _log.warning('%s: topic %s: unreadable offered_qos_profiles, left out',
                             source, info.topic)
                qos = []
            try:
                bag.add_topic(info.topic, info.msgtype, qos, type_hash=info.type_hash or None,
                              msgdef=info.msgdef or None)
            except Exception as exc:   # noqa: B902  one odd topic does not stop the rest
                skipped[info.topic] = str(exc)
        for topic, stamp, data in scan.messages:
            if topic in bag.counts:
                bag.write(topic, stamp, data)
    # Every recovered topic, with 0 for one that has no message (as `cdsm record` prints).
    result = Recovery(output, dict(bag.counts), scan.stopped, skipped)
    for topic, reason in skipped.items():
        _log.warning('%s: topic %s not recovered: %s', source, topic, reason)
    if result.messages == 0:
        _log.warning('no complete message found in %s (%s): %s has %d topic(s) and no '
                     'message', path, source.name, output, len(scan.topics) - len(skipped))
    else:
        _log.info('recovered %d messages from %s into %s%s', result.messages, path, output,
                  f' ({scan.stopped})' if scan.stopped else '')
    return result
