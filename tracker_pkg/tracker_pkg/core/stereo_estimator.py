"""
The stereo tracker: the left eye's Estimator, the right eye's Tracker, and the triangulation.

`StereoEstimator.step(t_ns, rgb_left, rgb_right)` runs, on one pair:

- the left image through the mono `Estimator` (gate, filter, status: the left eye decides
  whether the band is tracked, predicted or lost, exactly as in mono);
- the right image through a bare `Tracker`, its candidates gated on the left band's row and the
  last disparity (a rectified pair: the band is on the same image row in both eyes);
- when both see the whole band (left accepted, neither partial, the rows agree within
  `max_row_error_px`), `stereo.triangulate_band`: the 3D centre and the shaft's axis in the
  left optical frame.

The pose (`StereoEstimate.pose_xyz_m`, `pose_quat_wxyz`): the triangulated one; when the right
eye does not confirm a tracked left band, the left eye's own cylinder-model 3D (its depth and
axis; `source` says which); when the left eye predicts, the prediction's pixel at the last
stereo depth with the last stereo axis. Its orientation's x axis is the shaft toward the tip
(`stereo.axis_to_quat_wxyz`); the in-image angle of the left image is the Estimate's.

Pure numpy/OpenCV; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import math

import numpy as np
from numpy.typing import NDArray
from tracker_pkg.core.estimator import Estimate, Estimator, TRACKED
from tracker_pkg.core.image_geometry import angle_deg_to_direction
from tracker_pkg.core.stereo import (axis_to_quat_wxyz, BandView, StereoBand, StereoCameras,
                                     StereoConfig, triangulate_band)
from tracker_pkg.core.tracker import Expectation, Tracker, TrackerConfig, TrackResult

# Where a stereo pose came from (StereoEstimate.source).
SOURCE_STEREO = 'stereo'
SOURCE_LEFT_CYLINDER = 'left_cylinder'
SOURCE_PREDICTED = 'predicted'


@dataclass(frozen=True)
class StereoEstimate:
    """
    One pair's answer.

    left: the left eye's Estimate (status, filter, the in-image angle); right: the right eye's
    TrackResult; band: the triangulation (None when the pair was not triangulated);
    pose_xyz_m / pose_quat_wxyz: what the PoseStamped carries (None when lost); source: where
    the pose came from; rejected: why the right eye's band was not used (empty: it was).
    """

    left: Estimate
    right: TrackResult | None
    band: StereoBand | None
    pose_xyz_m: tuple[float, float, float] | None
    pose_quat_wxyz: tuple[float, float, float, float] | None
    axis: tuple[float, float, float] | None
    source: str
    rejected: str = ''


def right_tracker(config: TrackerConfig) -> Tracker:
    """Return the right eye's Tracker: the left's settings, without its own depth (unused)."""
    return Tracker(config.with_changes(depth_source='fixed'))


def _view(tracker: Tracker, r: TrackResult) -> BandView:
    """Return a TrackResult's band in its ideal image."""
    pts = [r.centroid_px, *(r.caps_px or ())]
    # Undistorted: an array; else the points as they are (numpy on three points costs more).
    ideal = tracker.undistort_px(pts) if tracker.distorted else pts
    caps = None
    if r.caps_px is not None:
        caps = ((float(ideal[1][0]), float(ideal[1][1])), (float(ideal[2][0]),
                                                           float(ideal[2][1])))
    return BandView((float(ideal[0][0]), float(ideal[0][1])), r.direction, caps)


class StereoEstimator:
    """Track the band in both eyes of a rectified pair and triangulate it."""

    def __init__(self, left: Estimator, right: Tracker, cameras: StereoCameras | None = None,
                 config: StereoConfig = StereoConfig(), max_row_error_px: float = 3.0
                 ) -> None:
        """Wrap the left eye's Estimator and the right eye's Tracker (cameras: set_cameras)."""
        self.left = left
        self.right = right
        if config.band_radius_m is None:
            # The measured centres are the silhouettes' middles: the band's radius corrects them.
            config = replace(config, band_radius_m=left.tracker.config.band_radius_m)
        self.config = config
        self.max_row_error_px = float(max_row_error_px)
        self.cameras: StereoCameras | None = None
        self._depth_m: float | None = None
        self._axis: tuple[float, float, float] | None = None
        self._disparity_px: float | None = None
        self.triangulated = 0
        self.rejected = 0
        if cameras is not None:
            self.set_cameras(cameras)

    def set_cameras(self, cameras: StereoCameras) -> None:
        """Set the pair's projections (the eyes' trackers get their K)."""
        self.cameras = cameras
        self.left.tracker.set_camera_matrix(cameras.k_left)
        self.right.set_camera_matrix(cameras.k_right)

    def reset(self) -> None:
        """Forget both eyes' state and the last stereo depth and axis."""
        self.left.reset()
        self.right.reset()
        self._depth_m = self._axis = self._disparity_px = None

    def _expect_right(self, e: Estimate) -> None:
        """Gate the right eye's candidates on the left band's row and the last disparity."""
        raw = e.raw
        if not raw.found or self._disparity_px is None:
            self.right.expect(None)
            return
        u, v = raw.centroid_px
        radius = max(self.left.config.min_gate_radius_px, 2.0 * math.sqrt(raw.band_area_px))
        self.right.expect(Expectation((u - self._disparity_px, v), radius, raw.band_area_px,
                                      self.left.config.area_factor))

    def step(self, t_ns: int, rgb_left: NDArray[np.uint8], rgb_right: NDArray[np.uint8]
             ) -> StereoEstimate:
        """Track one pair stamped t_ns and return its StereoEstimate."""
        if self.cameras is None:
            raise ValueError('StereoEstimator.step before set_cameras: no stereo geometry')
        e = self.left.step(t_ns, rgb_left)
        if e.pose_uv_angle is None:
            self.right.reset()
            return StereoEstimate(e, None, None, None, None, None, '')
        self._expect_right(e)
        r = self.right.track(rgb_right)
        band, rejected = None, ''
        raw = e.raw
        if not (e.status == TRACKED and e.accepted and not raw.partial):
            rejected = 'left: no full band measured'
        elif not r.found:
            rejected = 'right: band not found'
        elif r.partial:
            rejected = 'right: the band touches the image border'
        else:
            left_view, right_view = _view(self.left.tracker, raw), _view(self.right, r)
            if abs(left_view.centre_px[1] - right_view.centre_px[1]) > self.max_row_error_px:
                rejected = "right: not on the left band's row"
            else:
                try:
                    band = triangulate_band(self.cameras, left_view, right_view, self.config)
                except ValueError as exc:
                    rejected = f'right: {exc}'
        if band is not None:
            self.triangulated += 1
            self._depth_m = band.xyz_m[2]
            self._axis = band.axis
            self._disparity_px = band.disparity_px
            return StereoEstimate(e, r, band, band.xyz_m, axis_to_quat_wxyz(band.axis),
                                  band.axis, SOURCE_STEREO)
        self.rejected += rejected != 'left: no full band measured'
        if not r.found:
            self.right.forget_search_box()
        if e.status == TRACKED and e.accepted and not raw.partial and raw.xyz_m is not None:
            # The left eye alone: its cylinder-model depth and axis.
            axis = raw.axis_xyz if raw.axis_xyz is not None else self._last_axis(e)
            return StereoEstimate(e, r, None, raw.xyz_m, axis_to_quat_wxyz(axis), axis,
                                  SOURCE_LEFT_CYLINDER, rejected)
        # Predicted (or a partial band): the left pixel at the last stereo depth.
        u, v, _ = e.pose_uv_angle
        depth = self._depth_m if self._depth_m is not None else (
            e.pose_xyz_m[2] if e.pose_xyz_m is not None else math.nan)
        if not (depth > 0.0):
            return StereoEstimate(e, r, None, None, None, None, '', rejected)
        # (The filter's pixel is in the ideal image already.)
        xyz = tuple(float(c) for c in self.cameras.left_ray_point((u, v), depth))
        axis = self._last_axis(e)
        return StereoEstimate(e, r, None, xyz, axis_to_quat_wxyz(axis), axis, SOURCE_PREDICTED,
                              rejected)

    def _last_axis(self, e: Estimate) -> tuple[float, float, float]:
        """Return the last stereo axis, else the in-plane direction of the left image's angle."""
        if self._axis is not None:
            return self._axis
        dx, dy = angle_deg_to_direction(e.pose_uv_angle[2])
        return (float(dx), float(dy), 0.0)
