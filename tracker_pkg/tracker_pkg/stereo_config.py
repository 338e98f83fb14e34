"""
tracker_node's stereo parameters: the camera mode, the eyes' topics, pairing, triangulation.

Pure (no rclpy): node_config adds STEREO_PARAMETERS to the node's table and builds the
StereoSettings with `stereo_settings_from_values`. Mono (``camera_mode: mono``, the default)
ignores every other entry here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from common_pkg.contract import (LEFT_CAMERA_INFO_TOPIC, LEFT_IMAGE_TOPIC, LEFT_OPTICAL_FRAME,
                                 RIGHT_CAMERA_INFO_TOPIC, RIGHT_IMAGE_TOPIC)
from common_pkg.params import ParamSpec
from tracker_pkg.core.stereo import StereoConfig

CAMERA_MODES = ('mono', 'stereo')
_S = StereoConfig()

STEREO_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('camera_mode', 'mono',
              'mono: one camera (image_topic, camera_info_topic); stereo: the rectified pair '
              '(left_*, right_* topics), paired by stamp and triangulated', choices=CAMERA_MODES),
    ParamSpec('left_image_topic', LEFT_IMAGE_TOPIC, 'stereo: left eye images'),
    ParamSpec('right_image_topic', RIGHT_IMAGE_TOPIC, 'stereo: right eye images'),
    ParamSpec('left_camera_info_topic', LEFT_CAMERA_INFO_TOPIC,
              'stereo: left eye camera info (P = K [I | 0])'),
    ParamSpec('right_camera_info_topic', RIGHT_CAMERA_INFO_TOPIC,
              'stereo: right eye camera info (P with Tx = -fx * baseline)'),
    ParamSpec('stereo_frame_id', LEFT_OPTICAL_FRAME,
              'stereo: frame of the estimates (the left eye optical frame)'),
    ParamSpec('stereo_max_pending', 4,
              'stereo: images of one eye waiting for their partner at most (older: unpaired)',
              1, 100),
    ParamSpec('stereo_max_age_ms', 200.0,
              'stereo: an image waits for its partner at most this long behind the newest '
              'stamp (ms)', 0.0, 10000.0),
    ParamSpec('stereo_point_sigma_px', _S.point_sigma_px,
              "stereo: standard deviation of the band centre's disparity (px)", 1e-3, 100.0),
    ParamSpec('stereo_line_sigma_px', _S.line_sigma_px,
              "stereo: standard deviation of the shaft line's offset across it (px)",
              1e-3, 100.0),
    ParamSpec('stereo_min_epipolar_angle_deg', _S.min_epipolar_angle_deg,
              'stereo: a shaft closer than this to the image rows takes its axis from the '
              "band's end points (flagged)", 0.0, 89.0),
    ParamSpec('stereo_max_row_error_px', 3.0,
              "stereo: the right band's row must be within this of the left's (px)",
              0.1, 100.0),
)
STEREO_TOPIC_PARAMETERS = ('left_image_topic', 'right_image_topic', 'left_camera_info_topic',
                           'right_camera_info_topic')


@dataclass(frozen=True)
class StereoSettings:
    """The stereo mode's topics, frame, pairing bounds and triangulation."""

    left_image_topic: str = LEFT_IMAGE_TOPIC
    right_image_topic: str = RIGHT_IMAGE_TOPIC
    left_camera_info_topic: str = LEFT_CAMERA_INFO_TOPIC
    right_camera_info_topic: str = RIGHT_CAMERA_INFO_TOPIC
    frame_id: str = LEFT_OPTICAL_FRAME
    max_pending: int = 4
    max_age_ms: float = 200.0
    triangulation: StereoConfig = StereoConfig()
    max_row_error_px: float = 3.0


def stereo_settings_from_values(v: Mapping[str, Any]) -> StereoSettings:
    """Return the StereoSettings of checked parameter values."""
    return StereoSettings(
        left_image_topic=v['left_image_topic'], right_image_topic=v['right_image_topic'],
        left_camera_info_topic=v['left_camera_info_topic'],
        right_camera_info_topic=v['right_camera_info_topic'], frame_id=v['stereo_frame_id'],
        max_pending=v['stereo_max_pending'], max_age_ms=v['stereo_max_age_ms'],
        triangulation=StereoConfig(v['stereo_point_sigma_px'], v['stereo_line_sigma_px'],
                                   v['stereo_min_epipolar_angle_deg']),
        max_row_error_px=v['stereo_max_row_error_px'])
