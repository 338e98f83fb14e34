"""
Faults: recordings damaged anywhere, not only cut at the end.

A seeded fuzz flips bytes, overwrites 8-byte fields (in the summary too, where the chunk index
offsets and sizes live) and cuts and pads a small bag; reading it, scoring it and recovering it
may only fail with the project's own errors (BagError, ValidationError), never anything else.
A chunk index whose offset points far outside the file (found by this fuzz: it raised a bare
ValueError from seek) must be a warning in score_bag, calibrate_tracker and retrack_bag; with
the summary's CRC intact, the CRC names the damage first and the file is read linearly.
"""
from __future__ import annotations

import os
from pathlib import Path
import shutil
import struct
import subprocess
import sys

from bag_pkg.errors import BagError
from bag_pkg.metadata import read_metadata_file
from bag_pkg.reader import BagReader
from bag_pkg.recovery import recover_bag
from bag_pkg.writer import BagWriter
from common_pkg import contract
from common_pkg.stamps import ns_to_stamp
from mcap.writer import Writer
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as RosbagsWriter
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import Image
from tracker_pkg.core.synthetic_scene import render_scene, SyntheticScene
from tracker_pkg.errors import TrackerError
from tracker_pkg.image_conversion import fill_image_msg
from tracker_pkg.retrack import retrack_bag
from validation_pkg.errors import ValidationError
from validation_pkg.scoring.bag_input import read_scoring_inputs
from validation_pkg.scoring.synthetic import SyntheticSpec, write_synthetic_bag
import yaml

BIN = Path(sys.executable).parent
COMMANDS = {
    'score_bag': lambda bag, out: [sys.executable, '-m', 'validation_pkg.scoring.score_cli',
                                   str(bag), '--no-plots', '--out', str(out)],
    'calibrate_tracker': lambda bag, out: [str(BIN / 'calibrate_tracker'), str(bag),
                                           '--out', str(out) + '.yaml'],
    'retrack_bag': lambda bag, out: [str(BIN / 'retrack_bag'), str(bag), str(out),
                                     '--no-progress'],
}


@pytest.fixture(scope='module')
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp('damage') / 'good'
    write_synthetic_bag(path, SyntheticSpec(frames=40, image_payload_size=(16, 12),
                                            chunk_size_bytes=4096))
    return path


def _damaged_copy(good: Path, dst: Path, data: bytes) -> Path:
    shutil.copytree(good, dst)
    next(dst.glob('*.mcap')).write_bytes(data)
    return dst


def _damage(data: bytes, rng: np.random.Generator, kind: int) -> bytes:
    b = bytearray(data)
    if kind == 0:      # a few random bytes anywhere
        for _ in range(int(rng.integers(1, 8))):
            b[int(rng.integers(0, len(b)))] = int(rng.integers(0, 256))
    elif kind == 1:    # an 8-byte field overwritten with noise
        o = int(rng.integers(0, len(b) - 8))
        b[o:o + 8] = rng.integers(0, 256, 8, dtype=np.uint8).tobytes()
    elif kind == 2:    # 8-byte fields of the summary set to huge values or zero
        for _ in range(int(rng.integers(1, 4))):
            o = int(rng.integers(int(len(b) * 0.6), len(b) - 8))
            b[o:o + 8] = (int(rng.integers(0, 2**63)) * int(rng.integers(0, 2))).to_bytes(
                8, 'little')
    else:              # cut anywhere and padded with noise
        o = int(rng.integers(8, len(b)))
        b = b[:o] + rng.integers(0, 256, int(rng.integers(0, 64)), dtype=np.uint8).tobytes()
    return bytes(b)


def test_random_damage_only_ever_raises_the_projects_errors(good: Path,
                                                            tmp_path: Path) -> None:
    data = next(good.glob('*.mcap')).read_bytes()
    rng = np.random.default_rng(11)
    surprises = []
    for i in range(240):
        bag = _damaged_copy(good, tmp_path / f'b{i}', _damage(data, rng, i % 4))
        for what, call in (('read', lambda: list(BagReader(bag).messages())),
                           ('score inputs', lambda: read_scoring_inputs(bag, show_progress=False)),
                           ('recover', lambda: recover_bag(bag))):
            try:
                call()
            except (BagError, ValidationError):
                pass
            except Exception as exc:  # noqa: BLE001 - what the test looks for
                surprises.append(f'case {i} {what}: {type(exc).__name__}: {exc}')
        shutil.rmtree(bag)
    assert surprises == []


@pytest.mark.parametrize('summary_crc', ['kept', 'zero'])
@pytest.mark.parametrize('tool', sorted(COMMANDS))
def test_chunk_index_pointing_outside_the_file_is_a_warning(good: Path, tmp_path: Path,
                                                            tool: str, summary_crc: str) -> None:
    data = bytearray(next(good.glob('*.mcap')).read_bytes())
    summary_start = struct.unpack('<Q', data[-28:-20])[0]     # from the footer
    with BagReader(good) as reader:
        offsets = [c.offset for c in reader._chunks]
    pos = data.find(struct.pack('<Q', offsets[len(offsets) // 2]), summary_start)
    assert pos > 0, 'chunk index not found in the summary'
    data[pos:pos + 8] = struct.pack('<Q', 2**63 - 5)
    if summary_crc == 'zero':   # a writer without a summary CRC: the index itself is checked
        data[-12:-8] = bytes(4)
    expected = 'damaged index' if summary_crc == 'zero' else 'summary CRC mismatch'
    bag = _damaged_copy(good, tmp_path / 'bag', bytes(data))
    proc = subprocess.run(COMMANDS[tool](bag, tmp_path / 'out'), env=os.environ.copy(),
                          capture_output=True, text=True, timeout=120)
    # A warning, not an error: the tool finishes (exit 0) and names the damage.
    assert proc.returncode == 0 and 'Traceback' not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert all(line.startswith(f'{tool}: ') for line in lines), proc.stderr
    assert any(line.startswith(f'{tool}: warning: ') and expected in line for line in lines), \
        proc.stderr
    output = {'score_bag': tmp_path / 'out' / 'score.json',
              'calibrate_tracker': tmp_path / 'out.yaml',
              'retrack_bag': tmp_path / 'out' / 'metadata.yaml'}[tool]
    assert output.is_file(), proc.stderr


# -- the same recording in the layouts other rosbag2 versions write --------------------------

HUMBLE_QOS = ('- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n'
              '  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n'
              '  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n'
              '  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n'
              '  avoid_ros_namespace_conventions: false')


def _contents(bag: Path) -> tuple[dict, list]:
    with BagReader(bag) as reader:
        types = {name: t.msg_type for name, t in reader.topics.items()}
        defs = {t: reader.message_definition(t) for t in set(types.values())}
        msgs = [(m.topic, m.data, m.log_time_ns) for m in reader.messages()]
    return {name: (t, defs[t]) for name, t in types.items()}, msgs


def split_copy(good: Path, dst: Path, parts: int = 3) -> Path:
    """Write the recording as a bag split into `parts` files (rosbag2's --max-bag-size)."""
    topics, msgs = _contents(good)
    dst.mkdir()
    names = []
    for i in range(parts):
        part = dst.parent / f'{dst.name}_part{i}'
        with BagWriter(part) as writer:
            for name, (msg_type, _) in topics.items():
                writer.add_topic(name, msg_type)
            for topic, data, t_ns in msgs[i * len(msgs) // parts:(i + 1) * len(msgs) // parts]:
                writer.write(topic, data, t_ns, t_ns)
        names.append(f'{dst.name}_{i}.mcap')
        shutil.move(str(next(part.glob('*.mcap'))), dst / names[-1])
        shutil.rmtree(part)
    info = read_metadata_file(good / 'metadata.yaml')
    info['relative_file_paths'] = names
    (dst / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': info}))
    return dst


def humble_copy(good: Path, dst: Path) -> Path:
    """Write the recording as Humble's rosbag2 writes MCAP: metadata v8, integer QoS."""
    topics, msgs = _contents(good)
    dst.mkdir()
    with open(dst / f'{dst.name}_0.mcap', 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='ros2', library='rosbag2 humble')
        writer.add_metadata('rosbag2', {'serialized_metadata': 'message_count: 0\n'})
        ids = {}
        for name, (msg_type, definition) in topics.items():
            schema = writer.register_schema(msg_type, 'ros2msg', definition.encode())
            ids[name] = writer.register_channel(name, 'cdr', schema,
                                                {'offered_qos_profiles': HUMBLE_QOS})
        for topic, data, t_ns in msgs:
            writer.add_message(ids[topic], t_ns, data, t_ns)
        writer.finish()
    counts = {t: sum(1 for m in msgs if m[0] == t) for t in topics}
    info = {'version': 8, 'storage_identifier': 'mcap',
            'relative_file_paths': [f'{dst.name}_0.mcap'], 'message_count': len(msgs),
            'topics_with_message_count': [
                {'topic_metadata': {'name': t, 'type': ty, 'serialization_format': 'cdr',
                                    'offered_qos_profiles': HUMBLE_QOS},
                 'message_count': counts[t]} for t, (ty, _) in topics.items()],
            'compression_format': '', 'compression_mode': ''}
    (dst / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': info}))
    return dst


def db3_copy(good: Path, dst: Path) -> Path:
    """Write the recording as a sqlite3 bag (the rosbag2 default before Iron), with rosbags."""
    topics, msgs = _contents(good)
    store = get_typestore(Stores.ROS2_HUMBLE)
    with RosbagsWriter(dst, version=8, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conns = {t: writer.add_connection(t, ty, typestore=store)
                 for t, (ty, _) in topics.items()}
        for topic, data, t_ns in msgs:
            writer.write(conns[topic], t_ns, data)
    return dst


LAYOUTS = {'split': split_copy, 'humble_v8': humble_copy, 'sqlite3': db3_copy}


@pytest.fixture(scope='module')
def tracked(good: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Return the good recording with 320x240 images of a band the tracker finds."""
    path = tmp_path_factory.mktemp('layouts') / 'tracked'
    topics, msgs = _contents(good)
    with BagWriter(path) as writer:
        for name, (msg_type, _) in topics.items():
            writer.add_topic(name, msg_type)
        for i, (topic, data, t_ns) in enumerate(msgs):
            if topic == contract.IMAGE_TOPIC:
                scene = SyntheticScene(center_px=(120.0 + 2 * i, 100.0 + i), angle_deg=20.0 + i,
                                       band_length_px=30.0, shaft_width_px=10.0, width=320,
                                       height=240)
                image = Image()
                fill_image_msg(image, render_scene(scene), 'rgb8')
                image.header.stamp = ns_to_stamp(t_ns)
                data = serialize_message(image)
            writer.write(topic, data, t_ns, t_ns)
    return path


@pytest.mark.parametrize('layout', sorted(LAYOUTS))
def test_other_layouts_score_and_retrack_as_the_original(tracked: Path, tmp_path: Path,
                                                         layout: str) -> None:
    good = tracked
    bag = LAYOUTS[layout](good, tmp_path / layout)
    want, got = read_scoring_inputs(good, show_progress=False), read_scoring_inputs(
        bag, show_progress=False)
    assert got.warnings == want.warnings and got.image_count == want.image_count
    np.testing.assert_array_equal(got.k_matrix, want.k_matrix)
    for role in ('truth', 'estimate'):
        for name, series in vars(getattr(want, role)).items():
            np.testing.assert_array_equal(vars(getattr(got, role))[name], series)
    stats = {}
    for source in (good, bag):
        stats[source] = retrack_bag(source, tmp_path / f'retracked_{source.name}')
    assert stats[bag].images == stats[good].images > 0
    assert stats[bag].estimates == stats[good].estimates > 0 and not stats[bag].warnings
    poses = [_contents(tmp_path / f'retracked_{source.name}')[1] for source in (good, bag)]
    estimates = [[m for m in p if m[0] == contract.TRACKER_POSE_TOPIC] for p in poses]
    assert estimates[0] == estimates[1]


def test_unknown_chunk_compression_is_named_before_what_it_causes(good: Path,
                                                                  tmp_path: Path) -> None:
    # A writer with a compression this reader lacks (its summary CRC left out, as the spec
    # allows, so that the chunks are what fails).
    data = bytearray(next(good.glob('*.mcap')).read_bytes().replace(
        b'\x04\x00\x00\x00zstd', b'\x04\x00\x00\x00brot'))
    data[-12:-8] = bytes(4)
    bag = _damaged_copy(good, tmp_path / 'bag', bytes(data))
    with pytest.raises(ValidationError) as err:
        read_scoring_inputs(bag, show_progress=False)
    assert str(err.value).index("unsupported chunk compression 'brot'") < str(err.value).index(
        'no valid camera info')
    with pytest.raises(TrackerError) as err:
        retrack_bag(bag, tmp_path / 'out')
    assert str(err.value).index("unsupported chunk compression 'brot'") < str(err.value).index(
        'no valid camera info')
