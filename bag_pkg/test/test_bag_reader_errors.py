"""Every error case of BagReader: missing, not a bag, not MCAP, truncated, corrupt, empty."""
from pathlib import Path
import shutil

from bag_pkg import mcap_io
from bag_pkg.errors import BagFormatError, BagNotFoundError
from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
from bag_test_data import POSE, TYPES, write_recording
from common_pkg.errors import ProjectError
import pytest
from rosbags.rosbag2 import Reader as RosbagsReader


def test_missing_path(tmp_path: Path):
    with pytest.raises(BagNotFoundError, match='does not exist'):
        BagReader(tmp_path / 'nothing')


def test_directory_without_metadata_or_mcap(tmp_path: Path):
    (tmp_path / 'empty_dir').mkdir()
    with pytest.raises(BagFormatError, match='not a rosbag2 bag'):
        BagReader(tmp_path / 'empty_dir')


def test_directory_with_mcap_but_no_metadata_points_to_recover_bag(tmp_path: Path):
    write_recording(tmp_path / 'bag', frames=3)
    (tmp_path / 'bag' / 'metadata.yaml').unlink()
    with pytest.raises(BagFormatError, match='recover_bag'):
        BagReader(tmp_path / 'bag')
    with BagReader(tmp_path / 'bag' / 'bag_0.mcap') as reader:   # the file itself still reads
        assert reader.message_count == 12
        assert reader.metadata['message_count'] == 12   # from the embedded rosbag2 record


def test_file_that_is_not_mcap(tmp_path: Path):
    path = tmp_path / 'notes.mcap'
    path.write_text('hello, this is not a recording\n')
    with pytest.raises(BagFormatError, match='not an MCAP file'):
        BagReader(path)


def test_empty_file(tmp_path: Path):
    path = tmp_path / 'zero.mcap'
    path.touch()
    with pytest.raises(BagFormatError, match='empty'):
        BagReader(path)


def test_metadata_yaml_that_is_not_rosbag2(tmp_path: Path):
    write_recording(tmp_path / 'bag', frames=2)
    (tmp_path / 'bag' / 'metadata.yaml').write_text('just: [some, yaml]\n')
    with pytest.raises(BagFormatError, match='rosbag2_bagfile_information'):
        BagReader(tmp_path / 'bag')
    (tmp_path / 'bag' / 'metadata.yaml').write_text(': : :\n  - [\n')
    with pytest.raises(BagFormatError, match='not valid YAML'):
        BagReader(tmp_path / 'bag')


def test_metadata_yaml_nested_too_deeply_is_a_bag_error_in_one_line(tmp_path: Path):
    write_recording(tmp_path / 'bag', frames=2)
    (tmp_path / 'bag' / 'metadata.yaml').write_text('a: ' + '[' * 500 + ']' * 500 + '\n')
    with pytest.raises(BagFormatError, match='nested too deeply') as info:
        BagReader(tmp_path / 'bag')
    assert '\n' not in str(info.value) and isinstance(info.value, ProjectError)


def test_metadata_naming_a_missing_file(tmp_path: Path):
    write_recording(tmp_path / 'bag', frames=2)
    (tmp_path / 'bag' / 'bag_0.mcap').unlink()
    with pytest.raises(BagFormatError, match='missing'):
        BagReader(tmp_path / 'bag')


def chunk_contents(path: Path) -> list:
    """Return [(chunk, [(topic, log_time), ...])] of a finished file, in file order."""
    with BagReader(path) as reader:
        topic_of = {cid: ch.topic for cid, ch in reader._channels.items()}
        out = []
        for chunk in sorted(reader._chunks, key=lambda c: c.offset):
            records = mcap_io.read_chunk_records(reader._stream, chunk)
            out.append((chunk, [(topic_of[m[0]], m[2])
                                for m in mcap_io.iter_chunk_messages(records)]))
    return out


def test_truncated_file_is_read_up_to_the_damage_with_a_warning(tmp_path: Path):
    write_recording(tmp_path / 'bag', frames=40, image_size=(320, 240),
                    chunk_size_bytes=300_000)
    path = tmp_path / 'bag' / 'bag_0.mcap'
    contents = chunk_contents(path)
    cut_chunk = contents[len(contents) // 2][0]
    cut_at = cut_chunk.offset + cut_chunk.length // 2
    with open(path, 'r+b') as stream:
        stream.truncate(cut_at)
    expected = sorted(m for chunk, msgs in contents if chunk.offset + chunk.length <= cut_at
                      for m in msgs)
    with BagReader(tmp_path / 'bag') as reader:
        assert reader.truncated
        assert any('truncated' in w or 'cut' in w for w in reader.warnings)
        got = [(m.topic, m.log_time_ns) for m in reader.messages()]
    assert got == sorted(got, key=lambda m: m[1])
    assert sorted(got) == expected and expected


def test_corrupt_chunk_is_skipped_with_a_warning(tmp_path: Path):
    write_recording(tmp_path / 'bag', frames=10)
    path = tmp_path / 'bag' / 'bag_0.mcap'
    with BagReader(path) as reader:
        first = min(reader._chunks, key=lambda c: c.offset)
        total = reader.message_count
    with open(path, 'r+b') as stream:
        stream.seek(first.data_offset + 4)
        stream.write(b'\xff' * 16)   # garble the zstd frame
    with BagReader(tmp_path / 'bag') as reader:
        got = list(reader.messages())
        assert reader.truncated and any('skipped' in w for w in reader.warnings)
    assert 0 < len(got) < total


def test_empty_bag(tmp_path: Path):
    with BagWriter(tmp_path / 'empty') as writer:
        writer.add_topic(POSE, TYPES[POSE])
    with BagReader(tmp_path / 'empty') as reader:
        assert reader.topics[POSE].message_count == 0
        assert list(reader.messages()) == []
        assert reader.metadata['message_count'] == 0
        assert not reader.truncated
    with RosbagsReader(tmp_path / 'empty') as reader:
        assert reader.message_count == 0
        assert [c.topic for c in reader.connections] == [POSE]


def test_bag_without_any_topic(tmp_path: Path):
    BagWriter(tmp_path / 'none').close()
    with BagReader(tmp_path / 'none') as reader:
        assert reader.topics == {} and list(reader.messages()) == []


def test_copy_of_bag_directory_reads_under_its_new_name(tmp_path: Path):
    write_recording(tmp_path / 'bag', frames=2)
    shutil.copytree(tmp_path / 'bag', tmp_path / 'other')
    with BagReader(tmp_path / 'other') as reader:
        assert reader.message_count == 8
