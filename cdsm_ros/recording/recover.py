"""Recover a bag whose recorder died: the storage file is there, metadata.yaml is not.

On a ROS install ``ros2 bag reindex DIR`` rebuilds metadata.yaml in place (it finds the
``<name>_0.mcap`` / ``<name>_0.db3`` files that :class:`~cdsm_ros.recording.BagWriter` writes).
Without rosbag2, :func:`recover_bag` copies every message that reached the disk into a new,
complete bag (the broken one is left untouched). :func:`recover` does the same and also says
how many messages it found: a file cut before its first complete chunk holds none, which is
a failed recovery (logged as a warning; ``cdsm record --recover`` exits with status 1).
"""

from __future__ import annotations

import logging
from pathlib import Path
import sqlite3
import struct
from typing import Dict, Iterator, List, NamedTuple, Optional, Tuple, Union

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.rosbag2.metadata import parse_qos

from cdsm_ros.recording.bag_writer import BagWriter

_log = logging.getLogger(__name__)

# (topic, type, offered QoS YAML) and (topic, timestamp ns, data)
_Topic = Tuple[str, str, str]
_Msg = Tuple[str, int, bytes]


def _mcap_records(path: Path) -> Tuple[List[_Topic], Iterator[_Msg]]:
    schemas, channels, topics, messages = {}, {}, [], []
    with path.open('rb') as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel) and record.id not in channels:
                    channels[record.id] = record.topic
                    topics.append((record.topic, schemas.get(record.schema_id, ''),
                                   record.metadata.get('offered_qos_profiles', '')))
                elif isinstance(record, Message) and record.channel_id in channels:
                    messages.append((channels[record.channel_id], record.log_time,
                                     bytes(record.data)))
        except (McapError, EOFError, ValueError, struct.error) as exc:
            # A crash cuts the file in the middle of a record: everything before it counts.
            _log.info('%s ends in a cut record (%s): keeping %d messages', path, exc,
                      len(messages))
    return topics, iter(messages)


def _sqlite_records(path: Path) -> Tuple[List[_Topic], Iterator[_Msg]]:
    # A percent-encoded URI: a path with ?, # or % stays one path.
    conn = sqlite3.connect(path.resolve().as_uri() + '?mode=ro', uri=True)
    try:
        rows = conn.execute('SELECT id, name, type, offered_qos_profiles FROM topics '
                            'ORDER BY id').fetchall()
        names = {r[0]: r[1] for r in rows}
        messages = [(names[t], ts, bytes(d)) for t, ts, d in conn.execute(
            'SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp')]
    except sqlite3.DatabaseError as exc:
        raise ValueError(f'{path} is not a readable rosbag2 sqlite3 file: {exc}') from None
    finally:
        conn.close()
    return [(r[1], r[2], r[3] or '') for r in rows], iter(messages)


class Recovery(NamedTuple):
    """What a recovery wrote.

    Attributes
    ----------
    path : pathlib.Path
        The recovered bag directory.
    counts : dict of str to int
        Messages copied per topic (topics without messages are absent).
    """

    path: Path
    counts: Dict[str, int]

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
        The recovered bag and its message counts per topic. When no complete message was
        found the bag is still written (with the topics found, if any) and a warning is
        logged: the caller decides whether that is a failure.

    Raises
    ------
    ValueError
        No storage file, several, or one that cannot be read.
    """
    path = Path(path)
    files = sorted(path.glob('*.mcap')) + sorted(path.glob('*.db3'))
    if not path.is_dir() or len(files) != 1:
        raise ValueError(f'{path}: expected a bag directory with one .mcap or .db3 storage '
                         f'file, found {[f.name for f in files]}')
    storage = 'mcap' if files[0].suffix == '.mcap' else 'sqlite3'
    topics, messages = (_mcap_records if storage == 'mcap' else _sqlite_records)(files[0])
    output = Path(output) if output else path.with_name(path.name + '_recovered')
    with BagWriter(output, storage) as bag:
        for topic, msgtype, qos in topics:
            bag.add_topic(topic, msgtype, parse_qos(qos) if qos else [])
        for topic, stamp, data in messages:
            bag.write(topic, stamp, data)
    result = Recovery(output, {t: n for t, n in bag.counts.items() if n})
    if result.messages == 0:
        _log.warning('no complete message found in %s (%s): %s has %d topic(s) and no '
                     'message', path, files[0].name, output, len(topics))
    else:
        _log.info('recovered %d messages from %s into %s', result.messages, path, output)
    return result
