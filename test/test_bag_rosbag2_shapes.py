"""Bags in the shapes rosbag2 reads and leaves: chunks, reindexed metadata, cut files, hashes.

rosbag2 itself is not installed here: the shapes follow rosbag2 Jazzy's sources (its MCAP
reader refuses a file whose first chunk has no message index; ``ros2 bag reindex`` rewrites
metadata.yaml from the storage, QoS re-encoded, but leaves a cut MCAP file without footer).
"""

import io
import json
from pathlib import Path
import shutil
import sqlite3

from mcap.reader import make_reader
from mcap.records import Chunk, Footer, MessageIndex
from mcap.stream_reader import breakup_chunk, StreamReader
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
import yaml

from cdsm_ros.recording import BagWriter, jazzy_typestore, make_qos
from cdsm_ros.recording.recover import recover, scan_mcap
from cdsm_ros.report import read_bag
from cdsm_ros.ros.record_run import Deadline
from cdsm_ros.ros.recorder import Recorder

TS = jazzy_typestore()
JS = 'sensor_msgs/msg/JointState'
VENV_SHARE = Path(__file__).resolve().parents[1] / '.venv' / 'share'


def js_hash():
    """RIHS01 hash of JointState as rosidl installed it (what rosbag2 writes)."""
    desc = json.loads((VENV_SHARE / 'sensor_msgs/msg/JointState.json').read_text())
    return next(h['hash_string'] for h in desc['type_hashes'] if h['type_name'] == JS)


def cdr(i):
    T = TS.types
    msg = T[JS](header=T['std_msgs/msg/Header'](
        stamp=T['builtin_interfaces/msg/Time'](sec=i, nanosec=0), frame_id=''),
        name=['cable_1'], position=np.array([0.08 + 1e-4 * i]), velocity=np.zeros(0),
        effort=np.zeros(0))
    return TS.serialize_cdr(msg, JS)


def mcap_records(path):
    with open(path, 'rb') as f:
        return list(StreamReader(f, emit_chunks=True).records)


# --- 12: no chunk without messages ------------------------------------------------------------

def write_with_silent_topics(path):
    """Write a first topic silent across several flushes, messages, then a late silent one."""
    with BagWriter(path, 'mcap') as bag:
        bag.add_topic('/silent', 'std_msgs/msg/String', [make_qos()])
        for _ in range(3):
            bag.flush()                         # the recorder's periodic flush
        bag.add_topic('/cable_lengths', JS, [make_qos()])
        for i in range(6):
            bag.write('/cable_lengths', (i + 1) * 10**9, cdr(i))
            if i % 2:
                bag.flush()
        bag.flush()
        bag.add_topic('/late', 'std_msgs/msg/String', [make_qos()])
        bag.flush()
    return bag.storage_file


def test_no_chunk_without_a_message_and_a_right_summary(tmp_path):
    storage = write_with_silent_topics(tmp_path / 'b')
    records = mcap_records(storage)
    chunks = [(i, r) for i, r in enumerate(records) if isinstance(r, Chunk)]
    assert len(chunks) == 3
    for i, chunk in chunks:
        inner = breakup_chunk(chunk)
        msgs = [r for r in inner if type(r).__name__ == 'Message']
        assert msgs, 'a chunk without messages: rosbag2 (Jazzy) refuses the whole file'
        assert isinstance(records[i + 1], MessageIndex)     # each chunk has its index
        assert len(records[i + 1].records) == len(msgs)
    assert isinstance(records[-1], Footer)
    with open(storage, 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
        assert summary.statistics.message_count == 6
        assert summary.statistics.chunk_count == len(summary.chunk_indexes) == 3
        assert summary.statistics.message_start_time == 10**9
        assert summary.statistics.message_end_time == 6 * 10**9
        assert sorted(c.topic for c in summary.channels.values()) == [
            '/cable_lengths', '/late', '/silent']
        by_topic = {c.topic: c.id for c in summary.channels.values()}
        assert summary.statistics.channel_message_counts[by_topic['/cable_lengths']] == 6
        f.seek(0)
        stamps = [m.header.stamp.sec for _, _, _, m in make_reader(
            f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    assert stamps == list(range(6))
    with AnyReader([storage.parent], default_typestore=TS) as reader:
        assert len(list(reader.messages())) == 6
        assert {c.topic for c in reader.connections} == {'/silent', '/cable_lengths', '/late'}


def test_recorder_with_a_silent_first_topic_writes_no_empty_chunk(ros, tmp_path):
    probe = ros.node('probe')
    quiet = probe.create_publisher(JointState, 'motor_states', 10)
    loud = probe.create_publisher(JointState, 'cable_lengths', 10)
    rec = ros.add(Recorder(str(tmp_path / 'r'), ['motor_states', 'cable_lengths'],
                           context=ros.context,
                           parameter_overrides=_params(flush_period=0.02)))
    ros.spin_until(lambda: len(rec.subscribed) == 2 and loud.get_subscription_count()
                   and quiet.get_subscription_count(), what='recorder subscribed')
    ros.spin_for(0.1)                                   # several flushes, nothing published
    for i in range(3):
        loud.publish(JointState(name=['cable_1'], position=[0.08]))
    ros.spin_until(lambda: rec.counts.get('/cable_lengths') == 3, what='recorded')
    storage = rec.bag.storage_file
    rec.close()
    records = mcap_records(storage)
    for i, r in enumerate(records):
        if isinstance(r, Chunk):
            assert isinstance(records[i + 1], MessageIndex)


def _params(**values):
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v) for k, v in values.items()]


# --- 13: what ros2 bag reindex and a killed ros2 bag record leave ------------------------------

DISCOVERED = make_qos(history=3, depth=0)     # what the graph gives: history unknown, depth 0


def reindexed_metadata(bag, storage, topics, message_count=None):
    """Write metadata.yaml as rosbag2 Jazzy's reindexer does.

    QoS re-encoded (history unknown keeps rclcpp's default depth 10, the storage says 0), no
    files list, the given message counts (None: no counts at all).
    """
    qos = {'history': 'unknown', 'depth': 10, 'reliability': 'reliable',
           'durability': 'volatile', 'deadline': {'sec': 9223372036, 'nsec': 854775807},
           'lifespan': {'sec': 9223372036, 'nsec': 854775807}, 'liveliness': 'automatic',
           'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
           'avoid_ros_namespace_conventions': False}
    files = sorted(p.name for p in bag.iterdir() if p.suffix in ('.mcap', '.db3'))
    info = {'version': 9, 'storage_identifier': storage, 'duration': {'nanoseconds': 0},
            'starting_time': {'nanoseconds_since_epoch': 0},
            'message_count': message_count,
            'topics_with_message_count': [
                {'topic_metadata': {'name': t, 'type': ty, 'serialization_format': 'cdr',
                                    'offered_qos_profiles': [qos],
                                    'type_description_hash': js_hash()},
                 'message_count': message_count} for t, ty in topics],
            'compression_format': '', 'compression_mode': '', 'relative_file_paths': files,
            'files': [], 'custom_data': {}, 'ros_distro': 'jazzy'}
    if message_count is None:                   # no counts at all
        del info['message_count']
        for topic in info['topics_with_message_count']:
            del topic['message_count']
    (bag / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': info}))


@pytest.mark.parametrize('count', [None, 0, 7])
def test_report_reads_a_reindexed_sqlite3_bag(tmp_path, count):
    bag = tmp_path / 'trial'
    with BagWriter(bag, 'sqlite3') as out:
        out.add_topic('/cable_lengths', JS, [DISCOVERED])
        for i in range(5):
            out.write('/cable_lengths', (i + 1) * 10**9, cdr(i))
    reindexed_metadata(bag, 'sqlite3', [('/cable_lengths', JS)], count)
    data = read_bag(bag)
    entry = data.topics['/cable_lengths']
    assert [m.header.stamp.sec for m in entry.messages] == list(range(5))
    assert (data.start_ns, data.end_ns) == (10**9, 5 * 10**9)
    assert bool(data.notes) == (count is not None)           # wrong counts are said
    if count is not None:
        assert data.notes == [f'metadata.yaml says {count} messages, its storage file(s) '
                              'hold 5: read them all']


def killed_mcap(tmp_path, name='trial'):
    """Return a recording killed after its 2nd flush: the bytes on disk at that moment."""
    live = BagWriter(tmp_path / 'live', 'mcap').open()
    live.add_topic('/cable_lengths', JS, [DISCOVERED])
    for i in range(6):
        live.write('/cable_lengths', (i + 1) * 10**9, cdr(i))
        if i in (2, 5):
            live.flush()
    data = live.storage_file.read_bytes()
    live.close()
    bag = tmp_path / name
    bag.mkdir()
    (bag / f'{name}_0.mcap').write_bytes(data)
    return bag, data


def test_report_reads_a_reindexed_cut_mcap_bag(tmp_path):
    bag, _ = killed_mcap(tmp_path)
    reindexed_metadata(bag, 'mcap', [('/cable_lengths', JS)], 6)
    data = read_bag(bag)
    assert [m.header.stamp.sec for m in data.topics['/cable_lengths'].messages] == list(
        range(6))
    assert 'trial_0.mcap has no MCAP footer' in data.notes[0]
    assert f'cdsm record --recover {bag}' in data.notes[0]


def test_report_of_a_bag_with_storage_and_no_message_is_an_error(tmp_path):
    bag = tmp_path / 'empty'
    with BagWriter(bag, 'mcap') as out:
        out.add_topic('/cable_lengths', JS, [make_qos()])
    with pytest.raises(ValueError, match=r'empty: no message in its storage file\(s\) '
                                         r'\[.empty_0.mcap.\] \(1 topic\(s\)'):
        read_bag(bag)
    (bag / 'empty_0.mcap').unlink()
    with pytest.raises(ValueError, match=r'missing: \[.empty_0.mcap.\]'):
        read_bag(bag)


def rosbag2_record_file(n=8):
    """Return an MCAP file as libmcap writes it for ros2 bag record (CRCs, small chunks)."""
    buf = io.BytesIO()
    w = Writer(buf, chunk_size=350, compression=CompressionType.NONE)
    w.start('ros2', 'libmcap 1.4.0')
    sid = w.register_schema(JS, 'ros2msg', TS.generate_msgdef(JS, ros_version=2)[0].encode())
    qos = ('- history: unknown\n  depth: 0\n  reliability: reliable\n  durability: volatile\n'
           '  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n'
           '    sec: 9223372036\n    nsec: 854775807\n  liveliness: automatic\n'
           '  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n'
           '  avoid_ros_namespace_conventions: false')
    cid = w.register_channel('/cable_lengths', 'cdr', sid,
                             {'offered_qos_profiles': qos, 'topic_type_hash': js_hash()})
    for i in range(n):
        w.add_message(cid, (i + 1) * 10**9, cdr(i), (i + 1) * 10**9, sequence=i)
    w.finish()
    return buf.getvalue()


def test_recover_a_killed_ros2_bag_record_cut_inside_a_message_index(tmp_path):
    data = rosbag2_record_file()
    records = mcap_records_bytes(data)
    # The end of the first message index record after the first chunk, minus a few bytes.
    cut = next(end for rec, end in records if isinstance(rec, MessageIndex)) - 3
    bag = tmp_path / 'killed'
    bag.mkdir()
    (bag / 'killed_0.mcap').write_bytes(data[:cut])
    result = recover(bag)
    assert result.messages > 0 and result.stopped
    with AnyReader([result.path], default_typestore=TS) as reader:
        (conn,) = reader.connections
        sent = [reader.deserialize(raw, c.msgtype).header.stamp.sec
                for c, _, raw in reader.messages()]
    assert sent == list(range(result.messages))
    assert conn.ext.offered_qos_profiles[0].history.name == 'UNKNOWN'
    with open(result.path / 'killed_recovered_0.mcap', 'rb') as f:
        (channel,) = make_reader(f).get_summary().channels.values()
    assert channel.metadata['topic_type_hash'] == js_hash()


def mcap_records_bytes(data):
    """(record, end offset) of every top-level record of complete MCAP bytes."""
    out, f = [], io.BytesIO(data)
    reader = StreamReader(f, emit_chunks=True)
    for rec in reader.records:
        out.append((rec, f.tell()))
    return out


@pytest.mark.parametrize('source', ['cdsm', 'rosbag2'])
def test_every_cut_of_a_small_mcap_reads_a_prefix_or_says_why(tmp_path, source):
    if source == 'cdsm':
        _, data = killed_mcap(tmp_path, 'x')
        data = (tmp_path / 'live' / 'live_0.mcap').read_bytes()    # the closed file
    else:
        data = rosbag2_record_file()
    sent = [cdr(i) for i in range(8)]
    work = tmp_path / 'cut'
    work.mkdir()
    storage = work / 'cut_0.mcap'
    kept = []
    for n in range(len(data) + 1):              # every byte offset: scan only, fast
        storage.write_bytes(data[:n])
        scan = scan_mcap(storage)
        got = [d for _, _, d in scan.messages]
        assert got == sent[:len(got)], n        # complete messages, in order, never torn
        kept.append(len(got))
    assert kept == sorted(kept) and kept[-1] == (6 if source == 'cdsm' else 8)
    # Recovery and report: a sample, every offset of the footer and around the ends of the
    # message index records (where a killed ros2 bag record crashed the old recovery).
    ends = [end for rec, end in mcap_records_bytes(data) if isinstance(rec, MessageIndex)]
    sample = set(range(0, len(data), len(data) // 25)) | set(range(len(data) - 30, len(data)))
    sample |= {n for end in ends for n in range(end - 8, end + 2)}
    for n in sorted(sample | {len(data)}):
        storage.write_bytes(data[:n])
        out = tmp_path / f'rec_{n}'
        result = recover(work, out)             # never raises
        assert result.messages == kept[n] and (result.stopped is None) == (n == len(data))
        reindexed_metadata(work, 'mcap', [('/cable_lengths', JS)])
        if kept[n]:
            bag = read_bag(work)
            assert len(bag.topics['/cable_lengths'].times) == kept[n]
        else:
            with pytest.raises(ValueError, match='no message in its storage file'):
                read_bag(work)
        (work / 'metadata.yaml').unlink()
        shutil.rmtree(out)


# --- 14: distro, type hashes, start of recording ----------------------------------------------

@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_ros_distro_and_type_hash_like_rosbag2(tmp_path, storage):
    bag = tmp_path / 'b'
    with BagWriter(bag, storage) as out:
        out.add_topic('/cable_lengths', JS, [make_qos()])
        out.write('/cable_lengths', 10**9, cdr(0))
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['ros_distro'] == 'jazzy'
    (topic,) = meta['topics_with_message_count']
    assert topic['topic_metadata']['type_description_hash'] == js_hash()
    crashed = tmp_path / 'crashed'
    shutil.copytree(bag, crashed)
    (crashed / 'metadata.yaml').unlink()
    fixed = recover(crashed).path
    for path in (out.storage_file, fixed / f'{fixed.name}_0{out.storage_file.suffix}'):
        if storage == 'mcap':
            with open(path, 'rb') as f:
                reader = make_reader(f)
                (channel,) = reader.get_summary().channels.values()
                (_, meta_record), = [(m.name, m) for m in reader.iter_metadata()]
            assert channel.metadata['topic_type_hash'] == js_hash()
            assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
            assert 'ros_distro: jazzy' in meta_record.metadata['serialized_metadata']
        else:
            conn = sqlite3.connect(path)
            assert conn.execute('SELECT type_description_hash FROM topics').fetchone()[0] \
                == js_hash()
            assert conn.execute('SELECT ros_distro FROM schema').fetchone()[0] == 'jazzy'
            conn.close()
    fixed_meta = yaml.safe_load((fixed / 'metadata.yaml').read_text())
    assert fixed_meta['rosbag2_bagfile_information']['ros_distro'] == 'jazzy'


def test_recorder_subscribes_as_soon_as_a_topic_appears_and_keeps_its_hash(ros, tmp_path):
    # A slow steady discovery: only the fast rescans of the start can find the topic in time.
    rec = ros.add(Recorder(str(tmp_path / 'fast'), ['cable_lengths'], context=ros.context,
                           parameter_overrides=_params(discovery_period=30.0)))
    ros.spin_for(0.05)
    pub = ros.node('probe').create_publisher(JointState, 'cable_lengths', 10)
    ros.spin_until(lambda: rec.subscribed == ['/cable_lengths'], timeout=1.5,
                   what='subscription within the fast start-up discovery')
    ros.spin_until(pub.get_subscription_count, what='matched')
    assert rec.first_message_time is None
    pub.publish(JointState(name=['cable_1'], position=[0.08]))
    ros.spin_until(lambda: rec.counts.get('/cable_lengths') == 1, what='recorded')
    assert rec.first_message_time is not None
    path = rec.close()
    with open(path / 'fast_0.mcap', 'rb') as f:
        (channel,) = make_reader(f).get_summary().channels.values()
    assert channel.metadata['topic_type_hash'] == js_hash()


def test_duration_counts_from_the_first_message():
    deadline = Deadline(3.0)
    assert not deadline.over(None, 1e9)             # no message yet: discovery never counts
    assert not deadline.over(100.0, 102.9)
    assert deadline.over(100.0, 103.0)
    assert not Deadline(None).over(100.0, 1e9)


def test_help_says_duration_counts_from_the_first_message(capsys):
    from cdsm_ros.cli import main
    with pytest.raises(SystemExit):
        main(['record', '--help'])
    assert 'after the first message' in ' '.join(capsys.readouterr().out.split())
