"""
A full disk under BagWriter: a clear error, and what was written stays readable and recoverable.

The disk is a real 2 MiB tmpfs mounted for the test (the tests run as root); writes into it get
ENOSPC from the kernel like on any full file system.
"""
import os
from pathlib import Path
import subprocess

from bag_pkg.errors import BagWriteError
from bag_pkg.reader import BagReader
from bag_pkg.recovery import recover_bag
from bag_pkg.writer import BagWriter
from bag_test_data import IMAGE, image_bytes, POSE, pose_bytes, TYPES
import pytest
from rosbags.rosbag2 import Reader as RosbagsReader


@pytest.fixture
def small_disk(tmp_path: Path):
    mount_point = tmp_path / 'small_disk'
    mount_point.mkdir()
    subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=2m', 'tmpfs', str(mount_point)],
                   check=True, capture_output=True)
    try:
        yield mount_point
    finally:
        subprocess.run(['umount', '-l', str(mount_point)], check=False, capture_output=True)


def _fill_until_error(writer: BagWriter) -> tuple:
    written, error = [], None
    for i in range(20):
        try:
            writer.write(POSE, pose_bytes(i), 1000 + 2 * i)
            written.append((POSE, 1000 + 2 * i))
            writer.write(IMAGE, image_bytes(i), 1001 + 2 * i)   # 900 KiB, incompressible
            written.append((IMAGE, 1001 + 2 * i))
        except BagWriteError as err:
            error = err
            break
    return written, error


def _new_writer(path: Path) -> BagWriter:
    writer = BagWriter(path, chunk_size_bytes=500_000)
    writer.add_topic(POSE, TYPES[POSE])
    writer.add_topic(IMAGE, TYPES[IMAGE])
    return writer


def test_full_disk_gives_clear_error_and_a_finished_bag_of_what_was_written(small_disk):
    bag = small_disk / 'bag'
    writer = _new_writer(bag)
    attempted, error = _fill_until_error(writer)
    assert error is not None and 'disk full' in str(error)
    with pytest.raises(BagWriteError, match='writer stopped'):
        writer.write(POSE, pose_bytes(99), 5000)
    committed = writer.topic_stats
    assert committed[IMAGE].messages >= 1
    writer.close()   # finishing needs little space: the failed chunk was cut off the file
    assert writer.error is error
    with BagReader(bag) as reader:
        assert not reader.truncated
        got = [(m.topic, m.log_time_ns) for m in reader.messages()]
        assert {t: i.message_count for t, i in reader.topics.items()} == {
            t: s.messages for t, s in committed.items()}
    assert set(got) <= set(attempted) and len(got) == sum(s.messages for s in committed.values())
    with RosbagsReader(bag) as reader:
        assert reader.message_count == len(got)


def test_disk_still_full_at_close_leaves_a_recoverable_file(small_disk):
    bag = small_disk / 'bag'
    writer = _new_writer(bag)
    _, error = _fill_until_error(writer)
    assert error is not None
    committed = sum(s.messages for s in writer.topic_stats.values())
    filler = small_disk / 'filler'
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT)   # take the last free bytes
    try:
        while True:
            os.write(fd, b'\0' * 512)
    except OSError:
        pass
    finally:
        os.close(fd)
    with pytest.raises(BagWriteError, match='recover_bag'):
        writer.close()
    assert not (bag / 'metadata.yaml').exists()
    with BagReader(writer.file_path) as reader:   # readable as it is, with a warning
        assert reader.truncated and reader.warnings
        assert len(list(reader.messages())) == committed
    with pytest.raises(BagWriteError):
        recover_bag(bag)   # still no space: a clear error, the file stays as it was
    filler.unlink()
    report = recover_bag(bag)
    assert report.messages_kept == committed
    with RosbagsReader(bag) as reader:
        assert reader.message_count == committed
    assert os.path.getsize(writer.file_path) == report.bytes_after
