"""Read a rosbag2 bag (``cdsm record`` or ``ros2 bag record``) into memory, refusing bad ones."""

from __future__ import annotations

from dataclasses import dataclass, field
import logging
import os
from pathlib import Path
import tempfile
from typing import Any, Dict, List, Optional, Union

from rosbags.highlevel import AnyReader
import yaml

from cdsm_ros.recording import jazzy_typestore
from cdsm_ros.topics import SUITE_TOPICS

_log = logging.getLogger(__name__)
MAGIC = b'\x89MCAP0\r\n'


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
    """A whole bag: its path, storage, time range, messages per topic and reading notes.

    ``notes`` says what was unusual and how it was read (a cut storage file, counts in
    metadata.yaml that disagree with the storage).
    """

    path: Path
    storage: str
    start_ns: int
    end_ns: int
    topics: Dict[str, TopicMessages]
    notes: List[str] = field(default_factory=list)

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


def _metadata(path: Path) -> Dict[str, Any]:
    try:
        info = yaml.safe_load((path / 'metadata.yaml').read_text(encoding='utf-8'))
        meta = info['rosbag2_bagfile_information']
        str(meta['storage_identifier'])
        [str(f) for f in meta['relative_file_paths']]
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise ValueError(f'bag {path}: metadata.yaml is not rosbag2 metadata: '
                         f'{type(exc).__name__}: {exc}') from None
    return meta


def _mcap_is_complete(path: Path) -> bool:
    """Return True if the file ends with the MCAP magic (a footer was written)."""
    try:
        with path.open('rb') as f:
            f.seek(0, 2)
            if f.tell() < 2 * len(MAGIC):
                return False
            f.seek(-len(MAGIC), 2)
            return f.read() == MAGIC
    except OSError:
        return False


def _read_files(files: List[Path], topics: Dict[str, TopicMessages]) -> None:
    """Read storage files themselves (no matching against metadata.yaml's topics)."""
    with AnyReader(files, default_typestore=jazzy_typestore()) as reader:
        for conn in reader.connections:
            topics.setdefault(conn.topic, TopicMessages(conn.topic, conn.msgtype, [], []))
        for conn, stamp, raw in reader.messages():
            entry = topics[conn.topic]
            entry.times.append(int(stamp))
            entry.messages.append(reader.deserialize(raw, conn.msgtype))


def read_bag(path: Union[str, Path]) -> BagData:
    """Read every message of a bag.

    The messages are read from the storage files that metadata.yaml lists, not matched
    against its topic list: a metadata.yaml rebuilt by ``ros2 bag reindex`` (whose offered
    QoS differ from the storage's, and whose counts may be missing) reads the same as the
    original. An MCAP file without its footer (a killed recorder, even after
    ``ros2 bag reindex``, which does not repair the file) is read up to its last complete
    record; :attr:`BagData.notes` says so.

    Parameters
    ----------
    path : str or pathlib.Path
        The bag directory (with metadata.yaml).

    Raises
    ------
    ValueError
        Naming the path and the problem: missing, not a directory, no metadata.yaml (with how
        to recover a crashed recording), a storage file missing, unreadable or corrupt, or
        no message at all in storage files that exist (with what they hold).
    """
    path = Path(path)
    if not path.exists():
        raise ValueError(f'bag {path} does not exist')
    if not path.is_dir():
        raise ValueError(f'bag {path} is not a directory (a rosbag2 bag is a directory with '
                         'metadata.yaml and its storage files)')
    recover_hint = (f'recover it with "cdsm record --recover {path}" (a complete copy '
                    f'{path}_recovered) or "ros2 bag reindex {path}"')
    if not (path / 'metadata.yaml').is_file():
        left = sorted(p.name for p in path.iterdir() if p.suffix in ('.mcap', '.db3'))
        hint = (f' but has storage file(s) {left}: a recording that did not close; '
                + recover_hint if left else '')
        raise ValueError(f'bag {path} has no metadata.yaml{hint}')
    meta = _metadata(path)
    storage = str(meta['storage_identifier'])
    names = [Path(str(f)).name for f in meta['relative_file_paths']]
    files = [path / n for n in names]
    missing = [f.name for f in files if not f.is_file()]
    if missing or not files:
        found = sorted(p.name for p in path.iterdir() if p.suffix in ('.mcap', '.db3'))
        raise ValueError(f'bag {path}: metadata.yaml lists storage file(s) {names}, '
                         f'missing: {missing or names}; the directory has {found}'
                         + (f': rebuild metadata.yaml with "ros2 bag reindex {path}", or '
                            f'run "cdsm record --recover {path}"' if found else ''))
    notes: List[str] = []
    topics: Dict[str, TopicMessages] = {}
    compressed = str(meta.get('compression_mode') or '').lower() not in ('', 'none')
    cut = [f for f in files if storage == 'mcap' and not _mcap_is_complete(f)]
    try:
        if compressed:
            _read_files([path], topics)          # rosbags decompresses through metadata.yaml
        elif cut:
            if len(files) != 1:
                raise ValueError(f'storage file(s) {[f.name for f in cut]} have no MCAP '
                                 f'footer (cut by a crash) in a bag of {len(files)} files; '
                                 f'run "cdsm record --recover" on a directory with one of '
                                 'them at a time')
            _read_cut(path, files[0], topics, notes)
        else:
            _read_files(files, topics)
    except ValueError as exc:
        raise ValueError(f'bag {path} cannot be read: {exc}') from None
    except Exception as exc:   # noqa: B902  rosbags raises many kinds on a corrupt bag
        raise ValueError(f'bag {path} cannot be read: {type(exc).__name__}: {exc}') from None
    for entry in topics.values():
        order = sorted(range(len(entry.times)), key=entry.times.__getitem__)
        if order != list(range(len(order))):            # several files: merge in time
            entry.times = [entry.times[i] for i in order]
            entry.messages = [entry.messages[i] for i in order]
    count = sum(len(t.times) for t in topics.values())
    if count == 0:
        said = meta.get('message_count')
        raise ValueError(
            f'bag {path}: no message in its storage file(s) {names} ({len(topics)} topic(s): '
            f'{sorted(topics)}' + (f'; metadata.yaml says {said}' if said else '') + ')'
            + ('; the file is cut before its first complete chunk' if cut else '')
            + ': nothing to report')
    said = meta.get('message_count')
    if isinstance(said, int) and said != count and not cut:
        notes.append(f'metadata.yaml says {said} messages, its storage file(s) hold {count}: '
                     'read them all')
    for note in notes:
        _log.warning('bag %s: %s', path, note)
    start = min(t.times[0] for t in topics.values() if t.times)
    end = max(t.times[-1] for t in topics.values() if t.times)
    return BagData(path, storage, int(start), int(end), topics, notes)


def _read_cut(path: Path, storage_file: Path, topics: Dict[str, TopicMessages],
              notes: List[str]) -> None:
    """Read a footer-less MCAP file through a recovered copy in a temporary directory."""
    from cdsm_ros.recording.recover import recover
    with tempfile.TemporaryDirectory(prefix='cdsm_report_') as tmp:
        source = Path(tmp) / 'source'
        source.mkdir()
        os.symlink(storage_file.resolve(), source / storage_file.name)
        recover_log = logging.getLogger('cdsm_ros.recording.recover')
        level = recover_log.level
        recover_log.setLevel(logging.ERROR)     # its messages would name the temporary copy
        try:
            result = recover(source, Path(tmp) / 'copy')
        finally:
            recover_log.setLevel(level)
        if result.messages:
            _read_files([result.path], topics)
    notes.append(f'{storage_file.name} has no MCAP footer (a recording that was killed; '
                 f'"ros2 bag reindex" does not repair the file): read the {result.messages} '
                 'complete messages before the cut'
                 + (f' ({result.stopped})' if result.stopped else '')
                 + f'; "cdsm record --recover {path}" writes a complete copy')
    for topic, reason in result.skipped.items():
        notes.append(f'topic {topic} left out: {reason}')


def header_stamp(msg: Any) -> Optional[int]:
    """Header stamp [ns] of a message that has one, else None."""
    header = getattr(msg, 'header', None)
    if header is None:
        return None
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
