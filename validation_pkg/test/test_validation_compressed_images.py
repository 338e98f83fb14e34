"""The validation side reads compressed recordings: score_bag's frame count, strips, Table I."""
from __future__ import annotations

import argparse
from pathlib import Path
from types import SimpleNamespace

from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
import cv2
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CompressedImage
from sim_pkg.compressed_image import encode_jpeg, JPEG_FORMAT
from validation_pkg.errors import PipelineError
from validation_pkg.experiments.table1 import make_table1, Table1Error
from validation_pkg.experiments.table1_cli import main as table1_main
from validation_pkg.matrix.strips import read_frames
from validation_pkg.pipeline.network_run import add_network_arguments, NetworkSetup
from validation_pkg.scoring.bag_input import read_scoring_inputs
from validation_pkg.scoring.synthetic import SyntheticSpec, write_synthetic_bag

COMPRESSED = '/ECM/camera/image_raw/compressed'
FRAMES = 12


def _frame(i: int) -> np.ndarray:
    rgb = np.zeros((48, 64, 3), np.uint8)
    rgb[..., 0] = 10 * i
    rgb[8:20, 4 + i:30 + i, 1] = 200
    return rgb


def _png(rgb: np.ndarray) -> bytes:
    ok, data = cv2.imencode('.png', cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    assert ok
    return data.tobytes()


@pytest.fixture(scope='module')
def compressed_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[int]]:
    """Return a recording whose only images are PNG CompressedImage, and their stamps."""
    folder = tmp_path_factory.mktemp('compressed')
    plain = folder / 'plain'
    write_synthetic_bag(plain, SyntheticSpec(frames=FRAMES, image_payload_size=None))
    out = folder / 'bag'
    stamps = []
    with BagReader(plain) as reader, BagWriter(out) as writer:
        for name, info in reader.topics.items():
            writer.add_topic(name, info.msg_type)
        writer.add_topic(COMPRESSED, 'sensor_msgs/msg/CompressedImage')
        for msg in reader.messages():
            writer.write(msg.topic, msg.data, msg.log_time_ns, msg.publish_time_ns)
            if msg.topic == '/ECM/camera/camera_info':
                t_ns = msg.publish_time_ns
                img = CompressedImage(format='bgr8; png compressed bgr8',
                                      data=_png(_frame(len(stamps))))
                img.header.stamp.sec, img.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
                writer.write(COMPRESSED, serialize_message(img), msg.log_time_ns, t_ns)
                stamps.append(t_ns)
    return out, stamps


def test_score_counts_the_compressed_images(compressed_bag: tuple) -> None:
    bag, stamps = compressed_bag
    inputs = read_scoring_inputs(bag, show_progress=False)
    assert inputs.image_count == len(stamps) == FRAMES
    assert not [w for w in inputs.warnings if 'no image topic' in w]


def test_worst_frame_strips_read_compressed_frames(compressed_bag: tuple) -> None:
    bag, stamps = compressed_bag
    wanted = [stamps[2], stamps[7]]
    frames = read_frames(bag, wanted)
    assert sorted(frames) == sorted(wanted)
    assert np.array_equal(frames[stamps[2]], _frame(2))     # PNG: exact, in RGB order
    assert np.array_equal(frames[stamps[7]], _frame(7))


def test_table1_through_jpeg_stays_near_the_raw_areas() -> None:
    raw = make_table1((0.0, 0.08))
    jpeg = make_table1((0.0, 0.08), jpeg_quality=75)
    for r, j in zip(raw, jpeg):
        assert r.distance_cm == j.distance_cm
        for name in ('none', 'erode', 'dilate'):
            # measured at quality 75: JPEG's ringing adds 0.5 to 5.8 % to the area (q50:
            # 2.5 to 7.3 %); bound at 2x the largest
            assert j.area_px[name] == pytest.approx(r.area_px[name], rel=0.12), name
            assert j.area_px[name] != r.area_px[name]      # the JPEG frame was measured
    assert jpeg[-1].area_px['none'] > 1.5 * jpeg[0].area_px['none']   # the growth is kept
    with pytest.raises(Table1Error, match='JPEG quality 0 is outside 1..100'):
        make_table1((0.0,), jpeg_quality=0)


def test_table1_cli_refuses_a_bad_jpeg_quality_in_one_line(tmp_path: Path, capsys) -> None:
    assert table1_main(['--out', str(tmp_path), '--jpeg-quality', '101']) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ['paper_table1: error: --jpeg-quality 101 is out of range 1..100']


def test_jpeg_in_the_strips_reads_as_the_tracker_does(tmp_path: Path) -> None:
    rgb = _frame(3)
    with BagWriter(tmp_path / 'b') as writer:
        writer.add_topic(COMPRESSED, 'sensor_msgs/msg/CompressedImage')
        img = CompressedImage(format=JPEG_FORMAT, data=encode_jpeg(rgb, 95))
        img.header.stamp.sec = 5
        writer.write(COMPRESSED, serialize_message(img), 5_000_000_000)
    got = read_frames(tmp_path / 'b', [5_000_000_000])[5_000_000_000]
    assert got.shape == rgb.shape
    assert np.abs(got.astype(int) - rgb).mean() < 3.0   # JPEG at 95: a few grey levels


def _network_setup(*argv: str) -> NetworkSetup:
    parser = argparse.ArgumentParser()
    add_network_arguments(parser)
    return NetworkSetup(parser.parse_args(list(argv)), lambda rel: Path(rel))


def test_run_pipeline_jpeg_quality_reaches_the_simulator_only() -> None:
    net = _network_setup('--image-transport', 'compressed', '--jpeg-quality', '75')
    names = ('sim_node', 'tracker_node', 'recorder_node')
    nodes = [SimpleNamespace(name=n, command=[n]) for n in names]
    net.place(nodes)
    commands = {n.name: n.command for n in nodes}
    assert 'jpeg_quality:=75' in commands['sim_node']
    assert 'image_transport:=compressed' in commands['tracker_node']
    assert not any('jpeg_quality' in c for c in commands['tracker_node'])
    assert commands['recorder_node'] == ['recorder_node']


@pytest.mark.parametrize('argv, words', [
    (('--jpeg-quality', '75'), '--jpeg-quality needs --image-transport compressed'),
    (('--image-transport', 'compressed', '--jpeg-quality', '0'), '--jpeg-quality 0: expected'),
])
def test_run_pipeline_refuses_a_jpeg_quality_it_cannot_use(argv: tuple, words: str) -> None:
    with pytest.raises(PipelineError, match=words):
        _network_setup(*argv)
