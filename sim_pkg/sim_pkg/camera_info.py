"""
The cameras' sensor_msgs/CameraInfo: the mono camera's, or a rectified stereo pair's.

K from the model's camera (`sim_pkg.simulator.camera_matrix`), R the identity, D the
scenario's lens distortion (zeros by default). Mono: P = [K | 0]. Stereo (ROS's convention,
the left eye the reference): both eyes have the same K, R = I and D, the left P = [K | 0],
the right P with Tx = P[0, 3] = -fx * baseline (`sim_pkg.stereo.projection_matrix`); each
eye's frame_id is its optical frame.
"""
from __future__ import annotations

from typing import Sequence

from common_pkg.contract import OPTICAL_FRAME, STEREO_EYES, stereo_optical_frame
import numpy as np
from numpy.typing import NDArray
from sensor_msgs.msg import CameraInfo
from sim_pkg.stereo import projection_matrix

IDENTITY_R = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]


def camera_info(k: NDArray[np.float64], width: int, height: int,
                distortion: Sequence[float], frame_id: str = OPTICAL_FRAME,
                p: NDArray[np.float64] | None = None) -> CameraInfo:
    """Return a camera's CameraInfo (plumb_bob; P = [K | 0] unless given), stamp unset."""
    msg = CameraInfo()
    msg.header.frame_id = frame_id
    msg.width, msg.height = width, height
    # the published image is distorted by the scenario's lens (zeros: the ideal pinhole)
    msg.distortion_model = 'plumb_bob'
    msg.d = [float(c) for c in distortion]
    msg.k = [float(v) for v in np.asarray(k).reshape(-1)]
    msg.r = list(IDENTITY_R)
    if p is None:
        p = np.hstack([np.asarray(k), np.zeros((3, 1))])
    msg.p = [float(v) for v in np.asarray(p).reshape(-1)]
    return msg


def stereo_camera_infos(k: NDArray[np.float64], width: int, height: int,
                        distortion: Sequence[float], baseline_m: float
                        ) -> dict[str, CameraInfo]:
    """Return the rectified pair's CameraInfo by eye (``left``, ``right``), stamps unset."""
    return {eye: camera_info(k, width, height, distortion, stereo_optical_frame(eye),
                             projection_matrix(k, eye, baseline_m)) for eye in STEREO_EYES}
