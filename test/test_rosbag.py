"""BagWriter: bags read back by rosbags and by mcap/mcap_ros2, metadata, crash safety, errors."""
import os
import signal
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip('rclpy')
rosbags_rosbag2 = pytest.importorskip('rosbags.rosbag2')
rosbags_typesys = pytest.importorskip('rosbags.typesys')
mcap_ros2_reader = pytest.importorskip('mcap_ros2.reader')

from mcap.reader import NonSeekingReader, make_reader  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from std_msgs.msg import Float64, String  # noqa: E402

from ros_snapshot_helpers import assert_same, random_snapshot  # noqa: E402
from terrasim_ros import msgdefs, ros_messages as rm  # noqa: E402
from terrasim_ros.rosbag import (BagError, BagExistsError, BagWriter, QOS_PRESETS,  # noqa: E402
                                 qos_profile, read_messages, read_metadata, read_series)

WHEELS = ('fl', 'fr', 'rl', 'rr')


class _DEM:
    """A plain DEM-like container (heights, origin, resolution)."""

    def __init__(self, heights, origin=(0.0, 0.0), resolution=0.1):
        self.heights, self.origin, self.resolution = heights, origin, resolution


@pytest.fixture(scope='module')
def typestore():
    return rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_JAZZY)


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    """A bag of every table topic: 40 snapshots at 50 Hz plus latched and input messages.

    Returns (bag dir, table, {resolved topic: [(t_ns, msg)]}).
    """
    bag = tmp_path_factory.mktemp('bags') / 'run'
    table = rm.topic_table(WHEELS, include_tf=False)
    written = defaultdict(list)
    rng = np.random.default_rng(7)
    yy, xx = np.mgrid[0:6, 0:5]
    dem = _DEM(0.1 * np.sin(xx) + 0.05 * yy)
    with BagWriter(bag, chunk_size=4096) as writer:
        rm.add_topics(writer, table)

        def put(topic, msg, t_ns):
            writer.write_message(topic, msg, t_ns)
            written[rm.resolve_topic(topic)].append((t_ns, msg))

        put(rm.ROBOT_DESCRIPTION, String(data='<robot name="x"/>'), 0)
        put(rm.TERRAIN, rm.terrain_marker(dem), 0)
        for k in range(40):
            snap = random_snapshot(rng, time=0.5 + 0.02 * k, wheel_names=WHEELS)
            t_ns = rm.to_nanoseconds(snap.time)
            for topic, msg in rm.snapshot_messages(snap, include_tf=False, include_commands=True):
                put(topic, msg, t_ns)
            if k % 10 == 0:
                put(rm.CMD_VEL, rm.twist_message(0.1 * k, -0.2), t_ns)
    return bag, table, written


def _by_topic(items):
    out = defaultdict(list)
    for topic, t_ns, msg in items:
        out[topic].append((t_ns, msg))
    return out


def test_rosbags_reads_every_field(recorded, typestore):
    bag, _, written = recorded
    got = []
    with rosbags_rosbag2.Reader(bag) as reader:
        for conn, t_ns, raw in reader.messages():
            got.append((conn.topic, t_ns, typestore.deserialize_cdr(raw, conn.msgtype)))
    got = _by_topic(got)
    assert set(got) == set(written)
    for topic, items in written.items():
        assert [t for t, _ in got[topic]] == [t for t, _ in items], topic
        for (_, expected), (_, decoded) in zip(items, got[topic]):
            assert_same(expected, decoded, topic)


def test_mcap_ros2_reads_every_field(recorded):
    bag, _, written = recorded
    got = _by_topic((m.channel.topic, m.log_time_ns, m.ros_msg)
                    for m in mcap_ros2_reader.read_ros2_messages(str(bag / 'run_0.mcap')))
    assert set(got) == set(written)
    for topic, items in written.items():
        assert [t for t, _ in got[topic]] == [t for t, _ in items], topic
        for (_, expected), (_, decoded) in zip(items, got[topic]):
            assert_same(expected, decoded, topic)


def test_mcap_records_follow_the_rosbag2_layout(recorded):
    bag, table, written = recorded
    path = bag / 'run_0.mcap'
    assert sorted(p.name for p in bag.iterdir()) == ['metadata.yaml', 'run_0.mcap']
    with open(path, 'rb') as f:
        reader = make_reader(f)
        header = reader.get_header()
        assert header.profile == 'ros2' and header.library
        summary = reader.get_summary()
        specs = {rm.resolve_topic(s.name): s for s in table}
        for channel in summary.channels.values():
            spec = specs[channel.topic]
            schema = summary.schemas[channel.schema_id]
            assert schema.name == spec.type_name and schema.encoding == 'ros2msg'
            assert schema.data.decode() == msgdefs.message_definition(spec.type_name)
            assert channel.message_encoding == 'cdr'
            assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
            assert yaml.safe_load(channel.metadata['offered_qos_profiles']) == [dict(spec.qos)]
            assert channel.metadata['topic_type_hash'] == msgdefs.type_hash(spec.type_name)
        assert {c.topic for c in summary.channels.values()} == set(specs)
        assert len(summary.schemas) == len({s.type_name for s in table})
        total = sum(len(v) for v in written.values())
        assert summary.statistics.message_count == total
        n = 0
        for _, channel, message in reader.iter_messages(log_time_order=False):
            assert message.log_time == message.publish_time and message.sequence == 0
            n += 1
        assert n == total
        records = list(reader.iter_metadata())
    assert [r.name for r in records] == ['rosbag2']
    assert set(records[0].metadata) == {'serialized_metadata'}
    assert yaml.safe_load(records[0].metadata['serialized_metadata']) == read_metadata(bag)


def test_metadata_yaml_is_rosbag2_v9_and_counts_match(recorded, typestore):
    bag, table, written = recorded
    raw = yaml.safe_load((bag / 'metadata.yaml').read_text())
    assert set(raw) == {'rosbag2_bagfile_information'}
    info = raw['rosbag2_bagfile_information']
    times = [t for items in written.values() for t, _ in items]
    total = len(times)
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['relative_file_paths'] == ['run_0.mcap']
    assert info['message_count'] == total
    assert info['starting_time'] == {'nanoseconds_since_epoch': min(times)}
    assert info['duration'] == {'nanoseconds': max(times) - min(times)}
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    assert info['files'] == [{'path': 'run_0.mcap',
                              'starting_time': {'nanoseconds_since_epoch': min(times)},
                              'duration': {'nanoseconds': max(times) - min(times)},
                              'message_count': total}]
    specs = {rm.resolve_topic(s.name): s for s in table}
    seen = set()
    for entry in info['topics_with_message_count']:
        meta = entry['topic_metadata']
        spec = specs[meta['name']]
        seen.add(meta['name'])
        assert meta['type'] == spec.type_name and meta['serialization_format'] == 'cdr'
        assert meta['offered_qos_profiles'] == [dict(spec.qos)]
        assert meta['type_description_hash'] == typestore.hash_rihs01(spec.type_name)
        assert entry['message_count'] == len(written.get(meta['name'], []))
    assert seen == set(specs)
    # rosbags' own reading of the metadata agrees.
    with rosbags_rosbag2.Reader(bag) as reader:
        assert reader.message_count == total
        assert reader.start_time == min(times) and reader.end_time == max(times) + 1
        for conn in reader.connections:
            qos = conn.ext.offered_qos_profiles[0]
            expected = specs[conn.topic].qos
            assert qos.reliability.name.lower() == expected['reliability']
            assert qos.durability.name.lower() == expected['durability']
            assert qos.history.name.lower() == expected['history']
            assert qos.depth == expected['depth']


def test_chunks_are_small(recorded):
    bag, _, written = recorded
    biggest = max(len(serialize_message(m)) for items in written.values() for _, m in items)
    with open(bag / 'run_0.mcap', 'rb') as f:
        summary = make_reader(f).get_summary()
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) > 10
    # A chunk closes once it passes chunk_size (4096): at most one message plus framing beyond.
    # The first one also holds the schema and channel records.
    assert max(c.uncompressed_size for c in chunks[1:]) <= 4096 + biggest + 200
    setup = sum(len(s.data) + 100 for s in summary.schemas.values()) + 1000 * len(summary.channels)
    assert chunks[0].uncompressed_size <= 4096 + biggest + setup


def test_read_helpers_match_what_was_written(recorded):
    bag, _, written = recorded
    got = _by_topic(read_messages(bag))
    for topic, items in written.items():
        assert len(got[topic]) == len(items)
        for (t0, a), (t1, b) in zip(items, got[topic]):
            assert t0 == t1
            assert_same(a, b, topic)
    series = read_series(bag)
    odom = written['/odom']
    np.testing.assert_array_equal(series['/odom'].time, np.array([t for t, _ in odom]) * 1e-9)
    np.testing.assert_array_equal(series['/odom'].fields['position'][:, 0],
                                  [m.pose.pose.position.x for _, m in odom])
    slip = written['/wheels/fl/slip']
    np.testing.assert_array_equal(series['/wheels/fl/slip'].fields['data'],
                                  [m.data for _, m in slip])
    wrench = written['/wheels/rr/wrench']
    np.testing.assert_array_equal(series['/wheels/rr/wrench'].fields['force'][:, 2],
                                  [m.wrench.force.z for _, m in wrench])
    js = written['/joint_states']
    assert series['/joint_states'].fields['names'] == tuple(js[0][1].name)
    np.testing.assert_array_equal(series['/joint_states'].fields['effort'],
                                  [list(m.effort) for _, m in js])


def test_close_is_idempotent_and_write_after_close_fails(tmp_path):
    w = BagWriter(tmp_path / 'b')
    w.add_topic('x', 'std_msgs/msg/Float64')
    w.write_message('x', Float64(data=1.0), 5)
    w.close()
    before = (tmp_path / 'b' / 'b_0.mcap').read_bytes(), (tmp_path / 'b' / 'metadata.yaml').read_text()
    w.close()
    after = (tmp_path / 'b' / 'b_0.mcap').read_bytes(), (tmp_path / 'b' / 'metadata.yaml').read_text()
    assert before == after and w.closed
    with pytest.raises(BagError, match='closed'):
        w.write_message('x', Float64(data=2.0), 6)
    with pytest.raises(BagError, match='closed'):
        w.add_topic('y', 'std_msgs/msg/Float64')


def test_refuses_to_overwrite_an_existing_bag(tmp_path):
    with BagWriter(tmp_path / 'b') as w:
        w.add_topic('x', 'std_msgs/msg/Float64')
    with pytest.raises(BagExistsError, match='already holds a bag'):
        BagWriter(tmp_path / 'b')
    (tmp_path / 'file').write_text('')
    with pytest.raises(BagExistsError, match='not a directory'):
        BagWriter(tmp_path / 'file')
    # An existing empty directory (or one with unrelated files) is fine.
    (tmp_path / 'empty').mkdir()
    (tmp_path / 'empty' / 'notes.txt').write_text('x')
    BagWriter(tmp_path / 'empty').close()
    assert (tmp_path / 'empty' / 'empty_0.mcap').is_file()


def test_relative_and_absolute_names_reach_the_same_topic(tmp_path):
    with BagWriter(tmp_path / 'b', namespace='/rover1') as w:
        assert w.add_topic('odom_x', 'std_msgs/msg/Float64') == '/rover1/odom_x'
        assert w.add_topic('/abs', 'std_msgs/Float64', 'sensor_data') == '/abs'
        w.write('odom_x', serialize_message(Float64(data=1.0)), 1)
        w.write('/rover1/odom_x', serialize_message(Float64(data=2.0)), 2)
        assert w.topics == {'/rover1/odom_x': 'std_msgs/msg/Float64',
                            '/abs': 'std_msgs/msg/Float64'}
        # adding again with the same type is a no-op
        assert w.add_topic('odom_x', 'std_msgs/msg/Float64') == '/rover1/odom_x'
    msgs = list(read_messages(tmp_path / 'b'))
    assert [(t, ts, m.data) for t, ts, m in msgs] == [('/rover1/odom_x', 1, 1.0),
                                                      ('/rover1/odom_x', 2, 2.0)]


@pytest.mark.parametrize('call, pattern', [
    (lambda w: w.write('nope', b'\0\1\0\0', 1), "topic 'nope' was not added"),
    (lambda w: w.write_message('nope', Float64(), 1), "topic 'nope' was not added"),
    (lambda w: w.write_message('x', String(), 1), 'has type std_msgs/msg/Float64'),
    (lambda w: w.write('x', b'\0\1\0\0', -1), 'must be >= 0'),
    (lambda w: w.add_topic('x', 'std_msgs/msg/String'), 'already added with type'),
    (lambda w: w.add_topic('bad name', 'std_msgs/msg/String'), 'invalid topic name'),
    (lambda w: w.add_topic('a//b', 'std_msgs/msg/String'), 'invalid topic name'),
    (lambda w: w.add_topic('y', 'std_msgs/msg/Nope'), 'Nope.msg does not exist'),
    (lambda w: w.add_topic('y', 'std_msgs/msg/String', 'fast'), "unknown QoS preset 'fast'"),
    (lambda w: w.add_topic('y', 'std_msgs/msg/String', {'reliabilty': 'reliable'}),
     'unknown QoS key'),
    (lambda w: w.add_topic('y', 'std_msgs/msg/String', {'durability': 'forever'}),
     'QoS durability'),
    (lambda w: w.add_topic('y', 'std_msgs/msg/String', {'depth': -1}), 'QoS depth'),
    (lambda w: w.add_topic('y', 'std_msgs/msg/String', {'deadline': {'sec': 1}}),
     'QoS deadline'),
    (lambda w: w.add_topic('y', 'std_msgs/msg/String', 3), 'QoS profile must be'),
])
def test_bad_calls_raise_precise_errors(tmp_path, call, pattern):
    with BagWriter(tmp_path / 'b') as w:
        w.add_topic('x', 'std_msgs/msg/Float64')
        with pytest.raises(ValueError, match=pattern):
            call(w)


@pytest.mark.parametrize('kwargs, pattern', [
    ({'chunk_size': 10}, 'chunk_size'), ({'flush_period': 0}, 'flush_period'),
    ({'compression': 'gzip'}, 'compression'), ({'namespace': 'ns'}, 'namespace'),
])
def test_bad_writer_options(tmp_path, kwargs, pattern):
    with pytest.raises(BagError, match=pattern):
        BagWriter(tmp_path / 'b', **kwargs)
    assert not (tmp_path / 'b').exists()


def test_qos_profiles():
    full = qos_profile('clock')
    assert (full['reliability'], full['depth'], full['durability']) == ('best_effort', 1, 'volatile')
    assert full['deadline'] == {'sec': 9223372036, 'nsec': 854775807}
    assert qos_profile({}) == qos_profile('default')
    assert qos_profile('latched') == qos_profile('transient_local')
    assert set(QOS_PRESETS) >= {'default', 'sensor_data', 'clock', 'transient_local'}
    from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy
    from_rclpy = qos_profile(QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                                        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    assert from_rclpy == qos_profile({'depth': 1, 'reliability': 'best_effort',
                                      'durability': 'transient_local'})
    # TopicSpec.rclpy_qos round-trips through qos_profile.
    for spec in rm.topic_table(WHEELS):
        assert qos_profile(spec.rclpy_qos()) == dict(spec.qos)


def test_timed_flush_makes_data_readable_before_close(tmp_path):
    w = BagWriter(tmp_path / 'b', flush_period=0.2)
    w.add_topic('x', 'std_msgs/msg/Float64')
    for i in range(5):
        w.write_message('x', Float64(data=float(i)), i)
    time.sleep(0.25)
    w.write_message('x', Float64(data=5.0), 5)  # triggers the flush of all six
    got = list(read_messages(tmp_path / 'b' / 'b_0.mcap'))
    assert [m.data for _, _, m in got] == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    w.close()


_CHILD = r'''
import sys, time
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64
from terrasim_ros.rosbag import BagWriter
# chunks far larger than the run: only the timed flush makes data readable
w = BagWriter(sys.argv[1], chunk_size=64 * 2**20)
w.add_topic('/x', 'std_msgs/msg/Float64', 'sensor_data')
i = 0
while True:
    # one message at a time, >= 1 ms apart, never a catch-up burst: however long
    # this process is stalled, the writes since the last flush span at most the
    # flush period (0.5 s) of wall time, so at most ~500 messages
    w.write('/x', serialize_message(Float64(data=float(i))), i * 1_000_000)
    i += 1
    print(i, flush=True)
    time.sleep(0.001)
'''


def test_sigkill_loses_at_most_about_the_last_second(tmp_path):
    bag = tmp_path / 'killed'
    child = subprocess.Popen([sys.executable, '-c', _CHILD, str(bag)], stdout=subprocess.PIPE,
                             text=True, env=dict(os.environ))
    try:
        written = 0
        deadline = time.monotonic() + 30
        while written < 2500 and time.monotonic() < deadline:
            line = child.stdout.readline()
            if not line:
                break
            written = int(line)
        os.kill(child.pid, signal.SIGKILL)
        child.wait(10)
    finally:
        if child.poll() is None:
            child.kill()
    assert written >= 2500, f'child wrote only {written} messages'
    path = bag / 'killed_0.mcap'
    assert not (bag / 'metadata.yaml').exists()
    values = []
    with open(path, 'rb') as f:
        from std_msgs.msg import Float64 as F
        from rclpy.serialization import deserialize_message
        try:
            for _, channel, message in NonSeekingReader(f).iter_messages(log_time_order=False):
                assert channel.topic == '/x'
                value = deserialize_message(message.data, F).data
                assert message.log_time == int(value) * 1_000_000
                values.append(value)
        except Exception as exc:  # the truncated last record
            assert 'EndOfFile' in type(exc).__name__ or isinstance(exc, (EOFError, ValueError)), exc
    assert values == [float(i) for i in range(len(values))]
    # Everything older than about the flush period (<= ~500 messages) before the kill
    # is there; 1000 allowed.
    assert len(values) >= written - 1000, (len(values), written)
    # The library's own reader stops cleanly at the truncation.
    assert [m.data for _, _, m in read_messages(bag)] == values


def test_real_engine_run_round_trips_through_a_bag(tmp_path, typestore):
    engine = pytest.importorskip('terrasim_ros.core.engine')
    sim = engine.Simulator('el_dorado_ii', 'toyoura_flat', 'flat')
    sim.reset(0.5, 0.5, 0.3)
    sim.set_body_twist(0.1, 0.05)
    snaps = []
    bag = tmp_path / 'engine'
    table = rm.topic_table(sim.snapshot().wheel_names, include_tf=False)
    with BagWriter(bag) as w:
        rm.add_topics(w, table)
        w.write_message(rm.TERRAIN, rm.terrain_marker(sim.terrain, max_triangles=2000), 0)
        for _ in range(10):
            sim.step(10)
            snap = sim.snapshot()
            snaps.append(snap)
            for topic, msg in rm.snapshot_messages(snap, include_tf=False,
                                                   include_commands=True):
                w.write_message(topic, msg, rm.to_nanoseconds(snap.time))
    odom, slip = [], []
    with rosbags_rosbag2.Reader(bag) as reader:
        for conn, t_ns, raw in reader.messages():
            if conn.topic == '/odom':
                odom.append((t_ns, typestore.deserialize_cdr(raw, conn.msgtype)))
            elif conn.topic == f'/wheels/{snaps[0].wheel_names[0]}/slip':
                slip.append(typestore.deserialize_cdr(raw, conn.msgtype).data)
    assert [t for t, _ in odom] == [rm.to_nanoseconds(s.time) for s in snaps]
    for (_, m), s in zip(odom, snaps):
        p = m.pose.pose.position
        assert [p.x, p.y, p.z] == s.base_position.tolist()
        assert m.child_frame_id == 'base_link' and m.header.frame_id == 'odom'
    assert slip == [float(s.slip[0]) for s in snaps]
