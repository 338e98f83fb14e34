"""
The tracker with a conscience: each frame's measurement gated, filtered, and given a status.

`Estimator.step(t_ns, rgb)` runs the Tracker on the frame, then decides what the frame's
measurement is worth:

- a band touching the image border is `partial`: its visible centroid is not the band's
  centre. With partial_policy `model` the centre is rebuilt from the visible end away from the
  border and the band's length in pixels (band_length_m x fx / depth, the depth of the last
  full band), and fused with a larger standard deviation (partial_sigma_scale); with `refuse`
  (or without a camera matrix or a visible end) the measurement is refused and the frame
  coasts on the prediction;
- a prediction that leaves the picture ends the track (lost: the band is out of view);
- a measurement too far from the motion filter's prediction (a jump to a distractor, a
  180-degree flip: MotionFilter's gate) is refused;
- while the filter coasts, the tracker takes only a blob near the prediction and of the
  band's size (Tracker.expect), so its search window never locks on a refused blob;
- after a loss, a candidate of the band's size starts a tentative track that must be
  confirmed by the next frame (inside the gate) before it is reported.

The answer (Estimate) carries the status (tracked, predicted, lost), the confidence, the
filtered image-plane state with its covariance, the pose to publish (the raw measurement when
tracked, the prediction when predicted, none when lost) and the filtered pose with a 6x6
covariance in the optical frame.

With the paper's method the Estimator stays out of the measurement's way (the paper's
failures are the point of the comparison): no gate, no partial or size refusal, no coasting;
every found band is published as the paper's method measured it, and the filter only gives the
filtered output beside it.

Pure numpy/OpenCV; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from tracker_pkg.core.motion_filter import (FilterConfig, FilterEstimate, LOST, MotionFilter,
                                            PREDICTED, rts_smooth, TRACKED)
from tracker_pkg.core.tracker import Expectation, Tracker, TrackResult

if TYPE_CHECKING:  # the protocol is only an annotation here
    from tracker_pkg.core.tracker import HsvSource

# Variance given to the rotations about the optical x and y axes: the tracker does not
# measure them (rad^2; large means unknown to a consumer of PoseWithCovariance).
UNMEASURED_ROTATION_VAR = 1.0e6
PARTIAL_POLICIES = ('model', 'refuse')
# How fast the band's size model follows the accepted bands (per frame). With 0.3 a band
# shrinking 5 % a frame (moving away or turning end-on) stays at 0.88 of its model, above
# occluded_area_fraction; with 0.1 it fell to 0.53 and a default-run turn was refused.
AREA_RATE = 0.3
# A partial band shorter than this fraction of its length is refused (axis and end unreliable).
PARTIAL_MIN_VISIBLE = 0.5


@dataclass(frozen=True)
class EstimatorConfig:
    """
    The gate's and the re-acquisition's rules beside the filter's noise model.

    gate_radius_sigmas: the candidate window's radius in standard deviations of the predicted
    position (at least min_gate_radius_px). area_factor: a candidate's area within this factor
    of the last accepted band's while tracking (below occluded_area_fraction of it the band is
    taken as partly hidden and refused), reacquire_area_factor after a loss, when the
    candidate must also lie within reacquire_speed_px_s x the time since the band was last
    seen of where it was (the band cannot have moved farther). depth_rel_sigma: the depth's
    relative standard deviation (the band-width depth), for the z variance of the 6x6
    covariance.
    """

    motion: FilterConfig = FilterConfig()
    gate_radius_sigmas: float = 4.0
    min_gate_radius_px: float = 30.0
    area_factor: float = 3.0
    occluded_area_fraction: float = 0.6
    reacquire_area_factor: float = 2.0
    reacquire_speed_px_s: float = 600.0
    confirm_frames: int = 1
    partial_policy: str = 'model'
    partial_sigma_scale: float = 4.0
    depth_rel_sigma: float = 0.05


@dataclass(frozen=True)
class Estimate:
    """
    One frame's answer.

    raw: the tracker's result; filtered: the filter's estimate; status (tracked, predicted,
    lost), confidence in [0, 1]; accepted: the raw measurement was fused; refused_reason why
    not (empty when accepted or absent). pose_uv_angle / pose_xyz_m: what the PoseStamped
    carries (None when lost); filtered_xyz_m and covariance_6x6 (row-major, x y z rx ry rz)
    the PoseWithCovariance; depth_m the depth they were projected at.
    """

    t_ns: int
    raw: TrackResult
    filtered: FilterEstimate
    status: str
    confidence: float
    accepted: bool
    refused_reason: str = ''
    pose_uv_angle: tuple[float, float, float] | None = None
    pose_xyz_m: tuple[float, float, float] | None = None
    filtered_xyz_m: tuple[float, float, float] | None = None
    covariance_6x6: tuple[float, ...] | None = None
    depth_m: float = math.nan


def _inside(uv: tuple[float, float] | None, width: int, height: int) -> bool:
    return uv is not None and 0.0 <= uv[0] <= width - 1 and 0.0 <= uv[1] <= height - 1


class Estimator:
    """Run Tracker and MotionFilter together over a sequence of frames."""

    def __init__(self, tracker: Tracker, config: EstimatorConfig | None = None,
                 keep_history: bool = False) -> None:
        """Wrap a tracker; keep_history keeps the filter's steps for smooth()."""
        self.tracker = tracker
        self.config = config or EstimatorConfig()
        self.faithful = tracker.config.method == 'paper'
        motion = self.config.motion
        if self.faithful:
            motion = replace(motion, gate_enabled=False, max_coast_frames=0)
        self.filter = MotionFilter(motion, keep_history=keep_history)
        self._area_px = 0.0
        self._depth_m = tracker.config.depth_m
        self._tentative: tuple[int, tuple[float, float, float]] | None = None
        self._last_seen: tuple[int, float, float] | None = None
        self._confirmed = 0
        self._steps: list[Estimate] = []
        self.keep_history = keep_history

    def reset(self) -> None:
        """Forget everything (tracker state, filter, size model)."""
        self.tracker.reset()
        self.filter.reset()
        self._area_px = 0.0
        self._tentative = None
        self._last_seen = None
        self._confirmed = 0

    def _set_expectation(self, t_ns_next: int | None) -> None:
        """Gate the tracker's next candidates on the filter's prediction (or the size alone)."""
        c = self.config
        pred = self.filter.predict(t_ns_next) if t_ns_next is not None else None
        if pred is None:
            return
        x, p = pred
        sigma = math.sqrt(max(p[0, 0, 0], p[1, 0, 0]))
        radius = max(c.min_gate_radius_px, c.gate_radius_sigmas * sigma)
        self.tracker.expect(Expectation((float(x[0, 0]), float(x[1, 0])), radius,
                                        self._area_px, c.area_factor, ideal=True))

    def step(self, t_ns: int, rgb: NDArray[np.uint8], hsv: HsvSource | None = None
             ) -> Estimate:
        """
        Track one frame stamped t_ns and return its Estimate.

        :param hsv: the frame's HSV regions shared with other instruments' trackers.
        """
        self.prepare(t_ns)
        return self.finish(t_ns, rgb, hsv)

    def prepare(self, t_ns: int) -> None:
        """Set the tracker's gate for the frame stamped t_ns (the first half of step)."""
        c = self.config
        f = self.filter
        if self.faithful:
            pass
        elif f.gating:
            self._set_expectation(t_ns)
        elif not f.active and self._area_px > 0.0 and self._last_seen is not None:
            # After a loss: only a blob of the band's size within reach of where it was.
            t0, u0, v0 = self._last_seen
            reach = c.min_gate_radius_px + c.reacquire_speed_px_s * max(0.0, (t_ns - t0) * 1e-9)
            self.tracker.expect(Expectation((u0, v0), reach, self._area_px,
                                            c.reacquire_area_factor, ideal=True))
        else:
            self.tracker.expect(None)

    def finish(self, t_ns: int, rgb: NDArray[np.uint8], hsv: HsvSource | None = None
               ) -> Estimate:
        """Track the frame after prepare(t_ns) and return its Estimate (step's second half)."""
        raw = self.tracker.track(rgb) if hsv is None else self.tracker.track(rgb, hsv)
        return self.update(t_ns, rgb, raw)

    def update(self, t_ns: int, rgb: NDArray[np.uint8], raw: TrackResult,
               occluded: str = '') -> Estimate:
        """
        Judge and fuse the tracker's result for the frame (finish without the tracking).

        :param occluded: why the measurement is hidden in part by something the estimator
            cannot see alone (another instrument in front of it): refused like a band
            partly hidden, with this reason. Empty: the usual rules only.
        """
        c = self.config
        f = self.filter
        z = None
        reason = ''
        sigma_scale = 1.0
        if raw.found:
            # The filter works in the ideal (undistorted) image: the one K describes.
            u, v = self._ideal(raw.centroid_px)
            z = (u, v, raw.angle_deg)
            if self.faithful:
                est = f.step(t_ns, z)
                return self._answer(t_ns, raw, est, True, '', z)
            if raw.partial:
                centre = (self._partial_centre(raw, rgb.shape[1], rgb.shape[0])
                          if c.partial_policy == 'model' else None)
                if centre is None:
                    z, reason = None, 'partial: the band touches the image border'
                else:
                    u, v = self._ideal(centre)
                    z = (u, v, raw.angle_deg)
                    reason = 'partial: centre from the model'
                    sigma_scale = c.partial_sigma_scale
            elif self._area_px > 0.0 and not (
                    self._area_px / c.area_factor <= raw.band_area_px
                    <= self._area_px * c.area_factor):
                z, reason = None, "size: the blob is not the band's size"
            elif f.gating and raw.band_area_px < c.occluded_area_fraction * self._area_px:
                # Part of the band is hidden (in front of it, not the border): its centroid
                # slides toward the visible part; coast on the motion until it is whole again.
                z, reason = None, 'occluded: the band is smaller than its size model'
            elif occluded and f.active:
                z, reason = None, f'occluded: {occluded}'
        was_active = f.active
        if z is not None and not was_active and self._area_px > 0.0:
            reason = self._reacquire_refusal(t_ns, raw)
            if reason:
                z = None
                self.tracker.forget_search_box()
        if z is not None and not was_active:
            # Re-acquisition (or start): a tentative track must be confirmed by the next frame.
            if c.confirm_frames > 0 and self._area_px > 0.0:
                if self._tentative is None or not self._confirms(t_ns, z):
                    self._tentative = (t_ns, z)
                    self.tracker.forget_search_box()
                    est = f.step(t_ns, None)
                    return self._answer(t_ns, raw, est, False, 'tentative: to be confirmed')
            self._tentative = None
        if z is not None and was_active:
            passes, nis = f.gate(t_ns, z, sigma_scale)
            if not passes:
                z, reason = None, f'gate: too far from the prediction (NIS {nis:.1f})'
        est = f.step(t_ns, z, sigma_scale)
        if est.status == PREDICTED and not _inside(est.position_px, rgb.shape[1], rgb.shape[0]):
            # A prediction out of the picture is a band out of view: lost, not a pose.
            f.reset()
            est = FilterEstimate(status=LOST, t_ns=t_ns, nis=est.nis)
            if f.keep_history:
                f.history[-1] = replace(f.history[-1], x=np.empty(0), p=np.empty(0),
                                        x_pred=np.empty(0), p_pred=np.empty(0), estimate=est)
        accepted = z is not None and est.measured
        if accepted and not raw.partial:
            # The size and depth models learn from full bands only.
            self._area_px = (raw.band_area_px if self._area_px <= 0.0
                             else (1.0 - AREA_RATE) * self._area_px
                             + AREA_RATE * raw.band_area_px)
            if raw.xyz_m is not None:
                self._depth_m = raw.xyz_m[2]
        if accepted:
            self._last_seen = (t_ns, z[0], z[1])
        elif raw.found:
            # Never keep searching around a refused blob.
            self.tracker.forget_search_box()
        return self._answer(t_ns, raw, est, accepted, reason, z)

    def drop_track(self, last: Estimate, reason: str) -> Estimate:
        """
        End the track on the frame just stepped: its answer becomes lost (no pose).

        For what the estimator cannot see alone, e.g. another instrument's body in front of
        where this band is predicted (core/instruments.py). The filter is reset as for a band
        out of view; the size model and where the band was last seen stay, so that its return
        is re-acquired by the usual rules.

        :param last: the Estimate step() returned for this frame.
        """
        f = self.filter
        f.reset()
        est = FilterEstimate(status=LOST, t_ns=last.t_ns, nis=last.filtered.nis)
        if f.keep_history and f.history:
            f.history[-1] = replace(f.history[-1], x=np.empty(0), p=np.empty(0),
                                    x_pred=np.empty(0), p_pred=np.empty(0), estimate=est)
        self.tracker.forget_search_box()
        self._tentative = None
        e = Estimate(t_ns=last.t_ns, raw=last.raw, filtered=est, status=LOST, confidence=0.0,
                     accepted=False, refused_reason=reason)
        if self.keep_history and self._steps and self._steps[-1] is last:
            self._steps[-1] = e
        return e

    @property
    def area_model_px(self) -> float:
        """Return the band's running area (px; 0 before the first full band)."""
        return self._area_px

    def _ideal(self, uv: tuple[float, float]) -> tuple[float, float]:
        """Return an image point in the ideal image (itself without a lens distortion)."""
        if not self.tracker.distorted:
            return float(uv[0]), float(uv[1])
        u, v = self.tracker.undistort_px([uv])[0]
        return float(u), float(v)

    def _partial_centre(self, raw: TrackResult, width: int, height: int
                        ) -> tuple[float, float] | None:
        """
        Return the band's centre rebuilt from its visible end and its length (None: cannot).

        The visible part's rectangle gives its two ends along the axis; the one nearer the
        image border is cut, the other is the band's real end, and the centre lies half a band
        length from it toward the cut end.
        """
        k = self.tracker.camera_matrix
        if (k is None or raw.band_corners_px is None or raw.direction is None
                or not (self._depth_m > 0.0) or self._area_px <= 0.0):
            return None
        length_px = self.tracker.config.band_length_m * float(k[0, 0]) / self._depth_m
        d = np.asarray(raw.direction, dtype=np.float64)
        c = np.asarray(raw.centroid_px, dtype=np.float64)
        s = (np.asarray(raw.band_corners_px, dtype=np.float64) - c) @ d
        ends = (c + s.max() * d, c + s.min() * d)

        def border_distance(p: NDArray[np.float64]) -> float:
            return float(min(p[0], p[1], width - 1 - p[0], height - 1 - p[1]))
        keep, cut = sorted(ends, key=border_distance, reverse=True)
        span = cut - keep
        n = float(np.hypot(*span))
        if n < 1e-6:
            return None
        if n >= length_px:
            # The whole band is in the picture after all: its own centre.
            return float(c[0]), float(c[1])
        if n < PARTIAL_MIN_VISIBLE * length_px:
            # Too little of it left to trust its axis and its visible end.
            return None
        centre = keep + span / n * (0.5 * length_px)
        return float(centre[0]), float(centre[1])

    def _reacquire_refusal(self, t_ns: int, raw: TrackResult) -> str:
        """Return why a candidate after a loss is refused (empty: it may be the band)."""
        c = self.config
        if not (self._area_px / c.reacquire_area_factor <= raw.band_area_px
                <= self._area_px * c.reacquire_area_factor):
            return "reacquisition: the blob is not the band's size"
        if self._last_seen is not None:
            t0, u0, v0 = self._last_seen
            reach = c.min_gate_radius_px + c.reacquire_speed_px_s * max(0.0, (t_ns - t0) * 1e-9)
            u, v = self._ideal(raw.centroid_px)
            if math.hypot(u - u0, v - v0) > reach:
                return 'reacquisition: farther than the band can have moved'
        return ''

    def _confirms(self, t_ns: int, z: tuple[float, float, float]) -> bool:
        assert self._tentative is not None
        t0, z0 = self._tentative
        dt = (t_ns - t0) * 1e-9
        if not (0.0 < dt <= 3.0 * self.filter.config.default_dt_s):
            return False
        # Within the gate's minimum radius of the tentative point, and the same direction.
        du, dv = z[0] - z0[0], z[1] - z0[1]
        dang = abs((z[2] - z0[2] + 180.0) % 360.0 - 180.0)
        return du * du + dv * dv <= self.config.min_gate_radius_px ** 2 and dang < 45.0

    def _answer(self, t_ns: int, raw: TrackResult, est: FilterEstimate, accepted: bool,
                reason: str, z: tuple[float, float, float] | None = None) -> Estimate:
        status = est.status
        if status == LOST:
            e = Estimate(t_ns=t_ns, raw=raw, filtered=est, status=LOST, confidence=0.0,
                         accepted=False, refused_reason=reason)
        else:
            if status == TRACKED and accepted and z is not None and not raw.partial:
                pose = (raw.centroid_px[0], raw.centroid_px[1], raw.angle_deg)
                pose_xyz = raw.xyz_m
            elif status == TRACKED and accepted and z is not None:
                # A partial band: the centre rebuilt from the model.
                pose = z
                pose_xyz = self.tracker.position_m(z[0], z[1], self._depth_m, ideal=True)
            else:
                u, v = est.position_px
                pose = (u, v, est.angle_deg)
                pose_xyz = self.tracker.position_m(u, v, self._depth_m, ideal=True)
            fxyz, cov = self.filtered_pose(est, self._depth_m)
            e = Estimate(t_ns=t_ns, raw=raw, filtered=est, status=status,
                         confidence=est.confidence, accepted=accepted, refused_reason=reason,
                         pose_uv_angle=pose, pose_xyz_m=pose_xyz, filtered_xyz_m=fxyz,
                         covariance_6x6=cov, depth_m=self._depth_m)
        if self.keep_history:
            self._steps.append(e)
        return e

    def filtered_pose(self, est: FilterEstimate, depth_m: float
                      ) -> tuple[tuple[float, float, float] | None, tuple[float, ...] | None]:
        """Return the filtered position (m) at depth_m and its 6x6 covariance (row-major)."""
        if est.state is None or est.covariance is None:
            return None, None
        u, v = est.position_px
        xyz = self.tracker.position_m(u, v, depth_m, ideal=True)
        k = self.tracker.camera_matrix
        if xyz is None or k is None:
            return xyz, None
        z = xyz[2]
        cov = np.zeros((6, 6))
        su2, sv2, sa2 = (float(est.covariance[i, 0, 0]) for i in range(3))
        cov[0, 0] = su2 * (z / k[0, 0]) ** 2
        cov[1, 1] = sv2 * (z / k[1, 1]) ** 2
        cov[2, 2] = (self.config.depth_rel_sigma * z) ** 2
        cov[3, 3] = cov[4, 4] = UNMEASURED_ROTATION_VAR
        cov[5, 5] = sa2 * (math.pi / 180.0) ** 2
        return xyz, tuple(float(c) for c in cov.ravel())

    def smoothed(self) -> list[Estimate]:
        """
        Return every kept step again with the RTS-smoothed filter estimates.

        Needs keep_history; the statuses are the forward pass's, the poses the smoothed ones.
        """
        smooth = rts_smooth(self.filter.history, self.config.motion.measurement_sigma[0])
        out = []
        for e, s in zip(self._steps, smooth):
            if e.status == LOST or s.state is None:
                out.append(e)
                continue
            u, v = s.position_px
            fxyz, cov = self.filtered_pose(s, e.depth_m)
            out.append(Estimate(t_ns=e.t_ns, raw=e.raw, filtered=s, status=e.status,
                                confidence=s.confidence, accepted=e.accepted,
                                refused_reason=e.refused_reason,
                                pose_uv_angle=(u, v, s.angle_deg), pose_xyz_m=fxyz,
                                filtered_xyz_m=fxyz, covariance_6x6=cov, depth_m=e.depth_m))
        return out


__all__ = ['Estimate', 'Estimator', 'EstimatorConfig', 'LOST', 'PREDICTED', 'TRACKED']
