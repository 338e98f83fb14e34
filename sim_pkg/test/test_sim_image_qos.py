"""The camera images' QoS: sensor data on one host, reliable and 1 s deep across a network."""
from rclpy.qos import HistoryPolicy, qos_profile_sensor_data, ReliabilityPolicy
from sim_pkg.sim_node import image_qos_profile, RELIABLE_IMAGE_DEPTH


def test_best_effort_images_are_sensor_data():
    assert image_qos_profile(False) == qos_profile_sensor_data


def test_reliable_images_are_kept_one_second_at_30_hz():
    qos = image_qos_profile(True)
    assert qos.reliability == ReliabilityPolicy.RELIABLE
    assert qos.history == HistoryPolicy.KEEP_LAST
    # a KEEP_LAST writer forgets unacknowledged images beyond its depth: 30 frames, 1 s at
    # 30 Hz, for a reader waiting on a lost fragment or starved of CPU
    assert qos.depth == RELIABLE_IMAGE_DEPTH == 30
