"""
The truth and the estimate seen in the image: pixels through K and the in-image angle.

Truth: the marker position projected with K, and the marker's x axis (along the shaft toward
the tip) projected through K (``axis_image_angle_deg``). Estimate: its position projected with
K, and the angle its orientation carries (``quat_wxyz_to_angle_deg``).
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from tracker_pkg.core.image_geometry import (axis_image_angle_deg, project_points,
                                             quat_wxyz_to_angle_deg, quat_wxyz_to_matrix)


def truth_image_samples(k_matrix: ArrayLike, xyz_m: ArrayLike, quat_wxyz: ArrayLike
                        ) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                   NDArray[np.float64]]:
    """
    Return the truth in the image: pixels (N, 2), in-image angle (N,) and rotations (N, 3, 3).

    The angle is the marker's x axis projected through K (the project's convention); NaN
    where the point is behind the camera or the axis points along the line of sight.
    """
    xyz = np.asarray(xyz_m, dtype=np.float64).reshape(-1, 3)
    quats = np.asarray(quat_wxyz, dtype=np.float64).reshape(-1, 4)
    rot = np.stack([quat_wxyz_to_matrix(q) for q in quats]) if len(quats) else \
        np.zeros((0, 3, 3))
    uv = np.full((xyz.shape[0], 2), np.nan)
    angle = np.full(xyz.shape[0], np.nan)
    front = xyz[:, 2] > 1e-9
    if front.any():
        uv[front] = project_points(k_matrix, xyz[front])
    for i in np.flatnonzero(front):
        try:
            angle[i] = axis_image_angle_deg(k_matrix, xyz[i], rot[i][:, 0])
        except ValueError:
            pass
    return uv, angle, rot


def estimate_image_samples(k_matrix: ArrayLike, xyz_m: ArrayLike, quat_wxyz: ArrayLike,
                           shaft_axis: bool = False
                           ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """
    Return the estimate in the image: pixels (N, 2) through K, angle (N,) of its rotation.

    :param shaft_axis: the orientation's x axis is the 3D shaft (stereo): the angle is that
        axis projected through K, as the truth's; else the orientation is Rz(in-image angle).
    """
    xyz = np.asarray(xyz_m, dtype=np.float64).reshape(-1, 3)
    uv = np.full((xyz.shape[0], 2), np.nan)
    front = xyz[:, 2] > 1e-9
    if front.any():
        uv[front] = project_points(k_matrix, xyz[front])
    angle = np.full(xyz.shape[0], np.nan)
    if shaft_axis:
        _, angle, _ = truth_image_samples(k_matrix, xyz, quat_wxyz)
        return uv, angle
    for i, q in enumerate(np.asarray(quat_wxyz, dtype=np.float64).reshape(-1, 4)):
        if np.linalg.norm(q) > 1e-9:
            try:
                angle[i] = quat_wxyz_to_angle_deg(q)
            except ValueError:
                pass
    return uv, angle
