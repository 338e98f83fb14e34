"""The scorer reads the visibility mask of a compressed camera's recording (PNG) as the raw one."""
from pathlib import Path

from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
from common_pkg.contract import TRUTH_MARKER_MASK_COMPRESSED_TOPIC, TRUTH_MARKER_MASK_TOPIC
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Image
from sim_pkg.mask_transport import mask_message
from validation_pkg.scoring.bag_input import read_scoring_inputs
from validation_pkg.scoring.evaluate import ScoreOptions
from validation_pkg.scoring.score import score_bag
from validation_pkg.scoring.synthetic import SyntheticSpec, write_synthetic_bag

FRAMES = 40
OPTIONS = ScoreOptions(plots=False, show_progress=False)


def _as_png_recording(raw: Path, out: Path) -> int:
    """Copy a recording with its raw mask replaced by the PNG one; return the masks copied."""
    copied = 0
    with BagReader(raw) as reader, BagWriter(out) as writer:
        for name, info in reader.topics.items():
            if name == TRUTH_MARKER_MASK_TOPIC:
                writer.add_topic(TRUTH_MARKER_MASK_COMPRESSED_TOPIC,
                                 'sensor_msgs/msg/CompressedImage')
            else:
                writer.add_topic(name, info.msg_type)
        for msg in reader.messages():
            if msg.topic != TRUTH_MARKER_MASK_TOPIC:
                writer.write(msg.topic, bytes(msg.data), msg.log_time_ns, msg.publish_time_ns)
                continue
            img = deserialize_message(bytes(msg.data), Image)
            mask = np.frombuffer(bytes(img.data), dtype=np.uint8).reshape(img.height, img.width)
            writer.write(TRUTH_MARKER_MASK_COMPRESSED_TOPIC,
                         serialize_message(mask_message(mask, img.header, True)),
                         msg.log_time_ns, msg.publish_time_ns)
            copied += 1
    return copied


def test_png_mask_gives_the_raw_mask_counts_and_detection(tmp_path: Path):
    # visible, a quarter visible, hidden, out of view, visible again
    fractions = [1.0] * 15 + [0.25] * 5 + [0.0] * 10 + [float('nan')] * 5 + [1.0] * 5
    spec = SyntheticSpec(frames=FRAMES, lost_frames=list(range(20, 30)),
                         mask_visible_fraction=fractions)
    write_synthetic_bag(tmp_path / 'raw', spec)
    assert _as_png_recording(tmp_path / 'raw', tmp_path / 'png') == FRAMES
    raw = read_scoring_inputs(tmp_path / 'raw', show_progress=False).mask
    png = read_scoring_inputs(tmp_path / 'png', show_progress=False).mask
    assert len(raw) == len(png) == FRAMES
    for field in ('t_ns', 'visible_px', 'occluded_px'):
        assert np.array_equal(getattr(raw, field), getattr(png, field)), field
    assert raw.visible_px[15] == 25 and raw.occluded_px[15] == 75
    det_raw = score_bag(tmp_path / 'raw', tmp_path / 'out_raw', OPTIONS).scores['detection']
    det_png = score_bag(tmp_path / 'png', tmp_path / 'out_png', OPTIONS).scores['detection']
    assert det_png['visibility_source'] == 'mask'
    assert det_png == det_raw
